"""Stored trees against scikit-learn on rows with missing values, co-occurrence counts and
negative mining's per-class shares, and the frame's camera geometry, by hand."""

import numpy as np
import pytest
from helpers import chain_features, paper_pairs
from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier
from sklearn.tree import DecisionTreeClassifier

from rlseg_core.errors import ModelError
from rlseg_core.io.frame import (
    NYUV2_INTRINSICS_640,
    Intrinsics,
    RGBDFrame,
    depth_to_metres,
    nyuv2_intrinsics,
    to_working_width,
)
from rlseg_core.segmenter import trees
from rlseg_core.segmenter.examples import cooccurrence


def _rows_with_gaps(n=400, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 5))
    y = (X[:, 0] + 0.5 * X[:, 1] > 0).astype(int)
    X[rng.random(X.shape) < 0.2] = np.nan  # a fifth of the values missing
    return X, y


@pytest.mark.parametrize(
    "model, gaps",
    [
        (HistGradientBoostingClassifier(max_iter=20, max_depth=3, random_state=0), True),
        # scikit-learn's AdaBoost takes no missing values
        (AdaBoostClassifier(DecisionTreeClassifier(max_depth=3), n_estimators=15), False),
    ],
    ids=["hgb", "adaboost"],
)
def test_every_walk_gives_the_estimators_decisions(model, gaps):
    X, y = _rows_with_gaps()
    if not gaps:
        X = np.nan_to_num(X)
    model.fit(X, y)
    expected = model.decision_function(X)
    e = trees.TreeEnsemble.from_estimator(model)
    assert np.isnan(X).any(axis=1).mean() > (0.5 if gaps else -1)
    if trees.native_walk() is not None:
        assert e.decision_function(X) == pytest.approx(expected, abs=1e-9)
    assert e._walk_complete(X) == pytest.approx(expected, abs=1e-9)
    assert e._walk_nodes(X) == pytest.approx(expected, abs=1e-9)


def test_cooccurrence_counts_the_frames_holding_both_classes():
    frames = [chain_features([1, 2]), chain_features([1, 3]), chain_features([2, 3, 3])]
    cooc = cooccurrence(frames, 3)
    # by hand: class 1 in frames 0, 1; class 2 in 0, 2; class 3 in 1, 2
    assert cooc[1:, 1:].tolist() == [[2, 1, 1], [1, 2, 1], [1, 1, 2]]
    assert not cooc[0].any() and not cooc[:, 0].any()


def test_negatives_are_shared_between_classes_by_cooccurrence_not_by_region_count():
    # one frame: the positive class 1, nine regions of class 2 and one of class 3; both
    # co-occur with class 1 once, so each class should get half the draws
    frame = chain_features([1] + [2] * 9 + [3])
    cooc = cooccurrence([frame], 3)
    drawn = [
        paper_pairs([frame], 1, cooc, np.random.default_rng(s), positive_fraction=0.5).negatives[
            0, 1
        ]
        for s in range(2000)
    ]
    share_of_class_3 = np.mean(np.asarray(drawn) == 10)
    assert share_of_class_3 == pytest.approx(0.5, abs=0.04)  # by region count it would be 0.1


def test_intrinsics_scale_with_the_image_and_nyuv2s_are_halved_at_320():
    k = nyuv2_intrinsics(320)
    assert (k.fx, k.fy, k.cx, k.cy) == pytest.approx(
        (259.4289505, 259.7348055, 162.7912245, 126.868083)
    )
    assert nyuv2_intrinsics(640) == NYUV2_INTRINSICS_640
    with pytest.raises(ValueError, match="'fx' must be a positive number"):
        Intrinsics(0.0, 1.0, 0.0, 0.0)


@pytest.mark.parametrize("field, value", [("fx", "500"), ("fy", True), ("cx", None)])
def test_intrinsics_fields_must_be_numbers(field, value):
    given = {"fx": 500, "fy": 500, "cx": 160, "cy": 120, field: value}
    with pytest.raises(ValueError, match=f"k.json: intrinsics field '{field}' must be a number"):
        Intrinsics.from_mapping(given, "k.json")
    assert Intrinsics.from_mapping({**given, field: 7}, "k.json") == Intrinsics(
        **{"fx": 500.0, "fy": 500.0, "cx": 160.0, "cy": 120.0, field: 7.0}
    )


