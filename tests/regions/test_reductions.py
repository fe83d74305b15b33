"""Region reductions against the straightforward computations they replace."""

import numpy as np
import pytest
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from rlseg_core.regions.reductions import (
    components,
    connected_groups,
    group_mean,
    neighbour_mean,
)


def _scipy_groups(n, edges):
    edges = np.asarray(edges).reshape(-1, 2)
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


@pytest.mark.parametrize("seed", range(6))
def test_connected_groups_number_components_as_scipy_does(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 300))
    edges = rng.integers(0, n, size=(int(rng.integers(0, 2 * n)), 2))
    np.testing.assert_array_equal(connected_groups(n, edges), _scipy_groups(n, edges))
    # a long path in shuffled order: many rounds of propagation
    order = rng.permutation(n)
    path = np.stack([order[:-1], order[1:]], axis=1)
    assert (connected_groups(n, path) == 0).all()


def test_components_of_real_masks_match_scipy(train_features):
    for features in train_features[:5]:
        e = features.edges
        for cid in (1, 2, 5):
            mask = features.label_hist.argmax(axis=1) == cid
            comp = components(features, mask)
            keep = mask[e[:, 0]] & mask[e[:, 1]]
            groups = _scipy_groups(features.n_regions, e[keep])
            assert (comp[~mask] == -1).all()
            if mask.any():
                expected = np.unique(groups[mask], return_inverse=True)[1]
                np.testing.assert_array_equal(comp[mask], expected)


def test_neighbour_means_equal_group_means_of_the_gathered_rows(train_features):
    """The weight-matrix product gives :func:`group_mean`'s numbers bit for bit, for one
    column and many, and for pairs that come twice with other weights."""
    rng = np.random.default_rng(0)
    for features in train_features[:5]:
        e = features.edges
        twice = np.concatenate([e, e[: len(e) // 2]])
        for edges in (e, twice):
            w = rng.random(len(edges)) * 50
            region = np.concatenate([edges[:, 0], edges[:, 1]])
            other = np.concatenate([edges[:, 1], edges[:, 0]])
            for values in (features.X, features.X[:, 3]):
                values = np.asarray(values, np.float64)
                flat = values.reshape(len(values), -1)
                mean, total = group_mean(region, flat[other], len(values), np.concatenate([w, w]))
                expected = np.where(total[:, None] > 0, mean, flat).reshape(values.shape)
                got = neighbour_mean(edges, w, values)
                assert got.shape == values.shape
                np.testing.assert_array_equal(got, expected)


def _context(registry, sample, frame_id, hole: bool = False):
    """A real frame's region context; with ``hole``, its depth is missing in a block (the
    bundled depth is in-painted, so every pixel would have geometry)."""
    from dataclasses import replace

    from rlseg_core.pipeline.features import make_extractor
    from rlseg_core.regions.features import RegionContext

    frame = sample.frame(frame_id)
    if hole:
        depth = frame.depth.copy()
        depth[40:120, 60:200] = np.nan
        frame = replace(frame, depth=depth)
    geometry, superpixels = make_extractor(registry).superpixels(frame)
    return RegionContext(frame, geometry, superpixels)


@pytest.mark.parametrize("stride", [1, 2])
def test_region_means_equal_group_means_of_the_pixels(registry, sample, stride):
    from rlseg_core.regions.reductions import group_mean

    ctx = _context(registry, sample, "0154", hole=True)
    assert 0 < ctx.geometry.valid.mean() < 0.9
    image = ctx.geometry.points.astype(np.float32)  # NaN where depth is missing
    labels = ctx.superpixels.labels[::stride, ::stride].ravel()
    valid = ctx.geometry.valid[::stride, ::stride].ravel()
    flat = image[::stride, ::stride].reshape(-1, 3).astype(np.float64)
    for valid_only, keep in ((True, valid), (False, np.ones_like(valid))):
        expected, _ = group_mean(labels[keep], flat[keep], ctx.n)
        got = ctx.mean(image, valid_only=valid_only, stride=stride)
        np.testing.assert_array_equal(got, expected)
    height = np.nan_to_num(ctx.geometry.height, nan=0.0)
    np.testing.assert_array_equal(
        ctx.mean(height, stride=stride),
        group_mean(labels, height[::stride, ::stride].ravel(), ctx.n)[0],
    )


def test_region_extremes_equal_scipy_ndimage(registry, sample):
    from scipy import ndimage

    ctx = _context(registry, sample, "0060")
    height = np.nan_to_num(ctx.geometry.height, nan=np.inf)
    index = np.arange(ctx.n)
    np.testing.assert_array_equal(
        ctx.extreme(height), ndimage.minimum(height, ctx.superpixels.labels, index)
    )
    np.testing.assert_array_equal(
        ctx.extreme(-height, largest=True), ndimage.maximum(-height, ctx.superpixels.labels, index)
    )


def test_merged_superpixels_equal_a_fresh_partition_of_the_merged_labels(registry, sample):
    from rlseg_core.regions.superpixels import Superpixels

    sp = _context(registry, sample, "1201").superpixels
    rng = np.random.default_rng(0)
    # join a random third of the edges: groups numbered by their lowest region, as merging does
    group = connected_groups(sp.n_regions, sp.edges[rng.random(len(sp.edges)) < 0.3])
    kinds = (np.arange(group.max() + 1) % 2).astype(np.uint8)
    got = sp.merged(group, kinds)
    expected = Superpixels.from_labels(group[sp.labels], kinds)
    for name in ("labels", "kinds", "edges", "boundary"):
        a, b = getattr(got, name), getattr(expected, name)
        assert a.dtype == b.dtype and np.array_equal(a, b), name
    assert got.n_regions < sp.n_regions
