"""Segmentation metrics against scikit-learn's, and `rlseg evaluate` on the sample."""

import json

import numpy as np
import pytest
from sklearn.metrics import accuracy_score, jaccard_score, recall_score

from rlseg_core.cli import main
from rlseg_core.metrics import (
    bootstrap_jaccard,
    class_iou,
    paired_bootstrap,
    percentile_interval,
    region_confusion,
    scores,
)


def test_metrics_equal_sklearn_on_small_arrays():
    rng = np.random.default_rng(0)
    n = 5
    gt = rng.integers(0, n + 1, 400)  # 0 = unlabelled, ignored
    gt[gt == 4] = 0  # class 4 absent from the ground truth: left out of the means
    pred = np.where(rng.random(400) < 0.6, gt, rng.integers(0, n + 1, 400))
    hist = np.zeros((400, n + 1), np.int64)
    hist[np.arange(400), gt] = 1  # one pixel per region
    conf = region_confusion(hist, pred, n)
    got = scores(conf, range(1, n + 1))
    m = gt > 0
    present = [c for c in range(1, n + 1) if (gt[m] == c).any()]
    assert got["pixel_accuracy"] == pytest.approx(100 * accuracy_score(gt[m], pred[m]))
    iou = jaccard_score(gt[m], pred[m], labels=present, average=None, zero_division=0)
    assert got["mean_iou"] == pytest.approx(100 * iou.mean())
    assert got["mean_accuracy"] == pytest.approx(
        100 * recall_score(gt[m], pred[m], labels=present, average=None).mean()
    )
    freq = np.array([(gt[m] == c).sum() for c in present]) / m.sum()
    assert got["fw_iou"] == pytest.approx(100 * (freq * iou).sum())
    assert got["per_class_iou"][4] is None or got["per_class_iou"][4] == pytest.approx(0.0)


def test_means_over_classes_without_a_labelled_pixel_are_undefined():
    hist = np.zeros((3, 4), np.int64)
    hist[:, 1] = 5  # every labelled pixel is class 1
    got = scores(region_confusion(hist, np.array([0, 0, 3]), 3), [2, 3])
    assert got["mean_iou"] is None and got["mean_accuracy"] is None
    assert got["pixel_accuracy"] is None and got["fw_iou"] is None
    assert got["per_class_iou"] == {2: None, 3: 0.0}


def test_a_label_subset_is_scored_on_its_own_classes_pixels():
    rng = np.random.default_rng(1)
    n, subset = 6, [2, 5]
    gt = rng.integers(0, n + 1, 600)
    pred = np.where(rng.random(600) < 0.5, gt, rng.integers(0, n + 1, 600))
    pred = np.where(np.isin(pred, subset), pred, 0)  # a subset's map lays its classes only
    hist = np.zeros((600, n + 1), np.int64)
    hist[np.arange(600), gt] = 1
    got = scores(region_confusion(hist, pred, n), subset)
    mine = np.isin(gt, subset)
    assert got["pixel_accuracy"] == pytest.approx(100 * accuracy_score(gt[mine], pred[mine]))
    # the subset's classes laid on other classes' pixels still cost their IoU
    m = gt > 0
    iou = jaccard_score(gt[m], pred[m], labels=subset, average=None)
    assert got["mean_iou"] == pytest.approx(100 * iou.mean())
    freq = np.array([(gt == c).sum() for c in subset]) / mine.sum()
    assert got["fw_iou"] == pytest.approx(100 * (freq * iou).sum())


def test_class_iou_of_a_class_neither_labelled_nor_laid_is_null():
    gt = np.array([1, 1, 2, 0])
    pred = np.array([1, 2, 2, 3])  # class 3 only on an unlabelled pixel, class 4 nowhere
    hist = np.zeros((4, 5), np.int64)
    hist[np.arange(4), gt] = 1
    iou = class_iou(region_confusion(hist, pred, 4), [1, 2, 3, 4])
    assert iou == {1: 0.5, 2: 0.5, 3: None, 4: None}
    assert json.loads(json.dumps(iou)) == {"1": 0.5, "2": 0.5, "3": None, "4": None}


def _pooled_mean(counts, frames):
    """Mean pooled Jaccard (percent) over categories of ``counts`` (C, F, 2) on ``frames``,
    frame by frame (a frame drawn twice counts twice)."""
    return 100 * np.mean([c[frames, 0].sum() / c[frames, 1].sum() for c in counts])


def test_paired_bootstrap_matches_resampling_frame_by_frame():
    rng = np.random.default_rng(1)
    union = rng.integers(50, 500, (3, 40))
    first = np.stack([rng.integers(0, union), union], axis=-1)
    second = np.stack([np.minimum(first[..., 0] + rng.integers(0, 30, (3, 40)), union), union], -1)
    got = paired_bootstrap(first, second, resamples=300, seed=4)
    assert got["difference"] == pytest.approx(
        _pooled_mean(second, np.arange(40)) - _pooled_mean(first, np.arange(40))
    )
    # the same draws, made one frame list at a time
    draws = np.random.default_rng(4).multinomial(40, np.full(40, 1 / 40), size=300)
    spread = [
        _pooled_mean(second, np.repeat(np.arange(40), w))
        - _pooled_mean(first, np.repeat(np.arange(40), w))
        for w in draws
    ]
    assert got["low"] == pytest.approx(np.percentile(spread, 5))
    assert got["high"] == pytest.approx(np.percentile(spread, 95))
    assert got["share_above_zero"] == pytest.approx(np.mean(np.array(spread) > 0))
    assert 0 < got["low"] <= got["difference"] <= got["high"]  # second never scores lower
    same = paired_bootstrap(first, first, resamples=50)
    assert (same["difference"], same["low"], same["high"], same["share_above_zero"]) == (0, 0, 0, 0)


