"""Region context for the unaries: neighbour and frame means, design rows, options."""

import json

import numpy as np
import pytest
from helpers import chain_features

from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.regions.context import design_key, design_matrix, neighbour_mean
from rlseg_core.regions.reductions import vertical_neighbour_means
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter
from rlseg_core.segmenter.examples import cooccurrence


def test_neighbour_mean_weights_by_boundary_length():
    edges = np.array([[0, 1], [1, 2]])
    values = np.array([[1.0, 10.0], [2.0, 20.0], [4.0, 40.0]])
    out = neighbour_mean(edges, np.array([1.0, 3.0]), values)
    assert np.allclose(out[0], values[1])  # one neighbour
    assert np.allclose(out[1], (1 * values[0] + 3 * values[2]) / 4)
    assert np.allclose(out[2], values[1])
    lonely = neighbour_mean(np.zeros((0, 2), int), np.zeros(0), values)
    assert np.array_equal(lonely, values)


def test_vertical_neighbour_means_split_the_neighbours_by_height():
    # region 0 at height 0; 1 and 2 above it, 3 below, 4 of unknown height
    edges = np.array([[0, 1], [0, 2], [0, 3], [0, 4]])
    weights = np.array([1.0, 3.0, 2.0, 5.0])
    height = np.array([0.0, 1.0, 2.0, -1.0, np.nan])
    values = np.array([[0.0, 1.0], [10.0, 11.0], [20.0, 21.0], [30.0, 31.0], [40.0, 41.0]])
    above, below = vertical_neighbour_means(edges, weights, values, height)
    assert np.allclose(above[0], (1 * values[1] + 3 * values[2]) / 4)
    assert np.allclose(below[0], values[3])
    assert np.allclose(above[1], values[1]) and np.allclose(below[1], values[0])  # none above
    assert np.allclose(above[3], values[0]) and np.allclose(below[3], values[3])  # none below
    assert np.array_equal(above[4], values[4]) and np.array_equal(below[4], values[4])
    one_column = vertical_neighbour_means(edges, weights, values[:, 0], height)
    assert one_column[0].shape == (5,) and np.allclose(one_column[0], above[:, 0])


def test_design_matrix_appends_context_above_and_below():
    f = chain_features([1, 1, 2], sizes=[10, 10, 20])
    f.X = np.array([[1.0, 5.0], [3.0, 6.0], [5.0, 7.0]], np.float32)
    f.xyz_mean = np.array([[0, 2, 0], [0, 1, 0], [0, 0, 0]], np.float32)  # up is -y: 0 lowest
    own, ctx = np.array([True, True]), np.array([True, False])
    rows = design_matrix(f, own, ctx, ["neighbours", "vertical"])
    assert rows.shape == (3, 5)
    assert np.allclose(rows[:, 2], [3.0, 3.0, 3.0])  # all neighbours
    assert np.allclose(rows[:, 3], [3.0, 5.0, 5.0])  # above: 0 <- 1, 1 <- 2, 2 has none
    assert np.allclose(rows[:, 4], [1.0, 1.0, 3.0])  # below: 0 has none, 1 <- 0, 2 <- 1
    # the kinds' columns come in one order, however they are listed
    assert np.array_equal(design_matrix(f, own, ctx, ["vertical", "neighbours"]), rows)


def test_group_mean_equals_a_weighted_bincount_per_column(test_features):
    from rlseg_core.regions.reductions import group_mean

    f = test_features[0]
    rng = np.random.default_rng(0)
    regions = np.arange(f.n_regions) % 7
    regions[regions == 3] = 5  # group 3 stays empty
    pixels = rng.integers(0, 7, 20000)  # many items, few columns, as for per-pixel means
    pixels[pixels == 3] = 5
    cases = [
        (regions, f.X, f.pixel_count.astype(np.float64)),
        (regions, f.X, None),
        (pixels, rng.normal(size=(20000, 3)), None),
        (pixels, rng.normal(size=20000), rng.random(20000)),
    ]
    for groups, values, weights in cases:
        mean, total = group_mean(groups, values, 7, weights)
        flat = values.reshape(len(values), -1)
        w = 1 if weights is None else weights
        by_column = np.stack(
            [np.bincount(groups, w * flat[:, c], 7) for c in range(flat.shape[1])], axis=1
        )
        expected_total = np.bincount(groups, weights, 7)
        assert np.array_equal(total, expected_total)
        expected = by_column / np.maximum(expected_total, 1)[:, None]
        assert np.array_equal(mean, expected[:, 0] if values.ndim == 1 else expected)
        assert (mean[3] == 0).all()