def test_a_frame_is_brought_to_the_working_width_with_its_intrinsics():
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[:, 320:] = 200  # right half bright
    depth = np.ones((480, 640), np.float32)
    depth[::2, ::2] = 2.0  # a checker nearest-neighbour keeps as 2.0 or 1.0, never between
    k = Intrinsics(500.0, 500.0, 320.0, 240.0)
    rgb2, depth2, k2, factor = to_working_width(rgb, depth, k)
    assert factor == 0.5 and rgb2.shape == (240, 320, 3) and depth2.shape == (240, 320)
    assert (k2.fx, k2.fy, k2.cx, k2.cy) == (250.0, 250.0, 160.0, 120.0)
    assert set(np.unique(depth2).tolist()) <= {1.0, 2.0}
    assert rgb2[0, 0, 0] == 0 and rgb2[0, -1, 0] == 200
    same = to_working_width(rgb2, depth2, k2)
    assert same[3] == 1.0 and same[0] is rgb2
    # a one-row strip keeps one row (a quarter of a row, rounded, would be none)
    strip = to_working_width(np.zeros((1, 1280, 3), np.uint8), np.ones((1, 1280), np.float32), k)
    assert strip[0].shape == (1, 320, 3) and strip[1].shape == (1, 320) and strip[3] == 0.25


def test_a_mirrored_frame_moves_its_principal_point():
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[:, 0] = 255
    frame = RGBDFrame(rgb, np.ones((4, 6), np.float32), Intrinsics(5.0, 5.0, 1.5, 2.0))
    mirror = frame.mirrored()
    assert mirror.intrinsics == Intrinsics(5.0, 5.0, 3.5, 2.0)  # 6 - 1 - 1.5
    assert mirror.rgb[0, -1, 0] == 255 and mirror.rgb[0, 0, 0] == 0
    assert mirror.content_hash != frame.content_hash


def test_integer_depth_becomes_metres_with_missing_values_marked():
    raw = np.array([[0, 1500, 2500], [4000, 0, 3000]], np.uint16)
    metres = depth_to_metres(raw, 1000.0, "raw")
    assert np.isnan(metres[0, 0]) and np.isnan(metres[1, 1])
    assert metres[np.isfinite(metres)].tolist() == pytest.approx([1.5, 2.5, 4.0, 3.0])


def _stump(**changes):
    """One tree of three nodes, root split on feature 0 at 0.5, leaves -1 and +1."""
    arrays = dict(
        feature=np.zeros((1, 3), np.int32),
        threshold=np.array([[0.5, 0.0, 0.0]]),
        left=np.array([[1, 1, 2]], np.int32),
        right=np.array([[2, 1, 2]], np.int32),
        missing_left=np.zeros((1, 3), bool),
        value=np.array([[0.0, -1.0, 1.0]]),
        bias=0.25,
        n_features=1,
    )
    return trees.TreeEnsemble(**{**arrays, **changes})


def test_a_stump_walks_by_hand_and_malformed_layouts_are_refused():
    e = _stump()
    assert e.depth == 1
    assert e.decision_function(np.array([[0.0], [0.5], [0.7], [np.nan]])).tolist() == [
        -0.75,  # 0 <= 0.5: left leaf -1, plus the bias
        -0.75,  # the threshold itself goes left
        1.25,
        1.25,  # missing goes right (missing_left is False)
    ]
    three_d = {k: v[None] for k, v in _stump().arrays().items() if np.ndim(v) == 2}
    with pytest.raises(ModelError, match=r"node arrays must be \(trees, nodes\)"):
        trees.TreeEnsemble(**{**_stump().arrays(), **three_d})
    with pytest.raises(ModelError, match="children must come after it"):
        _stump(right=np.array([[0, 1, 2]], np.int32))  # the root's right child is itself
    with pytest.raises(ModelError, match="children must come after it"):
        # node 1 made inner, its right child the root: a cycle through a right child only
        _stump(
            left=np.array([[1, 2, 2]], np.int32),
            right=np.array([[2, 0, 2]], np.int32),
            value=np.array([[0.0, 0.0, 1.0]]),
        )


