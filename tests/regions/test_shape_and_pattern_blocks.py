"""The local-pattern and surface-shape feature blocks on real frames and on images made to test
them; every block's parameter checks."""

from dataclasses import replace

import numpy as np
import pytest
from rlseg_plugins.feature_blocks import (
    ColourBlock,
    LocalPatternBlock,
    PerspectiveBlock,
    SurfaceShapeBlock,
    TextureBlock,
    _bin_index,
    _uniform_pattern_table,
    _unit_steps,
)

from rlseg_core.errors import ParameterError
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.features import RegionContext


@pytest.fixture(scope="module")
def context(registry, sample):
    frame = sample.frame("0154")
    geometry, superpixels = make_extractor(registry).superpixels(frame)
    return RegionContext(frame, geometry, superpixels)


def test_bin_index_equals_searchsorted_on_and_around_the_edges():
    edges = np.concatenate([-np.geomspace(0.25, 8.0, 5)[::-1], np.geomspace(0.25, 8.0, 5)[1:]])
    rng = np.random.default_rng(0)
    values = np.concatenate(
        [
            rng.normal(scale=4.0, size=5000),
            edges,  # exactly on an edge: the bin below it
            np.nextafter(edges, np.inf),
            np.nextafter(edges.astype(np.float32), np.float32(-np.inf)),
        ]
    ).astype(np.float32)
    assert np.array_equal(_bin_index(edges, values), np.searchsorted(edges, values))
    image = values[:4900].reshape(70, 70)
    assert np.array_equal(_bin_index(edges, image), np.searchsorted(edges, image))


def test_unit_steps_equal_linspace_per_count():
    counts = np.random.default_rng(0).integers(2, 300, 50)
    counts[:2] = 2  # the shortest: both ends only
    expected = np.concatenate([np.linspace(0, 1, k) for k in counts])
    assert np.array_equal(_unit_steps(counts), expected)


def test_uniform_table_has_ten_codes_and_counts_bits_of_uniform_patterns():
    table = _uniform_pattern_table(8)
    assert sorted(set(table.tolist())) == list(range(10))
    assert table[0b00000000] == 0 and table[0b11111111] == 8
    assert table[0b00111000] == 3  # one run of three: uniform
    assert table[0b01010101] == 9  # eight transitions: non-uniform
    # rotation invariant: every rotation of a pattern has its code
    rotations = [((0b00000111 << k) | (0b00000111 >> (8 - k))) & 0xFF for k in range(8)]
    assert {int(table[r]) for r in rotations} == {3}


def test_local_patterns_of_flat_edge_and_spot_images():
    block = LocalPatternBlock(radii=(1,), tolerance=1.0)
    flat = np.full((9, 9), 50.0, np.float32)
    assert (block.codes(flat, 1) == 0).all()
    spot = flat.copy()
    spot[4, 4] = 10.0  # darker than all its neighbours
    assert block.codes(spot, 1)[4, 4] == 8
    step = flat.copy()
    step[:, 5:] = 90.0  # a vertical edge: brighter neighbours on one side only
    assert block.codes(step, 1)[4, 4] == 3


@pytest.mark.parametrize("block", [LocalPatternBlock(), SurfaceShapeBlock()])
def test_blocks_give_per_region_histograms_deterministically(context, block):
    out = block.compute(context)
    assert out.shape == (context.n, len(block.names)) and np.isfinite(out).all()
    assert len(set(block.names)) == len(block.names)
    assert (out >= 0).all() and (out <= 1 + 1e-9).all()
    np.testing.assert_array_equal(out, block.compute(context))


def test_local_pattern_histograms_sum_to_one_per_radius(context):
    block = LocalPatternBlock(radii=(1, 2))
    out = block.compute(context).reshape(context.n, 2, 10)
    np.testing.assert_allclose(out.sum(axis=2), 1.0, atol=1e-9)


def test_surface_shape_reads_real_floor_and_wall(sample, registry, context):
    block = SurfaceShapeBlock()
    out = block.compute(context)
    orient = out[:, : block.orientation_bins]
    label = sample.frame("0154").label
    hist = np.bincount(
        context.labels * 41 + label.ravel().astype(np.int64), minlength=context.n * 41
    ).reshape(context.n, 41)
    major = hist.argmax(axis=1)
    floor, wall = major == 2, major == 1
    assert floor.any() and wall.any()
    # floors face up (top orientation bin) more than walls, walls are vertical (bottom bin)
    assert orient[floor, -1].mean() > orient[wall, -1].mean() + 0.2
    assert orient[wall, 0].mean() > orient[floor, 0].mean() + 0.2
    low = out[:, block.orientation_bins]  # within 10 cm of the floor
    assert low[floor].mean() > 0.5 > 0.1 > low[wall].mean()


def test_surface_shape_without_depth_is_zero(context):
    geometry = replace(context.geometry, valid=np.zeros_like(context.geometry.valid))
    blind = RegionContext(context.frame, geometry, context.superpixels)
    assert (SurfaceShapeBlock().compute(blind) == 0).all()


@pytest.mark.parametrize(
    "make, parameter",
    [
        (lambda: LocalPatternBlock(radii=(0,)), "radii"),
        (lambda: LocalPatternBlock(radii=()), "radii"),
        (lambda: LocalPatternBlock(radii=(1.5,)), "radii"),
        (lambda: SurfaceShapeBlock(height_edges=(0.5, 0.2)), "height_edges"),
        (lambda: SurfaceShapeBlock(bend_edges=()), "bend_edges"),
        (lambda: ColourBlock(hue_bins=0), "hue_bins"),
        (lambda: ColourBlock(hue=4), "hue"),
        (lambda: TextureBlock(sigma=0.0), "sigma"),
        (lambda: TextureBlock(n_orientations="8"), "n_orientations"),
        (lambda: PerspectiveBlock(max_angle=120.0), "max_angle"),
    ],
)
def test_bad_block_parameters_are_refused(make, parameter):
    with pytest.raises(ParameterError, match=f"feature block '.*': .*parameter '{parameter}'"):
        make()