def test_design_matrix_appends_neighbour_and_frame_context():
    f = chain_features([1, 1, 2], sizes=[10, 10, 20])
    f.X = np.array([[1.0, 5.0], [3.0, 6.0], [5.0, 7.0]], np.float32)
    own, ctx = np.array([True, True]), np.array([True, False])
    rows = design_matrix(f, own, ctx, ["neighbours", "frame"])
    assert rows.shape == (3, 4) and rows.dtype == np.float32
    assert np.allclose(rows[:, :2], f.X)
    # chain 0-1-2 with unit boundaries: (1+5)/2 for the middle
    assert np.allclose(rows[:, 2], [3.0, 3.0, 3.0])
    assert np.allclose(rows[:, 3], (10 * 1 + 10 * 3 + 20 * 5) / 40)
    assert np.array_equal(design_matrix(f, own, ctx, []), f.X)


def test_design_rows_are_shared_by_requests_of_the_last_two_frames_only():
    """A frame and its mirror, read in turn by every category, keep their rows; a third frame
    pushes out the oldest."""
    f, g, h = (chain_features([1, 1, 2], sizes=[10, 10, 20]) for _ in range(3))
    f.X = np.array([[1.0, 5.0], [3.0, 6.0], [5.0, 7.0]], np.float32)
    g.X, h.X = f.X * 10, f.X * 100
    own, ctx = np.array([True, True]), np.array([True, False])
    first = design_matrix(f, own, ctx, ["neighbours"])
    assert design_matrix(f, own, ctx, ["neighbours"]) is first and not first.flags.writeable
    of_g = design_matrix(g, own, ctx, ["neighbours"])
    assert np.allclose(of_g[:, 2], 10 * first[:, 2])
    assert design_matrix(f, own, ctx, ["neighbours"]) is first
    assert design_matrix(g, own, ctx, ["neighbours"]) is of_g
    assert np.allclose(design_matrix(h, own, ctx, ["neighbours"])[:, 2], 100 * first[:, 2])
    assert design_matrix(g, own, ctx, ["neighbours"]) is of_g  # h pushed f out, not g
    again = design_matrix(f, own, ctx, ["neighbours"])
    assert again is not first and np.array_equal(again, first)
    assert np.allclose(design_matrix(f, own, ~ctx, ["neighbours"])[:, 2], [6.0, 6.0, 6.0])
    assert np.array_equal(design_matrix(f, own, ctx, ["neighbours"]), first)
    bare = design_matrix(f, own, ctx, [])
    assert np.array_equal(bare, f.X) and not bare.flags.writeable and f.X.flags.writeable
    f.X = f.X + 1  # new features of the same frame: not the stored rows
    assert np.allclose(design_matrix(f, own, ctx, ["neighbours"])[:, 2], first[:, 2] + 1)


def test_design_keys_name_the_rows_their_arguments_make():
    own, ctx = np.array([True, True, False]), np.array([True, False, False])
    key = design_key(own, ctx, ["vertical", "vertical_ring"])
    assert design_key(own.copy(), ctx.copy(), ("vertical", "vertical_ring")) == key
    others = [
        design_key(~own, ctx, ["vertical", "vertical_ring"]),
        design_key(own, ~ctx, ["vertical", "vertical_ring"]),
        design_key(own, ctx, ["vertical_ring", "vertical"]),  # another column order
        design_key(own, ctx, ["vertical"]),
        design_key(own, ctx, ["vertical", "vertical_ring"], normals=[0, 1, 2]),
        design_key(np.array([True, True]), ctx, ["vertical", "vertical_ring"]),
    ]
    assert len({key, *others}) == 1 + len(others)


def test_context_options_are_checked(registry, cache):
    with pytest.raises(RlsegError, match=r"category 'chair': unknown context \['above'\]"):
        BoostedCRFSegmenter(
            registry.category("chair"), cache.extractor.feature_names, context=["above"]
        )
    with pytest.raises(RlsegError, match="select no feature column"):
        BoostedCRFSegmenter(
            registry.category("chair"), cache.extractor.feature_names, context_blocks=["nothing"]
        )


def test_context_segmenter_trains_saves_and_loads(
    tmp_path, registry, cache, train_features, test_features
):
    names = cache.extractor.feature_names
    model = BoostedCRFSegmenter(
        registry.category("floor"),
        names,
        context=["neighbours", "vertical", "vertical_ring3", "frame", "room"],
        negative_frames="all",
        max_positives=None,
        negative_ratio=2.0,
        n_estimators=20,
    )
    model.fit(train_features, cooccurrence(train_features, 40))
    assert (
        model.unary_.n_features
        == model.n_inputs
        == len(names) + 6 * model.context_columns_.sum() + 5
    )
    model.save(tmp_path / "floor", cache.extractor.feature_hash, "x")
    loaded = BoostedCRFSegmenter.load(
        tmp_path / "floor", registry.category("floor"), names, cache.extractor.feature_hash
    )
    for f in test_features[:3]:
        assert np.array_equal(loaded.unary(f), model.unary(f))


