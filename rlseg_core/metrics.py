"""The semantic-segmentation metrics the field reports, from a pixel confusion matrix.

Pixel accuracy, mean class accuracy, mean IoU and frequency-weighted IoU (weights from the
ground truth, as in Long et al.'s FCN paper), in percent. Row ``0`` of the confusion matrix
(unlabelled ground truth) is ignored; column ``0`` (nothing laid) counts as a wrong label.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np


def region_confusion(label_hist: np.ndarray, predicted: np.ndarray, n_classes: int) -> np.ndarray:
    """``(C + 1, C + 1)`` pixel confusion (rows ground truth, columns prediction) of one frame
    whose regions carry ground-truth histograms ``label_hist`` and predicted labels ``predicted``."""
    conf = np.zeros((n_classes + 1, n_classes + 1), np.int64)
    np.add.at(conf.T, predicted, label_hist[:, : n_classes + 1])
    return conf


def scores(conf: np.ndarray, class_ids: Sequence[int]) -> dict:
    """Metrics (percent) of a confusion matrix over ``class_ids`` (classes absent from the ground
    truth of every frame are left out of the means, as is customary)."""
    ids = np.asarray(list(class_ids), np.int64)
    labelled = conf[1:, :]
    gt = conf[ids, :].sum(axis=1).astype(np.float64)
    hit = conf[ids, ids].astype(np.float64)
    pred = conf[1:, ids].sum(axis=0).astype(np.float64)
    union = gt + pred - hit
    present = gt > 0
    iou = np.where(union > 0, hit / np.maximum(union, 1), np.nan)
    acc = np.where(present, hit / np.maximum(gt, 1), np.nan)
    total = float(labelled.sum())
    return {
        "pixel_accuracy": 100 * float(np.trace(conf[1:, 1:]) / max(total, 1)),
        "mean_accuracy": 100 * float(np.nanmean(acc[present])) if present.any() else 0.0,
        "mean_iou": 100 * float(np.nanmean(iou[present])) if present.any() else 0.0,
        "fw_iou": 100 * float(np.nansum(gt[present] / max(gt.sum(), 1) * iou[present])),
        "per_class_iou": {int(c): (100 * float(v) if np.isfinite(v) else None) for c, v in zip(ids, iou)},
    }