def test_at_most_max_positives_are_kept_and_frames_without_the_class_give_no_negatives():
    with_class = chain_features([1, 1, 1, 1, 1, 2, 3])
    without = chain_features([2, 2, 3])
    frames = [with_class, without]
    cooc = cooccurrence(frames, 3)
    pairs = paper_pairs(
        frames, 1, cooc, np.random.default_rng(0), max_positives=2, negative_ratio=5.0
    )
    assert len(pairs.positives) == 2 and set(pairs.positives[:, 1]) <= {0, 1, 2, 3, 4}
    # "with_class" (the default): negatives only from the frame holding class 1
    assert set(pairs.negatives[:, 0]) == {0} and sorted(pairs.negatives[:, 1]) == [5, 6]
    every = paper_pairs(
        frames, 1, cooc, np.random.default_rng(0), negative_ratio=5.0, negative_frames="all"
    )
    assert sorted(map(tuple, every.negatives.tolist())) == [(0, 5), (0, 6), (1, 0), (1, 1), (1, 2)]


def test_depth_units_are_refused_past_the_plausible_median_and_for_small_negatives():
    from rlseg_core.io.frame import float_depth_to_metres

    far = np.full((40, 40), 19.5, np.float32)
    assert float_depth_to_metres(far, "far") == pytest.approx(far)  # a 19.5 m hall is read
    with pytest.raises(ValueError, match="median depth is 20.5 m"):
        float_depth_to_metres(far + 1.0, "farther")
    backwards = np.full((40, 40), -0.5, np.float32)
    backwards[:10] = 2.0  # a quarter positive, three quarters between -1 and 0
    with pytest.raises(ValueError, match="75% of the depth values are negative"):
        float_depth_to_metres(backwards, "backwards")


def test_zero_depth_is_missing_not_negative():
    depth = np.full((4, 6), 2.0, np.float32)
    depth[0, :3] = 0.0  # what many cameras write where they measured nothing
    frame = RGBDFrame(np.zeros((4, 6, 3), np.uint8), depth, Intrinsics(5.0, 5.0, 3.0, 2.0))
    assert frame.depth[0, 0] == 0.0
    depth[1, 1] = -0.01
    with pytest.raises(ValueError, match=r"depth contains negative values \(min -0.010\)"):
        RGBDFrame(np.zeros((4, 6, 3), np.uint8), depth, Intrinsics(5.0, 5.0, 3.0, 2.0))


def test_a_one_feature_ensemble_converts_and_walks_as_scikit_learn():
    rng = np.random.default_rng(3)
    X = rng.normal(size=(300, 1))
    y = (X[:, 0] > 0.2).astype(int)
    model = HistGradientBoostingClassifier(max_iter=10, max_depth=2, random_state=0).fit(X, y)
    e = trees.TreeEnsemble.from_estimator(model)
    assert e.n_features == 1
    assert e.decision_function(X) == pytest.approx(model.decision_function(X), abs=1e-9)


def test_a_depth_scale_given_in_metres_per_unit_is_named_with_its_inverse(tmp_path, sample_path):
    from rlseg_core.io.frame import read_depth

    path = sample_path / "depth" / "0060.png"
    with pytest.raises(ValueError, match=r"use --depth-scale 1000 \(depth_scale=1000 in Python\)"):
        read_depth(path, depth_scale=0.001)


def _wide(nodes):
    """One stump padded to ``nodes`` positions (the padding: leaves that point to themselves)."""
    e = _stump()
    pad = nodes - 3
    grow = {k: np.pad(v, ((0, 0), (0, pad))) for k, v in e.arrays().items() if np.ndim(v) == 2}
    for side in ("left", "right"):
        grow[side][0, 3:] = np.arange(3, nodes)
    return {**e.arrays(), **grow, "bias": e.bias, "n_features": e.n_features}


def test_a_tree_may_have_max_nodes_and_no_more():
    assert trees.TreeEnsemble(**_wide(trees.MAX_NODES)).depth == 1
    with pytest.raises(ModelError, match=r"1 trees of 65537 nodes; at most 100000 trees of 65536"):
        trees.TreeEnsemble(**_wide(trees.MAX_NODES + 1))


def test_an_ensemble_may_have_max_trees_and_no_more():
    many = {
        k: np.repeat(v, trees.MAX_TREES + 1, axis=0)
        for k, v in _stump().arrays().items()
        if np.ndim(v) == 2
    }
    with pytest.raises(ModelError, match=r"100001 trees of 3 nodes; at most 100000 trees"):
        trees.TreeEnsemble(**{**_stump().arrays(), **many})


