"""An otherprop category learned from noisy positives, measured by validation on the train frames.

NYUv2's train labels merge class 40 (otherprop) with unlabelled: the shared data mark those
pixels in ``label40_ambiguous/`` and suggest treating them as noisy positives. Here an
otherprop model is trained that way, on the folds and beside the fold models of
``combination_validation.py`` (for otherprop's training alone, each region's ambiguous pixels
count as class 40; every other category's fold model is read, never retrained), and laid with
every trainable category in the default 40-class map (training-frequency order, the default
overlap rule and fill). The test frames are never read.

Train frames have no true otherprop pixel, so the gain cannot be measured on them, only what
it costs and what it claims: the pixel accuracy and mIoU of the 39 trained classes over the
labelled pixels, with and without otherprop, the ambiguous pixels the map gives otherprop
(``claimed``) and the labelled pixels it takes. If a share ``q`` of the claimed pixels is
truly otherprop, the 40-class pixel accuracy gains ``q * claimed`` correct pixels against the
correct pixels lost; ``break_even_q`` is the share at which the two balance.
Run: ``python -m benchmarks.studies.otherprop_validation --cache CACHE --models-root DIR
--otherprop-root DIR2 [--jobs 2]``.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import STUDY_RESULTS, parser, print_table
from benchmarks.studies.combination_validation import (
    add_fold_arguments,
    combination_confusion,
    fold_setup,
    laid_names,
    save_rows,
)
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.metrics import scores
from rlseg_core.pipeline.run import observe_frames
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.categories import train_categories

OTHERPROP = "otherprop"


def with_ambiguous_as_class(features, mask_path: Path, class_id: int):
    """``features`` with the pixels ``mask_path`` marks (non-zero) moved, region by region, from
    unlabelled to ``class_id`` in the label histogram."""
    mask = cv2.imread(str(mask_path), cv2.IMREAD_UNCHANGED)
    if mask is None or mask.shape != features.regions.shape:
        raise SystemExit(f"{mask_path}: expected a {features.regions.shape} ambiguity mask")
    counts = np.bincount(
        features.regions.ravel(), (mask.ravel() > 0).astype(np.int64), features.n_regions
    ).astype(features.label_hist.dtype)
    hist = features.label_hist.copy()
    if (hist[:, 0] < counts).any():
        raise SystemExit(f"{mask_path}: marks labelled pixels as ambiguous")
    hist[:, 0] -= counts
    hist[:, class_id] += counts
    return replace(features, label_hist=hist)


def observations_with_otherprop(args, registry, cache, splits, names):
    """Every train frame's cross-fitted observation (ambiguous pixels labelled otherprop) under
    the fold models of ``names`` and an otherprop model trained on the same fitting frames."""
    class_id = registry.category(OTHERPROP).class_id
    masks = args.data / "label40_ambiguous"
    observations = []
    for k, (fit, held_out) in enumerate(splits):
        fit, held_out = (
            [with_ambiguous_as_class(f, masks / f"{f.frame_id}.png", class_id) for f in part]
            for part in (fit, held_out)
        )
        folder, others = args.otherprop_root / f"fold{k}", args.models_root / f"fold{k}"
        # the other categories' fold models must be current for these fitting frames
        train_categories(registry, cache, fit, names, others, reuse=True, read_only=True)
        train_categories(registry, cache, fit, [OTHERPROP], folder, jobs=args.jobs, reuse=True)
        models = load_models(registry, others, names, cache.extractor)
        models |= load_models(registry, folder, [OTHERPROP], cache.extractor)
        observations += observe_frames(held_out, models, jobs=args.jobs)
    return observations


def cost_and_claim(registry, observations, laid, trained) -> dict:
    """Scores over the labelled pixels of the ``trained`` classes and otherprop's claim when
    ``laid`` are laid (the default overlap rule, filled)."""
    conf = combination_confusion(registry, observations, laid)[0]
    ids = np.array([registry.category(n).class_id for n in trained])
    op = registry.category(OTHERPROP).class_id
    labelled = conf.copy()
    labelled[op, :] = 0  # ambiguous pixels: unscored, as in any evaluation on the train frames
    measured = scores(labelled, ids)
    return {
        "otherprop laid": OTHERPROP in laid,
        "pixel_accuracy": measured["pixel_accuracy"],
        "mean_iou": measured["mean_iou"],
        "correct": int(conf[ids, ids].sum()),
        "ambiguous": int(conf[op].sum()),
        "claimed": int(conf[op, op]),
        "labelled_taken": int(conf[ids, op].sum()),
    }


def main():
    p = parser(__doc__, "otherprop_validation.json", STUDY_RESULTS)
    add_fold_arguments(p)
    p.add_argument(
        "--otherprop-root", type=Path, required=True, help="otherprop's fold models (reused)"
    )
    args = p.parse_args()
    registry, cache, _, frames, splits = fold_setup(args)
    trained = laid_names(
        registry, cache.extractor.feature_names, splits, registry.choose(args.categories)
    )
    names = scenario_for(registry, trained).names  # the background first
    observations = observations_with_otherprop(args, registry, cache, splits, names)
    rows = [
        cost_and_claim(registry, observations, laid, names) for laid in (names, names + [OTHERPROP])
    ]
    without, with_otherprop = rows
    lost = without["correct"] - with_otherprop["correct"]
    with_otherprop["break_even_q"] = lost / max(with_otherprop["claimed"], 1)
    columns = ["otherprop laid", "pixel_accuracy", "mean_iou", "ambiguous", "claimed"]
    print_table(rows, columns + ["labelled_taken", "break_even_q"])
    save_rows(args, names, observations, rows)


if __name__ == "__main__":
    main()
