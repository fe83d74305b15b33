"""Superpixel maps and their region adjacency graph."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Region kinds.
SLIC, PLANE = 0, 1


@dataclass
class Superpixels:
    """A partition of a frame into regions.

    Attributes
    ----------
    labels : (H, W) int32, region ids ``0..R-1``, every id used.
    kinds : (R,) uint8, :data:`SLIC` or :data:`PLANE` per region.
    edges : (E, 2) int32, adjacent region pairs ``i < j``.
    boundary : (E,) int32, shared boundary length (4-neighbour pixel pairs) of each edge.
    """

    labels: np.ndarray
    kinds: np.ndarray
    edges: np.ndarray
    boundary: np.ndarray

    @property
    def n_regions(self) -> int:
        return int(self.kinds.size)

    @classmethod
    def from_labels(
        cls, labels: np.ndarray, kinds_by_label: np.ndarray | None = None
    ) -> Superpixels:
        """Build from any integer label map: ids are made contiguous, adjacency is computed.

        ``kinds_by_label[k]`` gives the kind of input label ``k`` (default :data:`SLIC`).
        """
        uniq, inverse = _dense_ids(labels.ravel())
        dense = inverse.reshape(labels.shape).astype(np.int32)
        kinds = (
            np.zeros(uniq.size, np.uint8)
            if kinds_by_label is None
            else kinds_by_label[uniq].astype(np.uint8)
        )
        edges, boundary = region_adjacency(dense, uniq.size)
        return cls(dense, kinds, edges, boundary)

    def merged(self, group: np.ndarray, kinds: np.ndarray) -> Superpixels:
        """The coarser partition whose region ``k`` joins the regions ``i`` with
        ``group[i] == k`` (``group`` uses every id ``0..K-1``), of kinds ``kinds``.

        Its adjacency follows from this partition's without a pass over the pixels: a boundary
        between two groups is the sum of their regions' boundaries, so the result equals
        :meth:`from_labels` of ``group[labels]``.
        """
        n = int(group.max()) + 1
        differ, pairs = _pair_codes(group[self.edges[:, 0]], group[self.edges[:, 1]], n)
        codes, at = np.unique(pairs, return_inverse=True)
        boundary = np.bincount(at, self.boundary[differ], len(codes)).astype(np.int32)
        labels = group[self.labels].astype(np.int32)
        return Superpixels(labels, np.asarray(kinds, np.uint8), _code_edges(codes, n), boundary)


def _dense_ids(labels: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``np.unique(labels, return_inverse=True)`` of a flat integer array: the sorted distinct
    labels and each item's index among them, by counting where the labels are small
    non-negative ids (as superpixel maps are) rather than by sorting."""
    if labels.size == 0 or labels.min() < 0 or labels.max() >= 4 * labels.size:
        return np.unique(labels, return_inverse=True)
    present = np.bincount(labels) > 0
    return np.flatnonzero(present), (np.cumsum(present) - 1)[labels]


def region_adjacency(labels: np.ndarray, n_regions: int) -> tuple[np.ndarray, np.ndarray]:
    """Adjacent region pairs of a dense label map and their shared boundary lengths."""
    a = np.concatenate([labels[:, :-1].ravel(), labels[:-1, :].ravel()])
    b = np.concatenate([labels[:, 1:].ravel(), labels[1:, :].ravel()])
    _, pairs = _pair_codes(a, b, n_regions)
    if n_regions**2 <= 8 * max(len(pairs), 1 << 16):  # few regions: count every pair's code
        tally = np.bincount(pairs, minlength=n_regions**2)
        codes = np.flatnonzero(tally)
        counts = tally[codes]
    else:
        codes, counts = np.unique(pairs, return_counts=True)
    return _code_edges(codes, n_regions), counts.astype(np.int32)


def _pair_codes(a: np.ndarray, b: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``(differ, codes)``: where the ends ``a`` and ``b`` differ, and there the code
    ``lo * n + hi`` of each unordered pair."""
    differ = a != b
    a, b = a[differ].astype(np.int64), b[differ].astype(np.int64)
    return differ, np.minimum(a, b) * n + np.maximum(a, b)


def _code_edges(codes: np.ndarray, n: int) -> np.ndarray:
    """``(E, 2)`` int32 ``(lo, hi)`` region pairs of pair codes."""
    return np.stack([codes // n, codes % n], axis=1).astype(np.int32)
