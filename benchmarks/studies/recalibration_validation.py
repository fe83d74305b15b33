"""A learned recalibration of the categories' posteriors before they are compared, measured by
validation on the train frames.

The ``posterior`` overlap rule and the fill compare each category's estimate of the share of
a region's pixels that are the category, each fitted by that category alone. This measures
whether a recalibration learned across the categories compares them better: one offset
(optionally also one slope) per category on the logit of its posterior, fitted by a
pixel-weighted multinomial likelihood of each region's labelled classes over the laid
categories (L2-penalised towards the identity). The folds and fold models are those of
``combination_validation.py`` (the test frames are never read); the recalibration of each
fold's frames is fitted on the other folds' observations only, and the recalibrated posteriors
are laid and scored as that benchmark does.
Run:
``python -m benchmarks.studies.recalibration_validation --cache CACHE --models-root DIR``
(``--jobs 2``).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
from scipy.optimize import minimize

from benchmarks.common import STUDY_RESULTS, parser, print_table
from benchmarks.studies.combination_validation import (
    add_fold_arguments,
    fold_observations,
    save_rows,
    score_combination,
)
from rlseg_core.segmenter.crf import logit

#: Weight of the penalty pulling slopes to 1 and offsets to 0.
PENALTY = 1e-3


def recalibration(observations, names, slopes: bool) -> tuple[np.ndarray, np.ndarray]:
    """``(slope, offset)`` per category of ``names``: the scores ``slope * logit(posterior) +
    offset`` whose softmax over the categories best explains each region's labelled pixels of
    those categories (slopes all 1 unless ``slopes``)."""
    Z = np.concatenate([np.stack([o.posteriors[n] for n in names], 1) for o in observations])
    Z = logit(Z)
    W = np.concatenate(
        [o.features.label_hist[:, [o.class_ids[n] for n in names]] for o in observations]
    ).astype(np.float64)
    keep = W.sum(axis=1) > 0
    Z, W = Z[keep], W[keep] / W[keep].sum()
    k = len(names)

    def loss(theta):
        a, b = (theta[:k], theta[k:]) if slopes else (np.ones(k), theta)
        S = Z * a + b
        S -= S.max(axis=1, keepdims=True)
        log_p = S - np.log(np.exp(S).sum(axis=1, keepdims=True))
        G = np.exp(log_p) * W.sum(axis=1, keepdims=True) - W
        value = -(W * log_p).sum() + 0.5 * PENALTY * (((a - 1) ** 2).sum() + (b**2).sum())
        grad_b = G.sum(axis=0) + PENALTY * b
        if not slopes:
            return value, grad_b
        return value, np.concatenate([(G * Z).sum(axis=0) + PENALTY * (a - 1), grad_b])

    start = np.concatenate([np.ones(k), np.zeros(k)]) if slopes else np.zeros(k)
    theta = minimize(loss, start, jac=True, method="L-BFGS-B").x
    return (theta[:k], theta[k:]) if slopes else (np.ones(k), theta)


def recalibrated(observations, names, slope: np.ndarray, offset: np.ndarray) -> list:
    """The observations with each category's posterior recalibrated."""
    return [
        replace(
            o,
            posteriors={
                n: 1.0 / (1.0 + np.exp(-(a * logit(o.posteriors[n]) + b)))
                for n, a, b in zip(names, slope, offset, strict=True)
            },
        )
        for o in observations
    ]


def main():
    p = parser(__doc__, "recalibration_validation.json", STUDY_RESULTS)
    add_fold_arguments(p)
    args = p.parse_args()
    registry, splits, names, observations = fold_observations(args)
    ends = np.cumsum([len(held_out) for _, held_out in splits])
    folds = np.split(np.arange(len(observations)), ends[:-1])
    rows = []
    for label, slopes in (("none", None), ("offsets", False), ("slopes and offsets", True)):
        if slopes is None:
            laid = observations
        else:
            laid = []
            for k, fold in enumerate(folds):
                fit = [observations[i] for j, f in enumerate(folds) if j != k for i in f]
                slope, offset = recalibration(fit, names, slopes)
                laid += recalibrated([observations[i] for i in fold], names, slope, offset)
        for fill in (False, True):
            row = score_combination(registry, laid, names, "posterior", fill)
            rows.append({"recalibration": label, **row})
    columns = ["recalibration", "fill", "pixel_accuracy", "mean_accuracy", "mean_iou", "fw_iou"]
    print_table(rows, columns + ["reward_final"])
    save_rows(args, names, observations, rows, penalty=PENALTY)


if __name__ == "__main__":
    main()