def test_n_features_is_at_most_ten_million_and_inner_nodes_carry_no_value():
    assert _stump(n_features=10**7).n_features == 10**7
    with pytest.raises(ModelError, match="n_features must be a positive integer, got 10000001"):
        _stump(n_features=10**7 + 1)
    with pytest.raises(ModelError, match="inner nodes must carry no leaf value"):
        _stump(value=np.array([[0.5, -1.0, 1.0]]))  # the root is inner


def test_two_channel_colour_is_refused():
    with pytest.raises(ValueError, match=r"rgb has 2 channel\(s\); expected 3"):
        RGBDFrame(np.zeros((4, 6, 2), np.uint8), np.ones((4, 6), np.float32), nyuv2_intrinsics(6))


def test_the_content_key_is_the_first_32_hex_digits_of_the_sha256_of_the_frame():
    import hashlib

    rgb, depth = np.full((4, 6, 3), 7, np.uint8), np.full((4, 6), 1.5, np.float32)
    k = Intrinsics(5.0, 5.0, 3.0, 2.0)
    digest = hashlib.sha256(repr(((4, 6, 3), (5.0, 5.0, 3.0, 2.0))).encode())
    digest.update(rgb.tobytes())
    digest.update(depth.tobytes())
    assert RGBDFrame(rgb, depth, k).content_hash == digest.hexdigest()[:32]


def test_negatives_are_drawn_uniformly_when_no_class_cooccurs():
    # the class's frame holds no negative; the other frame's classes never appear with it
    frames = [chain_features([1, 1]), chain_features([2, 2, 3, 3])]
    cooc = cooccurrence(frames, 3)
    assert cooc[1, 2] == cooc[1, 3] == 0
    drawn = [
        paper_pairs(
            frames, 1, cooc, np.random.default_rng(s), negative_ratio=0.5, negative_frames="all"
        ).negatives[0, 1]
        for s in range(400)
    ]
    assert np.bincount(drawn, minlength=4) / 400 == pytest.approx([0.25] * 4, abs=0.07)


def test_a_sliver_of_a_depth_array_is_refused_from_its_header(tmp_path):
    from rlseg_core.io.frame import read_depth

    np.save(tmp_path / "sliver.npy", np.ones((2, 600), np.float32))
    with pytest.raises(ValueError, match=r"sliver\.npy: image of 600x2 pixels"):
        read_depth(tmp_path / "sliver.npy")


def test_float_colour_gets_a_hint_only_when_it_lies_in_0_to_1():
    rgb = np.full((4, 6, 3), 0.5, np.float32)
    with pytest.raises(ValueError, match=r"floats in \[0, 1\]\?"):
        RGBDFrame(rgb, np.ones((4, 6), np.float32), nyuv2_intrinsics(6))
    with pytest.raises(ValueError, match=r"rgb must be uint8, got float32$"):
        RGBDFrame(rgb * 400, np.ones((4, 6), np.float32), nyuv2_intrinsics(6))


def test_a_stored_bias_must_be_one_number(tmp_path):
    arrays = _stump().arrays()
    np.savez(tmp_path / "e.npz", **{**arrays, "bias": np.array([0.25, 0.5])})
    with pytest.raises(ModelError, match=r"'bias' must be a scalar, got shape \(2,\)"):
        trees.TreeEnsemble.load(tmp_path / "e.npz")


def test_the_far_range_is_the_99th_percentile_of_the_valid_depth():
    from rlseg_core.io.frame import check_depth_units

    # 1000 valid pixels at 0.6 m, the farthest 15 at 2 m: the 99th percentile (by linear
    # interpolation, position 989.01 of the sorted values) is 2 m, the 98th 0.6 m
    depth = np.full((10, 100), 0.6, np.float32)
    depth.flat[-15:] = 2.0
    check_depth_units(depth, "d.png", 1000.0)
    depth.flat[:-5] = 0.6  # now only 5 pixels at 2 m: the 99th percentile is 0.6 m
    with pytest.raises(ValueError, match=r"d\.png: 99% of the depth lies within 0\.6 m"):
        check_depth_units(depth, "d.png", 1000.0)


