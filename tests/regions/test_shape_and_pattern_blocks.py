"""The local-pattern, surface-shape and region-shape feature blocks on real frames and on images
made to test them; every block's parameter checks."""

from dataclasses import replace

import cv2
import numpy as np
import pytest
from rlseg_plugins.feature_blocks import (
    ColourBlock,
    LocalPatternBlock,
    PerspectiveBlock,
    RegionShapeBlock,
    SurfaceShapeBlock,
    TextonBlock,
    TextureBlock,
    _bin_index,
    _lattice_hull_pixels,
    _uniform_pattern_table,
    _unit_steps,
)

from rlseg_core.errors import ParameterError
from rlseg_core.regions.features import RegionContext, make_extractor
from rlseg_core.regions.superpixels import Superpixels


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
        (lambda: TextonBlock(stride=0), "stride"),
    ],
)
def test_bad_block_parameters_are_refused(make, parameter):
    with pytest.raises(ParameterError, match=f"feature block '.*': .*parameter '{parameter}'"):
        make()


def _shapes_of(context, labels: np.ndarray) -> dict[str, np.ndarray]:
    """The region-shape features of a made label map on the sample frame, by name."""
    made = RegionContext(context.frame, context.geometry, Superpixels.from_labels(labels))
    out = RegionShapeBlock().compute(made)
    return dict(zip(RegionShapeBlock.names, out.T, strict=True))


def test_lattice_hull_counts_the_pixels_inside_or_on_the_hull():
    rng = np.random.default_rng(0)
    for size in (1, 2, 3, 7, 40):
        cols, rows = rng.integers(0, 12, size), rng.integers(0, 9, size)
        hull = cv2.convexHull(np.column_stack([cols, rows]).astype(np.int32))
        grid = [(float(c), float(r)) for c in range(12) for r in range(9)]
        inside = sum(cv2.pointPolygonTest(hull, point, False) >= 0 for point in grid)
        assert _lattice_hull_pixels(cols, rows) == inside
    assert _lattice_hull_pixels(np.arange(5), np.zeros(5, int)) == 5  # a segment: its points


def test_region_shape_of_made_rectangles_squares_and_an_l(context):
    h, w = context.frame.shape
    labels = np.zeros((h, w), np.int32)
    labels[10:30, 20:120] = 1  # wide rectangle, 20 x 100
    labels[50:110, 200:210] = 2  # tall rectangle, 60 x 10
    labels[150:190, 40:80] = 3  # square, 40 x 40
    labels[150:200, 150:160] = labels[190:200, 160:200] = 4  # an L: 50 x 10 and 10 x 40
    shapes = _shapes_of(context, labels)
    np.testing.assert_allclose(shapes["bbox_fill"][1:4], 1.0)
    np.testing.assert_allclose(shapes["solidity"][1:4], 1.0)
    np.testing.assert_allclose(shapes["bbox_aspect"][1:4], np.log([5.0, 1 / 6, 1.0]))
    np.testing.assert_allclose(shapes["major_vertical"][1:3], [0.0, 1.0], atol=1e-12)
    np.testing.assert_allclose(shapes["compactness"][3], np.pi / 4)  # a square's, the largest
    assert (shapes["compactness"] <= np.pi / 4 + 1e-12).all()
    assert shapes["eccentricity"][3] < 1e-6 < 0.9 < shapes["eccentricity"][1]
    # a rectangle's variances are (w^2 - 1) / 12 and (h^2 - 1) / 12, plus a pixel's own 1/12
    np.testing.assert_allclose(shapes["elongation"][1], np.log(100.0**2 / 20.0**2))
    np.testing.assert_allclose(shapes["bbox_fill"][4], 900 / (50 * 50))
    # the L's hull is the pentagon through its corner pixels' centres
    hull_pixels = _lattice_hull_pixels(
        np.array([150, 159, 199, 199, 150]), [150, 150, 190, 199, 199]
    )
    np.testing.assert_allclose(shapes["solidity"][4], 900 / hull_pixels)
    assert shapes["solidity"][4] < 0.8


def test_region_shape_of_real_regions_is_finite_bounded_and_deterministic(context):
    block = RegionShapeBlock()
    out = block.compute(context)
    assert out.shape == (context.n, len(block.names)) and np.isfinite(out).all()
    shapes = dict(zip(block.names, out.T, strict=True))
    for name in ("bbox_fill", "solidity"):
        assert (shapes[name] > 0).all() and (shapes[name] <= 1 + 1e-12).all(), name
    for name in ("eccentricity", "major_vertical"):
        assert (shapes[name] >= 0).all() and (shapes[name] <= 1 + 1e-12).all(), name
    assert (shapes["elongation"] >= 0).all() and np.ptp(shapes["bbox_aspect"]) > 1
    np.testing.assert_array_equal(out, block.compute(context))