def test_a_model_folder_with_a_part_the_segmenter_has_not_is_refused(
    tmp_path, registry, cache, train_features
):
    names = cache.extractor.feature_names
    category = registry.category("floor")
    model = BoostedCRFSegmenter(category, names, n_estimators=5, min_negatives=500)
    model.fit(train_features, cooccurrence(train_features, 40))
    model.save(tmp_path / "floor", cache.extractor.feature_hash, "x")
    manifest = tmp_path / "floor" / "manifest.json"
    data = json.loads(manifest.read_text())
    data["files"]["first_stage"] = data["files"]["unary"]  # an earlier version's second stage
    manifest.write_text(json.dumps(data))
    with pytest.raises(ModelError, match=r"parts \['first_stage', 'unary'\]; expected 'unary'"):
        BoostedCRFSegmenter.load(tmp_path / "floor", category, names, cache.extractor.feature_hash)


def test_ring_pairs_regions_two_steps_apart():
    from rlseg_core.regions.reductions import ring

    # a chain 0-1-2-3 with 4 hanging on 1, and a triangle 5-6-7 (all one step apart)
    edges = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [5, 6], [6, 7], [5, 7]])
    region, other = ring(edges, 8)
    pairs = set(zip(region.tolist(), other.tolist(), strict=True))
    assert pairs == {(0, 2), (0, 4), (2, 0), (2, 4), (4, 0), (4, 2), (1, 3), (3, 1)}
    assert list(region) == sorted(region)
    assert ring(np.zeros((0, 2), int), 3)[0].size == 0


def test_ring_three_steps_away_is_the_shortest_path_distance():
    from scipy.sparse import csr_matrix
    from scipy.sparse.csgraph import shortest_path

    from rlseg_core.regions.reductions import ring

    # the chain and triangle above: 0 and 3, 4 and 3 are three steps apart; a shortcut 0-2
    # makes 0 and 3 two steps apart
    edges = np.array([[0, 1], [1, 2], [2, 3], [1, 4], [5, 6], [6, 7], [5, 7]])
    region, other = ring(edges, 8, steps=3)
    assert set(zip(region.tolist(), other.tolist(), strict=True)) == {
        (0, 3),
        (3, 0),
        (3, 4),
        (4, 3),
    }
    shortcut = np.vstack([edges, [[0, 2]]])
    assert set(zip(*(a.tolist() for a in ring(shortcut, 8, steps=3)), strict=True)) == {
        (3, 4),
        (4, 3),
    }
    # on a random graph the rings are exactly the pairs at each shortest-path distance
    rng = np.random.default_rng(0)
    n = 60
    random_edges = np.unique(np.sort(rng.integers(0, n, (90, 2)), axis=1), axis=0)
    random_edges = random_edges[random_edges[:, 0] != random_edges[:, 1]]
    graph = csr_matrix((np.ones(len(random_edges)), tuple(random_edges.T)), shape=(n, n))
    distance = shortest_path(graph, directed=False, unweighted=True)
    for steps in (2, 3):
        region, other = ring(random_edges, n, steps)
        expected = np.argwhere(distance == steps)
        assert np.array_equal(np.column_stack([region, other]), expected)
    with pytest.raises(ParameterError, match="at least 2 steps"):
        ring(edges, 8, steps=1)


def test_vertical_ring_context_weighs_the_second_ring_by_pixels():
    from rlseg_core.regions.reductions import ring_vertical_means

    # chain 0-1-2-3 of rising heights: 2 is two steps above 0, 3 two steps above 1
    edges = np.array([[0, 1], [1, 2], [2, 3]])
    values = np.array([[1.0], [2.0], [4.0], [8.0]])
    height = np.array([0.0, 1.0, 2.0, 3.0])
    above, below = ring_vertical_means(edges, np.array([1, 1, 1, 1]), values, height)
    assert np.allclose(above[:, 0], [4.0, 8.0, 4.0, 8.0])  # 2 and 3 have none above: own
    assert np.allclose(below[:, 0], [1.0, 2.0, 1.0, 2.0])  # 0 and 1 have none below: own
    star = np.array([[0, 1], [1, 2], [1, 3]])  # 2 and 3 are both two steps above 0
    star_above, _ = ring_vertical_means(star, np.array([1, 1, 1, 3]), values, height)
    assert np.isclose(star_above[0, 0], (1 * 4.0 + 3 * 8.0) / 4)
    f = chain_features([1, 1, 2, 2], sizes=[10, 10, 20, 20])
    f.X = values.astype(np.float32)
    f.xyz_mean = np.column_stack([np.zeros(4), -height, np.zeros(4)]).astype(np.float32)
    rows = design_matrix(f, np.array([True]), np.array([True]), ["vertical_ring"])
    assert rows.shape == (4, 3) and np.allclose(rows[:, 1:], np.column_stack([above, below]))
    # three steps away: only 0 and 3, the ends of the chain, see each other
    rows = design_matrix(f, np.array([True]), np.array([True]), ["vertical_ring", "vertical_ring3"])
    assert rows.shape == (4, 5) and np.allclose(rows[:, 1:3], np.column_stack([above, below]))
    assert np.allclose(rows[:, 3], [8.0, 2.0, 4.0, 8.0]) and np.allclose(rows[:, 4], [1, 2, 4, 1])
