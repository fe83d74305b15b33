"""Training examples for one binary category: positives, and negatives mined by co-occurrence."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rlseg_core.errors import ParameterError, RlsegError
from rlseg_core.regions.features import FrameFeatures


def presence_matrix(
    frames: Sequence[FrameFeatures], n_classes: int, min_pixels: int = 1
) -> np.ndarray:
    """``(F, C + 1)`` bool: frame ``f`` contains class ``c`` (at least ``min_pixels`` pixels)."""
    out = np.zeros((len(frames), n_classes + 1), bool)
    for k, f in enumerate(frames):
        out[k] = f.label_hist.sum(axis=0)[: n_classes + 1] >= min_pixels
    out[:, 0] = False
    return out


def cooccurrence(frames: Sequence[FrameFeatures], n_classes: int) -> np.ndarray:
    """``(C + 1, C + 1)`` count of frames in which classes ``a`` and ``b`` both appear."""
    present = presence_matrix(frames, n_classes).astype(np.int64)
    return present.T @ present


def positive_regions(
    features: FrameFeatures, class_id: int, positive_fraction: float
) -> np.ndarray:
    """Regions of a frame that are positive examples of ``class_id``: more than
    ``positive_fraction`` of their labelled pixels are the class."""
    labelled = features.label_hist[:, 1:].sum(axis=1) > 0
    return labelled & (features.region_fraction(class_id) > positive_fraction)


@dataclass(frozen=True)
class ExamplePairs:
    """Training examples of one category as ``(n, 2)`` int64 ``(frame, region)`` pairs: the
    chosen ``positives`` and ``negatives``."""

    positives: np.ndarray
    negatives: np.ndarray

    def examples(self, frames, design=None, dtype=np.float32) -> tuple[np.ndarray, np.ndarray]:
        """``(X, y)`` of these pairs, positives first: ``design(frame)`` gives a frame's
        ``(R, D)`` region rows (default: its cached features ``X``), stored as ``dtype`` (the one
        the classifier computes in, so that it need not hold a converted copy)."""
        design = design or (lambda f: f.X)
        pairs = np.concatenate([self.positives, self.negatives])
        y = np.concatenate([np.ones(len(self.positives), int), np.zeros(len(self.negatives), int)])
        return _rows(frames, pairs, design, dtype), y


#: Frames negative examples come from (see :func:`example_pairs`' ``negative_frames``).
NEGATIVE_FRAMES = ("with_class", "all")


def example_pairs(
    frames: Sequence[FrameFeatures],
    class_id: int,
    cooc: np.ndarray,
    rng: np.random.Generator,
    *,
    positive_fraction: float,
    negative_ratio: float,
    min_negatives: int,
    max_positives: int | None,
    negative_frames: str,
) -> ExamplePairs:
    """The positive and negative example regions of one category, as ``(frame, region)`` pairs.

    A region is positive when more than ``positive_fraction`` of its labelled pixels are the
    class, and a candidate negative when less than ``1 - positive_fraction`` are. Negatives are
    drawn from each other class (by the region's majority class) in proportion to how often that
    class co-occurs with this one in the training frames (so *bookshelf* regions are drawn more
    for *books* than *toilet* regions). About ``negative_ratio`` negatives per positive,
    and at least ``min_negatives`` (rare classes have few positives, and a few hundred negatives
    cannot show the classifier what the rest of the world looks like).
    With ``max_positives``, a uniform sample of at most that many positives is kept (large
    surfaces such as walls give tens of thousands of regions). Negatives come from the frames
    that contain the class (``negative_frames="with_class"``, the paper's choice) or from every
    frame (``"all"``: also scenes the class never appears in). Only pairs are made here; the
    frames' rows are copied only for the pairs a classifier is given.
    """
    if negative_frames not in NEGATIVE_FRAMES:
        raise ParameterError(
            f"unknown negative_frames '{negative_frames}'; expected with_class or all"
        )
    pos, neg, neg_class = [], [], []
    for k, f in enumerate(frames):
        has_class = f.label_hist[:, class_id].sum() > 0
        if not has_class and negative_frames == "with_class":
            continue
        frac = f.region_fraction(class_id)
        labelled = f.label_hist[:, 1:].sum(axis=1) > 0
        pos.append(_pairs(k, positive_regions(f, class_id, positive_fraction)))
        is_neg = labelled & (frac < 1 - positive_fraction)
        neg.append(_pairs(k, is_neg))
        neg_class.append(f.majority_class()[is_neg])
    if not pos or sum(len(p) for p in pos) == 0:
        raise RlsegError(
            f"class {class_id}: no positive training regions (no region is more than "
            f"{positive_fraction:.0%} this class)"
        )
    P, N, NC = np.concatenate(pos), np.concatenate(neg), np.concatenate(neg_class)
    if len(N) == 0:
        raise RlsegError(
            f"class {class_id}: no negative training regions (no region of the frames is labelled "
            "as another class); label the regions around it as their own classes too"
        )
    if max_positives is not None and len(P) > max_positives:
        P = P[np.sort(rng.choice(len(P), size=max_positives, replace=False))]
    n_neg = min(len(N), max(int(round(negative_ratio * len(P))), int(min_negatives)))
    weight = cooc[class_id, NC].astype(np.float64)
    counts = np.bincount(NC, minlength=cooc.shape[0]).astype(np.float64)
    # class share follows co-occurrence, not region count
    weight = weight / np.maximum(counts[NC], 1)
    weight = weight + 1e-3 * weight.max() if weight.max() > 0 else np.ones_like(weight)
    chosen = rng.choice(len(N), size=n_neg, replace=False, p=weight / weight.sum())
    return ExamplePairs(P, N[chosen])


def _pairs(frame: int, mask: np.ndarray) -> np.ndarray:
    """``(n, 2)`` int64 ``(frame, region)`` pairs of the regions where ``mask`` holds."""
    regions = np.flatnonzero(mask)
    return np.stack([np.full(len(regions), frame), regions], axis=1)


def _rows(frames, pairs: np.ndarray, design, dtype) -> np.ndarray:
    """``(n, D)`` design rows of ``(frame, region)`` pairs as ``dtype``, in their order."""
    order = np.argsort(pairs[:, 0], kind="stable")
    starts = np.flatnonzero(np.diff(pairs[order, 0], prepend=-1))
    out = None
    for a, b in zip(starts, list(starts[1:]) + [len(order)], strict=True):
        at = order[a:b]
        rows = design(frames[int(pairs[at[0], 0])])[pairs[at, 1]]
        if out is None:
            out = np.empty((len(pairs), rows.shape[1]), dtype)
        out[at] = rows
    return out
