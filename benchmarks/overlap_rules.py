"""Which overlap rule and fill make the better 40-class map, measured on the train frames only.

The 795 train frames are split as in ``accuracy_ablation.py`` (seed 0: 80% to fit, 20% to
validate, or ``--folds k``). Every category with labelled pixels in the fitting frames is
trained on them; the validation frames are segmented with all of them, the objects laid in the
fixed order of the fitting frames' class frequency (as ``rlseg evaluate --labels all`` does with
a pack), and each combination (overlap rule, with and without ``fill``) is scored over the 40
classes (percent). The test frames are never read.

Run: ``python benchmarks/overlap_rules.py --cache CACHE [--folds k] [--jobs 2]`` (writes
``benchmarks/results/overlap_rules.json``).
"""

from __future__ import annotations

import itertools
import sys
import tempfile
from pathlib import Path

import numpy as np
from accuracy_ablation import validation_folds
from common import parser, print_table, save

from rlseg_core.combine.canvas import OVERLAP_RULES
from rlseg_core.combine.play import play_policy
from rlseg_core.combine.policy import make_policy
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.config.registry import Registry
from rlseg_core.experiments.scenes import observe_frames
from rlseg_core.io.cache import FeatureCache
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import region_confusion, scores
from rlseg_core.regions.features import make_extractor
from rlseg_core.segmenter.training import load_models, train_categories

#: The combinations compared: (overlap rule, fill).
COMBINATIONS = list(itertools.product(OVERLAP_RULES, (False, True)))
METRICS = ("pixel_accuracy", "mean_accuracy", "mean_iou", "fw_iou")


def frequency_order(registry, frames) -> list[str]:
    """Every category with labelled pixels in ``frames``: the background first, then the
    objects found in the most frames first."""
    present = np.zeros(len(registry.class_names) + 1, np.int64)
    for f in frames:
        present += f.label_hist.sum(axis=0) > 0
    frames_of = {n: int(present[c.class_id]) for n, c in registry.categories.items()}
    trained = [n for n in registry.categories if frames_of[n] > 0]
    background = [n for n in registry.background if n in trained]
    objects = sorted((n for n in trained if n not in background), key=lambda n: -frames_of[n])
    return background + objects


def main() -> None:
    p = parser(__doc__.splitlines()[0], "overlap_rules.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument(
        "--folds", type=int, default=1, help="k-fold validation (1: one seeded 80/20 split)"
    )
    args = p.parse_args()
    registry = Registry()
    cache = FeatureCache(args.cache, make_extractor(registry))
    dataset = open_dataset(args.data, registry.host)
    splits = validation_folds(cache.load_all(dataset.subset("train"), progress=False), args.folds)
    n = len(registry.class_names)
    confusions = {c: np.zeros((n + 1, n + 1), np.int64) for c in COMBINATIONS}
    for fit, val in splits:
        names = frequency_order(registry, fit)
        with tempfile.TemporaryDirectory() as tmp:
            train_categories(registry, cache, fit, names, tmp, jobs=args.jobs)
            models = load_models(registry, tmp, names, cache.extractor)
        observations = observe_frames(val, models, jobs=args.jobs)
        for overlap, fill in COMBINATIONS:
            scenario = scenario_for(registry, names, overlap)
            policy = make_policy(registry, "fixed", scenario)
            for obs in observations:
                episode, _ = play_policy(obs, policy, scenario, fill=fill)
                confusions[overlap, fill] += region_confusion(
                    obs.features.label_hist, episode.canvas.label, n
                )
    rows = []
    for (overlap, fill), conf in confusions.items():
        measured = scores(conf, list(range(1, n + 1)))
        rows.append(
            {
                "overlap": overlap,
                "fill": fill,
                **{k: measured[k] for k in METRICS},
            }
        )
    print_table(rows, ["overlap", "fill", *METRICS])
    save(
        args.out,
        {
            "split": {
                "folds": args.folds,
                "validation_frames": sum(len(v) for _, v in splits),
                "seed": 0,
            },
            "rows": rows,
        },
        " ".join(["python"] + sys.argv),
    )


if __name__ == "__main__":
    main()
