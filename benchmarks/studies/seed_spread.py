"""How much the binary segmenters' test Jaccard moves with the training seed.

The seed of a category's segmenter drives its example draws (positives and co-occurrence
negatives) and the split of its training frames into fitting and calibration frames; the
features do not depend on it. For each seed this study trains the 29 categories of the paper's
scenes on the 795 train frames (into ``MODELS/seed<N>``; an up-to-date folder is reused), scores
each category's CRF mask on the test frames as ``binary_jaccard`` does, and reports per category
and for the mean of the 29: each seed's pooled Jaccard, their mean, standard deviation and
range. The test frames are read to report only; nothing is chosen by them.

Run: ``python -m benchmarks.studies.seed_spread --cache CACHE --models DIR [--seeds 0,1,2]
[--jobs 2]``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from benchmarks.common import (
    STUDY_RESULTS,
    command_line,
    override_params,
    parser,
    print_table,
    save,
    seed_stats,
)
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.training.categories import evaluate_binary, train_categories


def spread(per_seed: dict[int, dict[str, float]], names: list[str]) -> list[dict]:
    """One row per category and one for the mean over ``names``: the Jaccard (percent) of each
    seed, their mean, sample standard deviation and range."""
    seeds = sorted(per_seed)
    table = {n: [100 * per_seed[s][n] for s in seeds] for n in names}
    table["mean"] = [100 * float(np.mean([per_seed[s][n] for n in names])) for s in seeds]
    return [{"category": name, **seed_stats(seeds, values)} for name, values in table.items()]


def main():
    p = parser(__doc__, "seed_spread.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models", type=Path, required=True, help="folder of the seeds' models")
    p.add_argument("--seeds", default="0,1,2", help="comma-separated segmenter seeds")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    registry = Registry()
    names = registry.scene_categories()
    cache = feature_cache(registry, args.cache)
    dataset = open_dataset(args.data, registry.host)
    train = cache.load_all(dataset.subset("train"), progress=False)
    test = cache.load_all(dataset.subset("test"), progress=False)
    original = {n: registry.categories[n] for n in names}
    per_seed = {}
    for seed in seeds:
        folder = args.models / f"seed{seed}"
        override_params(registry, original, {"seed": seed})
        train_categories(registry, cache, train, names, folder, jobs=args.jobs, reuse=True)
        models = {n: load_segmenter(registry, folder, n, cache.extractor) for n in names}
        per_seed[seed] = {r["category"]: r["jaccard_crf"] for r in evaluate_binary(models, test)}
        print(f"seed {seed}: mean {100 * np.mean(list(per_seed[seed].values())):.2f}", flush=True)
    rows = spread(per_seed, names)
    print_table(rows, ["category", *[f"seed{s}" for s in seeds], "mean", "sd", "range"])
    summary = {
        "mean_of_29": rows[-1],
        "median_category_sd": float(np.median([r["sd"] for r in rows[:-1]])),
        "largest_category_range": max(rows[:-1], key=lambda r: r["range"]),
    }
    print(
        f"mean of 29: {rows[-1]['mean']:.2f} +- {rows[-1]['sd']:.2f} (sd over {len(seeds)} "
        f"seeds); per category, median sd {summary['median_category_sd']:.2f} points"
    )
    save(
        args.out,
        {"seeds": seeds, "rows": rows, **summary, "feature_hash": cache.extractor.config_hash},
        command_line(),
    )


if __name__ == "__main__":
    main()