def test_no_compiled_walk_is_found_where_the_extension_is_missing(monkeypatch):
    import importlib.util

    monkeypatch.setattr(importlib.util, "find_spec", lambda name: None)
    trees.native_walk.cache_clear()
    try:
        assert trees.native_walk() is None
        assert _stump().decision_function(np.array([[0.0], [0.7]])).tolist() == [-0.75, 1.25]
    finally:
        trees.native_walk.cache_clear()


def test_the_crf_search_shifts_the_bias_then_the_pairwise_weights_then_the_bias_again():
    from rlseg_core.segmenter import crf

    # regions 0, 1 are beds (class 4), 2, 3 walls; with no pairwise term a region is object
    # iff sigmoid(logit(p) + bias) > 0.5: bias 0 lays region 0 (Jaccard 100 / 200), bias 1
    # also lays 0.4 and 0.45 (logits -0.41, -0.20) but not 0.1 (-2.20): 200 / 300
    frames = [chain_features([4, 4, 1, 1])]
    probs = [np.array([0.6, 0.4, 0.45, 0.1])]
    assert crf.search_weights(frames, probs, 4, [0.0], [0.0, 1.0]) == (
        crf.CRFWeights(bias=1.0),
        pytest.approx(2 / 3),
    )
    seen = []

    def lowest(scored):
        seen.append([w for _, w in scored])
        return min(scored, key=lambda t: t[0])

    weights, score = crf.search_weights(frames, probs, 4, [0.0, 2.0], [0.0, 1.0], lowest)
    assert [len(c) for c in seen] == [2, 4, 2]
    assert {(w.bias, w.colour, w.spatial) for w in seen[1]} == {
        (0.0, 0.0, 0.0),
        (0.0, 0.0, 2.0),
        (0.0, 2.0, 0.0),
        (0.0, 2.0, 2.0),
    }
    # the lowest score: a pairwise weight smooths the chain into background, Jaccard 0
    assert score == 0.0 and weights.colour + weights.spatial > 0
    tied = [(0.5, crf.CRFWeights(bias=0.0)), (0.5, crf.CRFWeights(bias=1.0))]
    assert crf.first_best(tied)[1].bias == 0.0


def test_empty_backward_and_out_of_range_trees_are_refused():
    empty = {k: v[:0] for k, v in _stump().arrays().items() if np.ndim(v) == 2}
    with pytest.raises(ModelError, match=r"node arrays must be \(trees, nodes\) with at least"):
        trees.TreeEnsemble(**{**_stump().arrays(), **empty})
    with pytest.raises(ModelError, match="children must come after it"):
        # node 1 made inner, its left child the root: a cycle through a left child only
        _stump(
            left=np.array([[1, 0, 2]], np.int32),
            right=np.array([[2, 2, 2]], np.int32),
            value=np.array([[0.0, 0.0, 1.0]]),
        )
    with pytest.raises(ModelError, match="split features must lie in"):
        _stump(feature=np.array([[0, 0, 5]], np.int32))  # a leaf's feature past n_features 1


def test_an_ensemble_of_megabytes_is_read(tmp_path):
    # 60000 stumps: about 5 MB of arrays, well within the 256 MB a stored ensemble may hold
    many = {
        k: np.repeat(v, 60_000, axis=0) for k, v in _stump().arrays().items() if np.ndim(v) == 2
    }
    big = _stump(**many)
    assert sum(v.nbytes for v in big.arrays().values()) > 4 * 2**20
    big.save(tmp_path / "big.npz")
    assert trees.TreeEnsemble.load(tmp_path / "big.npz").feature.shape == (60_000, 3)


def test_a_positive_cap_at_the_count_draws_as_no_cap_and_unlabelled_regions_are_never_negatives():
    # five bed regions, two unlabelled ones (class 0), twelve walls
    frames = [chain_features([4, 4, 4, 4, 4, 0, 0] + [1] * 12)]
    cooc = cooccurrence(frames, 40)

    def draw(**cap):
        pairs = paper_pairs(frames, 4, cooc, np.random.default_rng(0), negative_ratio=1.0, **cap)
        return pairs.positives.tolist(), pairs.negatives.tolist()

    capped, free = draw(max_positives=5), draw()
    assert capped == free  # a cap no smaller than the positives keeps them all and draws nothing
    assert len(free[1]) == 5 and {r for _, r in free[1]} <= set(range(7, 19))
    _, every = draw(negative_frames="all", min_negatives=100)
    assert sorted(r for _, r in every) == list(range(7, 19))  # never the unlabelled 5 and 6
