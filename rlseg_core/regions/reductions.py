"""Reductions over the regions of a frame: weighted means of per-item values by group, means
over each region's neighbours in the region graph (all, above, below, and those two or more
steps away), and connected groups of regions.

Every per-region or per-component statistic in rlseg goes through these, so a mean over
pixels, over regions weighted by their pixel counts, or over a component's regions is computed
one way.
"""

from __future__ import annotations

import numpy as np

from rlseg_core.errors import ParameterError

#: Columns up to which :func:`group_mean` sums column by column.
_FEW_COLUMNS = 16


def group_mean(
    groups: np.ndarray, values: np.ndarray, n_groups: int, weights: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Weighted mean of ``values`` (``(N,)`` or ``(N, C)``) within each of ``n_groups`` groups.

    Parameters
    ----------
    groups : (N,) int
        Group id of each item, in ``0..n_groups-1``.
    values : (N,) or (N, C)
        Per-item values.
    weights : (N,), optional
        Weight of each item (default 1).

    Returns
    -------
    mean : (n_groups,) or (n_groups, C) float64
        0 in a group without weight.
    total : (n_groups,) float64
        Summed weight of each group.
    """
    flat = values[:, None] if values.ndim == 1 else values
    if weights is None:
        total = np.bincount(groups, minlength=n_groups).astype(np.float64)
        terms = flat
    else:
        total = np.bincount(groups, weights, n_groups)
        terms = weights[:, None] * flat
    # every sum runs over the items in their order, so both ways give the same numbers: a
    # bincount per column (faster for a few columns, as in per-pixel images), or one over
    # (group, column) codes (faster for many, as in per-region feature rows)
    width = flat.shape[1]
    if width <= _FEW_COLUMNS:
        sums = np.stack([np.bincount(groups, terms[:, c], n_groups) for c in range(width)], axis=1)
    else:
        codes = (groups * width)[:, None] + np.arange(width)
        sums = np.bincount(codes.ravel(), terms.ravel(), n_groups * width).reshape(n_groups, width)
    mean = sums / np.maximum(total, 1)[:, None]
    return (mean[:, 0] if values.ndim == 1 else mean), total


def summing_matrix(groups: np.ndarray, n_groups: int):
    """``(n_groups, N)`` sparse matrix of ones whose product with ``(N, C)`` values is each
    group's sum; items of a negative group are left out.

    Each row holds its items in their order, so a product adds them one by one in that order:
    the same numbers as :func:`group_mean`'s sums, at a fraction of the cost when one grouping
    (a frame's pixels by region) serves many means.
    """
    groups = np.asarray(groups).ravel()
    items = np.flatnonzero(groups >= 0)
    return _grouped_rows(groups[items], n_groups, items, np.ones(len(items)), len(groups))


def _grouped_rows(groups, n_groups: int, columns, data, n_columns: int):
    """``(n_groups, n_columns)`` sparse matrix with ``data[k]`` at ``(groups[k], columns[k])``,
    each row holding its entries in their given order (none summed with another), so that a
    product with it adds them one by one in that order."""
    from scipy.sparse import csr_array

    keys = groups.astype(np.uint16) if n_groups < 1 << 16 else groups  # radix sort, stable
    order = np.argsort(keys, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(groups, minlength=n_groups))])
    return csr_array((data[order], columns[order], indptr), shape=(n_groups, n_columns))


def neighbour_mean(edges: np.ndarray, weights: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Weighted mean of ``values`` (``(R,)`` or ``(R, C)``) over each region's neighbours.

    ``edges`` is ``(E, 2)`` (each adjacent pair once) with ``weights`` ``(E,)``; a region
    without neighbours keeps its own value. A :func:`group_mean` of both ends' values, each
    grouped by the other end.
    """
    values = np.asarray(values, np.float64)
    region, neighbour, w = _both_ways(edges, weights)
    return _mean_over(region, neighbour, w, values)


def vertical_neighbour_means(
    edges: np.ndarray, weights: np.ndarray, values: np.ndarray, height: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`neighbour_mean` over the neighbours lying above each region and over those
    below it: ``(above, below)``, each shaped as ``values``.

    A neighbour is above a region when its ``height`` (``(R,)``, e.g. the mean 3D height along
    the up direction) is larger; a region with no neighbour on a side keeps its own value
    there. Heights that are NaN put a neighbour on neither side.
    """
    return _above_and_below(*_both_ways(edges, weights), values, height)


def ring(edges: np.ndarray, n: int, steps: int = 2) -> tuple[np.ndarray, np.ndarray]:
    """Every pair of the ``n`` regions exactly ``steps`` apart in the region graph (``steps`` >=
    2: for 2, a neighbour of a neighbour, neither the region itself nor its neighbour):
    ``(region, other)``, each pair in both directions, ordered by region then other."""
    from scipy import sparse  # imported when first needed

    if steps < 2:
        raise ParameterError(f"a ring lies at least 2 steps away; got steps={steps}")
    i, j, _ = _both_ways(edges, np.ones(len(edges)))
    adjacency = sparse.csr_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    within = (adjacency + sparse.identity(n, format="csr")).astype(bool)  # <= 1 step
    reach = within
    for _ in range(steps - 1):
        within, reach = reach, (reach @ adjacency).astype(bool) + reach
    exact = (reach.astype(np.int8) - within.astype(np.int8)).tocoo()
    keep = exact.data > 0
    row, col = exact.row[keep].astype(np.int64), exact.col[keep].astype(np.int64)
    order = np.lexsort((col, row))
    return row[order], col[order]


def _above_and_below(region, other, w, values, height) -> tuple[np.ndarray, np.ndarray]:
    """The ``w``-weighted means of ``values[other]`` over the pairs whose other region lies
    higher, and over those whose other region lies lower, grouped by ``region``."""
    values = np.asarray(values, np.float64)
    height = np.asarray(height, np.float64)
    up = height[other] > height[region]
    down = height[other] < height[region]
    return (
        _mean_over(region[up], other[up], w[up], values),
        _mean_over(region[down], other[down], w[down], values),
    )


def ring_vertical_means(
    edges: np.ndarray,
    pixel_count: np.ndarray,
    values: np.ndarray,
    height: np.ndarray,
    steps: int = 2,
) -> tuple[np.ndarray, np.ndarray]:
    """As :func:`vertical_neighbour_means`, over each region's :func:`ring` ``steps`` away
    instead of its neighbours, each weighted by its pixel count."""
    region, other = ring(edges, len(values), steps)
    w = np.asarray(pixel_count, np.float64)[other]
    return _above_and_below(region, other, w, values, height)


def _both_ways(edges: np.ndarray, weights: np.ndarray):
    """Every adjacent pair in both directions: ``(region, neighbour, weight)``, each ``(2E,)``."""
    i, j = edges[:, 0], edges[:, 1]
    w = np.asarray(weights, np.float64)
    return np.concatenate([i, j]), np.concatenate([j, i]), np.concatenate([w, w])


def _mean_over(region, neighbour, w, values: np.ndarray) -> np.ndarray:
    """The ``w``-weighted mean of ``values[neighbour]`` grouped by ``region``; a region in no
    pair keeps its own value.

    The sums are one product with the pairs' weight matrix, which adds each region's terms in
    the pairs' order: the numbers of :func:`group_mean` over the gathered rows, without
    gathering them.
    """
    if len(region) == 0:
        return values.copy()
    n = len(values)
    flat = values.reshape(n, -1)
    total = np.bincount(region, w, n)
    sums = _grouped_rows(region, n, neighbour, w, n) @ flat
    mean = sums / np.maximum(total, 1)[:, None]
    return np.where(total[:, None] > 0, mean, flat).reshape(values.shape)


def connected_groups(n: int, edges: np.ndarray) -> np.ndarray:
    """Group id of each of ``n`` nodes: the connected components of the undirected ``edges``,
    numbered ``0..K-1`` in the order of their lowest node (as SciPy's ``connected_components``).

    Every node starts as its own label; each round gives both ends of every edge the lower of
    their labels and then lets every label take its own label's label (pointer jumping), until
    nothing changes: each label is then its component's lowest node. Per-frame graphs have a few
    hundred nodes, where this takes a few rounds and none of SciPy's sparse-matrix set-up.
    """
    edges = np.asarray(edges, np.int64).reshape(-1, 2)
    labels = np.arange(n)
    i, j = edges[:, 0], edges[:, 1]
    while len(edges):
        lower = np.minimum(labels[i], labels[j])
        joined = labels.copy()
        np.minimum.at(joined, i, lower)
        np.minimum.at(joined, j, lower)
        joined = joined[joined]
        if np.array_equal(joined, labels):
            break
        labels = joined
    return np.unique(labels, return_inverse=True)[1]


def components(features, mask: np.ndarray) -> np.ndarray:
    """Component id (``0..K-1``) of each region of a frame's region ``mask``; -1 outside it.

    Two masked regions are in one component when a chain of adjacent masked regions joins them.
    """
    e = features.edges
    keep = mask[e[:, 0]] & mask[e[:, 1]] if len(e) else np.zeros(0, bool)
    group = connected_groups(features.n_regions, e[keep])
    out = np.full(features.n_regions, -1)
    if mask.any():
        _, dense = np.unique(group[mask], return_inverse=True)
        out[mask] = dense
    return out


def from_mirror(features, mirror, values: np.ndarray) -> np.ndarray:
    """``(R,)`` per-region values of a frame (its :class:`FrameFeatures` ``features``) read off
    its left-right mirror's (``mirror``): the pixel mean, over each of the frame's regions, of
    the mirror's per-region ``values`` flipped back."""
    if mirror.regions.shape != features.regions.shape:
        raise ParameterError(
            f"the mirror of frame {features.frame_id} is {mirror.regions.shape[::-1]} but the "
            f"frame is {features.regions.shape[::-1]}; a mirror has the frame's size"
        )
    back = np.asarray(values, np.float64)[mirror.regions[:, ::-1]]
    return group_mean(features.regions.ravel(), back.ravel(), features.n_regions)[0]