def test_bootstrap_jaccard_redraws_the_frames_for_every_class_alike():
    rng = np.random.default_rng(2)
    union = rng.integers(20, 200, (2, 30))
    counts = np.stack([rng.integers(0, union), union], axis=-1)
    got = bootstrap_jaccard(counts, resamples=200, seed=3)
    draws = np.random.default_rng(3).multinomial(30, np.full(30, 1 / 30), size=200)
    for c in range(2):  # each draw's pooled Jaccard, frame list by frame list
        expected = [
            100
            * counts[c, np.repeat(np.arange(30), w), 0].sum()
            / counts[c, np.repeat(np.arange(30), w), 1].sum()
            for w in draws
        ]
        assert got[:, c] == pytest.approx(expected)
    low, high = percentile_interval(got[:, 0])
    point = 100 * counts[0, :, 0].sum() / counts[0, :, 1].sum()
    assert low < point < high
    assert (low, high) == pytest.approx(tuple(np.percentile(got[:, 0], [5, 95])))
    # a class no frame holds has no Jaccard in any draw
    empty = bootstrap_jaccard(np.zeros((1, 4, 2), np.int64), resamples=5)
    assert np.isnan(empty).all()
    with pytest.raises(ValueError, match=r"\(classes, frames, 2\)"):
        bootstrap_jaccard(counts[0])


def test_paired_bootstrap_refuses_unpaired_counts():
    counts = np.ones((2, 5, 2), np.int64)
    with pytest.raises(ValueError, match=r"\(categories, frames, 2\)"):
        paired_bootstrap(counts, counts[:, :4])
    with pytest.raises(ValueError, match="level"):
        paired_bootstrap(counts, counts, level=1.0)
    with pytest.raises(ValueError, match=r"\(categories, frames, 2\)"):
        paired_bootstrap(counts[0], counts[0])  # (frames, 2): one category without its axis
    with pytest.raises(ValueError, match="resamples >= 1"):
        paired_bootstrap(counts, counts, resamples=0)
    assert set(paired_bootstrap(counts, counts, resamples=1)) >= {"difference", "low", "high"}


@pytest.mark.parametrize("overlap", ["size_ratio", "probability"])
def test_evaluate_command_reports_the_standard_metrics(
    capsys, tmp_path, sample_path, scene_models, cache, overlap
):
    code = main(
        [
            "evaluate",
            "--overlap",
            overlap,
            str(sample_path),
            "--models",
            str(scene_models),
            "--cache",
            str(cache.folder.parent),
            "--labels",
            "wall,floor,ceiling,sofa,table,chair",
            "--json",
            "--confusion",
            str(tmp_path / "conf.png"),
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert code == 0 and out["frames"] == 16 and out["overlap"] == overlap
    assert out["presence_threshold"] == 0
    assert 0 < out["mean_iou"] <= out["fw_iou"] + 50 and 0 < out["pixel_accuracy"] <= 100
    assert set(out["per_class_iou"]) == {"wall", "floor", "ceiling", "sofa", "table", "chair"}
    assert out["per_class_iou"]["floor"] > 30
    assert (tmp_path / "conf.png").stat().st_size > 1000


def test_evaluate_says_when_a_scene_is_scored_on_other_scenes_frames(capsys, sample_path, cache):
    argv = ["evaluate", str(sample_path), "--cache", str(cache.folder.parent)]  # the pack
    argv += ["--scene", "living_room", "--policy", "fixed"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    assert out.startswith("16 frames, 12 classes")
    assert "8 of the 16 of scene living_room; --scene-filter living_room scores those" in out
    assert main([*argv, "--scene-filter", "living_room"]) == 0
    out = capsys.readouterr().out
    assert out.startswith("8 frames, 12 classes") and "--scene-filter" not in out


def test_bootstraps_of_one_pixel_unions_and_their_shapes():
    # one frame whose class covers one pixel, found: every draw is that frame, Jaccard 100
    one = np.array([[[1, 1]]])
    assert bootstrap_jaccard(one, resamples=3).tolist() == [[100.0]] * 3
    assert bootstrap_jaccard(one).shape == (1000, 1)  # 1000 draws unless told
    with pytest.raises(ValueError, match=r"counts of shape \(classes, frames, 2\)"):
        bootstrap_jaccard(np.zeros((1, 2, 3)))
    # the second method finds the one-pixel class, the first does not: 100 points apart in
    # every draw of the single frame
    paired = paired_bootstrap(np.array([[[0, 1]]]), one, resamples=5)
    assert (paired["difference"], paired["low"], paired["high"]) == (100.0, 100.0, 100.0)
