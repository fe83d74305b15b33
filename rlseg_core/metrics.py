"""Every score rlseg computes, in one place.

Region masks and maps are scored at pixel level through each region's ground-truth class
histogram (``label_hist``), so the scores are exact without the pixel map:
:func:`pooled_jaccard` (one category's binary masks over frames, from the per-frame counts of
:func:`jaccard_counts`; :func:`paired_bootstrap` says how surely one model's masks beat
another's),
:func:`frequency_weighted_jaccard` (the paper's reward for a label map), and, from a pixel
confusion matrix (:func:`region_confusion`), the per-class Jaccard (IoU) and the metrics the
field reports (:func:`scores`: pixel accuracy, mean class accuracy, mean IoU and
frequency-weighted IoU with weights from the ground truth, as in Long et al.'s FCN paper, in
percent). Unlabelled ground truth (class 0, row 0 of a confusion matrix) is ignored; nothing
laid (column 0) counts as a wrong label.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from rlseg_core.regions.features import FrameFeatures


def region_confusion(label_hist: np.ndarray, predicted: np.ndarray, n_classes: int) -> np.ndarray:
    """``(C + 1, C + 1)`` pixel confusion (rows ground truth, columns prediction) of one frame
    whose regions carry ground-truth histograms ``label_hist`` and predicted labels
    ``predicted``."""
    conf = np.zeros((n_classes + 1, n_classes + 1), np.int64)
    np.add.at(conf.T, predicted, label_hist[:, : n_classes + 1])
    return conf


def summed_confusion(episodes, n_classes: int) -> np.ndarray:
    """The :func:`region_confusion` of the final maps of ``episodes``, summed."""
    conf = np.zeros((n_classes + 1, n_classes + 1), np.int64)
    for ep in episodes:
        conf += region_confusion(ep.obs.features.label_hist, ep.canvas.label, n_classes)
    return conf


def _class_counts(conf: np.ndarray, ids: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per class of ``ids``: labelled ground-truth pixels, correct pixels, and their union with
    the pixels predicted as the class (over labelled ground truth)."""
    gt = conf[ids, :].sum(axis=1).astype(np.float64)
    hit = conf[ids, ids].astype(np.float64)
    pred = conf[1:, ids].sum(axis=0).astype(np.float64)
    return gt, hit, gt + pred - hit


def class_iou(conf: np.ndarray, class_ids: Sequence[int]) -> dict[int, float | None]:
    """Jaccard (IoU, a fraction) of each class of a confusion matrix; None (JSON null) for a
    class neither labelled nor predicted."""
    ids = np.asarray(list(class_ids), np.int64)
    _, hit, union = _class_counts(conf, ids)
    return {
        int(c): (float(h / u) if u > 0 else None) for c, h, u in zip(ids, hit, union, strict=True)
    }


def scores(conf: np.ndarray, class_ids: Sequence[int]) -> dict:
    """Metrics (percent) of a confusion matrix over ``class_ids``: pixel accuracy over the pixels
    labelled with one of them (every labelled pixel when they are all the classes; a label
    subset's map is scored on its own classes' pixels, as the other metrics are), means over
    them (classes absent from the ground truth of every frame are left out, as is customary).
    Each is None when none of ``class_ids`` has a labelled pixel."""
    ids = np.asarray(list(class_ids), np.int64)
    gt, hit, union = _class_counts(conf, ids)
    present = gt > 0
    iou = np.where(union > 0, hit / np.maximum(union, 1), np.nan)
    acc = np.where(present, hit / np.maximum(gt, 1), np.nan)
    return {
        "pixel_accuracy": 100 * float(hit.sum() / gt.sum()) if present.any() else None,
        "mean_accuracy": 100 * float(np.nanmean(acc[present])) if present.any() else None,
        "mean_iou": 100 * float(np.nanmean(iou[present])) if present.any() else None,
        "fw_iou": (
            100 * float(np.nansum(gt[present] / gt.sum() * iou[present])) if present.any() else None
        ),
        "per_class_iou": {
            int(c): (100 * float(v) if np.isfinite(v) else None)
            for c, v in zip(ids, iou, strict=True)
        },
    }


def jaccard_counts(
    frames: Sequence[FrameFeatures], masks: Sequence[np.ndarray], class_id: int
) -> np.ndarray:
    """``(F, 2)`` int64: each frame's intersection and union pixel counts of its region mask
    with ``class_id`` (unlabelled pixels ignored), from which :func:`pooled_jaccard` pools."""
    counts = np.zeros((len(frames), 2), np.int64)
    for i, (f, m) in enumerate(zip(frames, masks, strict=True)):
        labelled = f.label_hist[:, 1:].sum(axis=1)
        hit = f.label_hist[:, class_id]
        counts[i] = hit[m].sum(), labelled[m].sum() + hit[~m].sum()
    return counts


def pooled_jaccard(
    frames: Sequence[FrameFeatures], masks: Sequence[np.ndarray], class_id: int
) -> float:
    """Pixel Jaccard of region masks against the labels, pooled over frames (unlabelled pixels
    ignored)."""
    inter, union = jaccard_counts(frames, masks, class_id).sum(axis=0)
    return float(inter / union) if union > 0 else 0.0


