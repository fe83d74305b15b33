"""Combination rules of the binary masks, measured by validation on the train frames.

The 795 train frames are split into seeded folds (``--folds``, default 2); each fold's frames
are segmented by category models trained on the other folds (kept under ``--models-root`` and
reused when current), and the test frames are never read. Every category that each fitting
part can train is laid (``--categories``: ``all`` or a comma-separated list), the
background first and the objects by how many fitting frames contain them (the ``fixed`` order
of a label subset). Each combination (overlap rule, with or without filling the regions no mask
covers; with the default rule, each of ``--presence-thresholds``: a component whose presence
``P(B | CC)`` is below it is not laid) is scored over the pooled validation frames: pixel
accuracy, mean class accuracy, mIoU and fwIoU (percent, over the laid classes), and the
paper's reward (the frequency-weighted Jaccard of the map) after the background, after the
first object and after every object.
Run:
``python -m benchmarks.studies.combination_validation --cache CACHE --models-root DIR [--jobs 2]``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from benchmarks.studies.accuracy_ablation import validation_folds
from rlseg_core.cli.common import mirror_features
from rlseg_core.combine.canvas import DEFAULT_OVERLAP, OVERLAP_RULES
from rlseg_core.combine.mdp import Episode
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import frequency_weighted_jaccard, region_confusion, scores
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.examples import presence_matrix
from rlseg_core.training.categories import trainable_categories
from rlseg_core.training.cross_fit import cross_fitted_observations

#: Every overlap rule measured, with and without filling the leftover regions.
COMBINATIONS = [(rule, fill) for rule in OVERLAP_RULES for fill in (False, True)]

#: Presence thresholds measured with the default overlap rule (0 lays every component).
PRESENCE_THRESHOLDS = "0.3,0.4,0.45,0.5,0.55,0.6"


def laid_names(registry, feature_names, splits, names) -> list[str]:
    """``names`` that every fitting part can train (:func:`trainable_categories`), by how many
    frames of the fitting parts contain them (most first); :func:`scenario_for` then lays the
    background among them first."""
    usable = [
        n
        for n in names
        if all(trainable_categories(registry, fit, [n], feature_names)[0] for fit, _ in splits)
    ]
    frames = [f for fit, _ in splits for f in fit]
    counts = presence_matrix(frames, len(registry.class_names)).sum(axis=0)
    return sorted(usable, key=lambda n: -counts[registry.category(n).class_id])


def combination_confusion(
    registry,
    observations,
    names,
    overlap: str = DEFAULT_OVERLAP,
    fill: bool = True,
    presence_threshold: float = 0.0,
    leftovers=Episode.fill_leftovers,
) -> tuple[np.ndarray, list[float], list[float], list[float]]:
    """The pooled ``(C + 1, C + 1)`` pixel confusion (rows: the observations' labels) of laying
    ``names`` in order on every observation, and each frame's paper reward after the
    background, after the first object and at the end (see :func:`score_combination`)."""
    scenario = scenario_for(registry, names, overlap, presence_threshold)
    n = len(registry.class_names)
    conf = np.zeros((n + 1, n + 1), np.int64)
    background, first, final = [], [], []
    for obs in observations:
        episode = Episode(obs, scenario)
        background.append(episode.value)
        for a in range(scenario.k):
            episode.step(a)
            if a == 0:
                first.append(episode.value)
        if fill:
            leftovers(episode)
        final.append(
            frequency_weighted_jaccard(obs.features, episode.canvas.label, episode.class_ids)
        )
        conf += region_confusion(obs.features.label_hist, episode.canvas.label, n)
    return conf, background, first, final


def score_combination(
    registry,
    observations,
    names,
    overlap: str,
    fill: bool,
    presence_threshold: float = 0.0,
    leftovers=Episode.fill_leftovers,
) -> dict:
    """Metrics of laying ``names`` in order on every observation (see the module docstring);
    with ``fill``, ``leftovers(episode)`` labels the regions no mask covers (by default the
    laid category of the largest expected share)."""
    conf, background, first, final = combination_confusion(
        registry, observations, names, overlap, fill, presence_threshold, leftovers
    )
    measured = scores(conf, [registry.category(name).class_id for name in names])
    return {
        "overlap": overlap,
        "fill": fill,
        "presence_threshold": presence_threshold,
        "pixel_accuracy": measured["pixel_accuracy"],
        "mean_accuracy": measured["mean_accuracy"],
        "mean_iou": measured["mean_iou"],
        "fw_iou": measured["fw_iou"],
        "reward_background": float(np.mean(background)),
        "reward_first": float(np.mean(first)) if first else None,  # None: no object laid
        "reward_final": float(np.mean(final)),
        "per_class_iou": {
            registry.class_names[c - 1]: v for c, v in measured["per_class_iou"].items()
        },
    }


def fold_setup(args):
    """``(registry, cache, train split, its frames' features, folds)`` of a fold-model
    benchmark's arguments."""
    registry = Registry()
    train = open_dataset(args.data, registry.host).subset("train")
    cache = feature_cache(registry, args.cache)
    frames = cache.load_all(train, progress=False)
    return registry, cache, train, frames, validation_folds(frames, args.folds)


def train_mirrors(args, cache, train, frames) -> dict | None:
    """With ``--flip-average``, the features of the left-right mirror of every frame of the
    ``train`` split (whose features are ``frames``, in its order) by the frame's content key
    (computed into the cache when missing); else None."""
    mirrors = mirror_features(args, cache, train)
    if mirrors is None:
        return None
    return {f.content_key: m for f, m in zip(frames, mirrors, strict=True)}


def add_fold_arguments(p) -> None:
    """The options of a benchmark that lays cross-fitted observations of the train frames."""
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models-root", type=Path, required=True, help="fold models (reused)")
    p.add_argument("--categories", default="all", help="'all' or comma-separated categories")
    p.add_argument("--folds", type=int, default=2)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument(
        "--flip-average",
        action="store_true",
        help="observe every frame flip-averaged with its left-right mirror",
    )


def fold_observations(args):
    """``(registry, splits, names, observations)`` of :func:`add_fold_arguments`' options: the
    laid categories (the background first) and every train frame's cross-fitted observation,
    split by split."""
    registry, cache, train, frames, splits = fold_setup(args)
    chosen = laid_names(
        registry, cache.extractor.feature_names, splits, registry.choose(args.categories)
    )
    names = scenario_for(registry, chosen).names  # the background first
    observations = cross_fitted_observations(
        registry,
        cache,
        splits,
        names,
        args.models_root,
        jobs=args.jobs,
        mirrors=train_mirrors(args, cache, train, frames),
    )
    return registry, splits, names, observations


def save_rows(args, names, observations, rows, **extra) -> None:
    """Write a fold benchmark's ``rows`` to ``args.out`` with its split, laid categories and
    ``extra`` fields."""
    split = {"folds": args.folds, "validation_frames": len(observations), "seed": 0}
    payload = {"split": split, "flip_average": bool(getattr(args, "flip_average", False))}
    payload |= {"categories": names, **extra, "rows": rows}
    save(args.out, payload, command_line())


def main():
    p = parser(__doc__, "combination_validation.json", STUDY_RESULTS)
    add_fold_arguments(p)
    p.add_argument(
        "--presence-thresholds",
        default=PRESENCE_THRESHOLDS,
        help="comma-separated presence thresholds tried with the default overlap rule",
    )
    args = p.parse_args()
    thresholds = [float(t) for t in args.presence_thresholds.split(",") if t]
    registry, splits, names, observations = fold_observations(args)
    rows = [score_combination(registry, observations, names, o, f) for o, f in COMBINATIONS]
    rows += [
        score_combination(registry, observations, names, DEFAULT_OVERLAP, fill, t)
        for t in thresholds
        for fill in (False, True)
    ]
    columns = ["overlap", "fill", "presence_threshold", "pixel_accuracy", "mean_accuracy"]
    columns += ["mean_iou", "fw_iou"]
    columns += ["reward_background", "reward_first", "reward_final"]
    print_table(rows, columns)
    save_rows(args, names, observations, rows)


if __name__ == "__main__":
    main()
