"""Stored trees against scikit-learn on rows with missing values, co-occurrence counts and
negative mining's per-class shares, and the frame's camera geometry, by hand."""

import numpy as np
import pytest
from helpers import chain_features
from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier
from sklearn.tree import DecisionTreeClassifier

from rlseg_core.io.frame import (
    NYUV2_INTRINSICS_640,
    Intrinsics,
    RGBDFrame,
    depth_to_metres,
    nyuv2_intrinsics,
    to_working_width,
)
from rlseg_core.segmenter import trees
from rlseg_core.segmenter.examples import cooccurrence, example_pairs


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
        example_pairs([frame], 1, cooc, np.random.default_rng(s), positive_fraction=0.5).negatives[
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