def paired_bootstrap(
    first: np.ndarray,
    second: np.ndarray,
    resamples: int = 2000,
    level: float = 0.9,
    seed: int = 0,
) -> dict:
    """How much ``second`` beats ``first`` in mean pooled Jaccard over categories, and how
    surely: the frames are drawn again with replacement, the same draw for both.

    Parameters
    ----------
    first, second : (C, F, 2) int
        :func:`jaccard_counts` of the same C categories on the same F frames, by two models.
    resamples : int
        Bootstrap draws of F frames.
    level : float
        Coverage of the central interval, in (0, 1).
    seed : int

    Returns
    -------
    dict
        ``difference``: second's mean pooled Jaccard minus first's on the frames as they are
        (percent); ``low``, ``high``: the percentile interval of the resampled differences;
        ``share_above_zero``: the share of draws in which second scores higher.
    """
    first, second = np.asarray(first), np.asarray(second)
    if first.shape != second.shape or first.ndim != 3 or first.shape[2] != 2:
        raise ValueError(
            f"jaccard counts of shape (categories, frames, 2) expected, the same for both; "
            f"got {first.shape} and {second.shape}"
        )
    if resamples < 1 or not 0 < level < 1:
        raise ValueError(f"resamples >= 1 and 0 < level < 1 expected, got {resamples}, {level}")
    n_frames = first.shape[1]
    draws = np.random.default_rng(seed).multinomial(
        n_frames, np.full(n_frames, 1 / n_frames), size=resamples
    )

    def mean_jaccard(counts: np.ndarray, weights: np.ndarray) -> np.ndarray:
        inter, union = weights @ counts[:, :, 0].T, weights @ counts[:, :, 1].T
        return 100 * np.where(union > 0, inter / np.maximum(union, 1), 0.0).mean(axis=-1)

    whole = np.ones((1, n_frames))
    difference = float((mean_jaccard(second, whole) - mean_jaccard(first, whole))[0])
    spread = mean_jaccard(second, draws) - mean_jaccard(first, draws)
    tail = 100 * (1 - level) / 2
    return {
        "difference": difference,
        "low": float(np.percentile(spread, tail)),
        "high": float(np.percentile(spread, 100 - tail)),
        "share_above_zero": float(np.mean(spread > 0)),
    }


def class_jaccard_counts(confusions, class_ids: Sequence[int]) -> np.ndarray:
    """``(C, F, 2)`` int64: the intersection and union pixel counts with each class of
    ``class_ids`` in each frame's confusion matrix (:func:`region_confusion`), what
    :func:`class_iou` pools over the frames."""
    ids = np.asarray(list(class_ids), np.int64)
    confusions = list(confusions)
    counts = np.zeros((len(ids), len(confusions), 2), np.int64)
    for k, conf in enumerate(confusions):
        _, hit, union = _class_counts(conf, ids)
        counts[:, k] = np.stack([hit, union], axis=1).astype(np.int64)
    return counts


def bootstrap_jaccard(counts: np.ndarray, resamples: int = 1000, seed: int = 0) -> np.ndarray:
    """``(resamples, C)`` pooled Jaccards (percent) of ``counts`` (``(C, F, 2)``, see
    :func:`class_jaccard_counts`) over the frames drawn again with replacement, the same draw
    for every class (NaN where a draw holds no pixel of a class); their percentiles
    (:func:`percentile_interval`) give each class's interval and, averaged over classes, the
    mean's."""
    counts = np.asarray(counts)
    if counts.ndim != 3 or counts.shape[2] != 2:
        raise ValueError(f"counts of shape (classes, frames, 2) expected, got {counts.shape}")
    if resamples < 1:
        raise ValueError(f"resamples >= 1 expected, got {resamples}")
    n_frames = counts.shape[1]
    draws = np.random.default_rng(seed).multinomial(
        n_frames, np.full(n_frames, 1 / n_frames), size=resamples
    )
    inter, union = draws @ counts[:, :, 0].T, draws @ counts[:, :, 1].T
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(union > 0, 100 * inter / union, np.nan)


def percentile_interval(values: np.ndarray, level: float = 0.9, axis: int = 0) -> np.ndarray:
    """The central ``level`` percentile interval of ``values`` along ``axis`` (NaNs left out):
    ``low`` and ``high`` stacked on a last axis."""
    tail = 100 * (1 - level) / 2
    return np.stack(
        [
            np.nanpercentile(values, tail, axis=axis),
            np.nanpercentile(values, 100 - tail, axis=axis),
        ],
        axis=-1,
    )


def frequency_weighted_jaccard(features, label: np.ndarray, class_ids) -> float:
    """The paper's reward: ``sum_c w_c * JI_c`` over ``class_ids``, for a region label map.

    ``w_c`` is the fraction of the image's pixels predicted as ``c`` and ``JI_c`` the pixel
    Jaccard of class ``c`` against the ground truth; unlabelled ground truth is ignored.
    """
    hist = features.label_hist
    n_classes = hist.shape[1]
    labelled = hist[:, 1:].sum(axis=1)
    inter = np.bincount(label, hist[np.arange(label.size), label], minlength=n_classes)
    predicted = np.bincount(label, labelled, minlength=n_classes)
    union = predicted + hist.sum(axis=0) - inter
    weight = np.bincount(label, features.pixel_count, minlength=n_classes) / float(
        features.pixel_count.sum()
    )
    ids = np.asarray([c for c in class_ids if c > 0], np.int64)
    jaccard = np.where(union[ids] > 0, inter[ids] / np.maximum(union[ids], 1), 0.0)
    return float(np.sum(weight[ids] * jaccard))


def format_percent(value: float | None, signed: bool = False) -> str:
    """A percentage to one decimal (with its sign if ``signed``), ``"-"`` for None (undefined)."""
    return "-" if value is None else (f"{value:+.1f}" if signed else f"{value:.1f}")
