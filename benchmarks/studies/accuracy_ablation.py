"""Accuracy levers of the category segmenters, measured by validation on the train frames.

The 795 train frames are split once (seed 0) into 80% for fitting and 20% for validation, or
with ``--folds k`` into k folds, each validated by models fitted on the others; the test frames
are never read. Each variant overrides segmenter parameters of the measured categories, is
trained on the fitting frames (which hold out their own calibration frames inside ``fit``) and
scored by the pooled Jaccard (percent) of its unary (``p > 0.5``) and CRF masks on the
validation frames (with folds: pooled over all of them, so every train frame is validated once).
The features are those of the registry (``$RLSEG_REGISTRY`` or the built-in one), so a registry
with other ``feature_block_params`` measures the variants on other features (its cache made by
``rlseg features`` under the same registry); the results record the parameters, and each
validation frame's intersection and union counts per category go beside them
(``NAME.counts.npz``), so that ``--compare BASE.json OTHER.json ...`` can say how surely a
variant beats another: a paired bootstrap over the validation frames of the difference in mean
Jaccard, with its 90% interval.
Run: ``python -m benchmarks.studies.accuracy_ablation --cache CACHE [--variants a,b] [--folds k]
[--jobs 2]``.
"""

from __future__ import annotations

import shlex
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import (
    STUDY_RESULTS,
    command_line,
    override_params,
    parser,
    print_table,
    save,
)
from rlseg_core.config.registry import Registry
from rlseg_core.io.atomic import write_with
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import jaccard_counts, paired_bootstrap
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.loading import binary_masks, load_segmenter
from rlseg_core.training.categories import evaluate_binary, train_categories
from rlseg_core.training.cross_fit import kfold_frames

#: Categories every table shows one by one: the background and five frequent objects.
SHOWN = ["wall", "floor", "ceiling", "bed", "chair", "table", "sofa", "pillow"]

#: The paper's unary: AdaBoost of 100 depth-2 trees, 4000 positives, as many negatives, from
#: the frames that hold the class, without region context.
PAPER = {
    "classifier": "adaboost",
    "n_estimators": 100,
    "max_depth": 2,
    "max_positives": 4000,
    "negative_ratio": 1.0,
    "negative_frames": "with_class",
    "context": [],
}

#: Each variant overrides the shipped segmenter parameters of the measured categories; the
#: first is the shipped configuration itself, the baseline of ``--compare``.
VARIANTS = {
    "shipped": {},
    "the paper's unary": PAPER,
    "AdaBoost of 300 depth-3 trees": {
        "classifier": "adaboost",
        "n_estimators": 300,
        "max_depth": 3,
    },
    "200 trees": {"n_estimators": 200},
    "learning rate 0.07": {"hgb_learning_rate": 0.07},
    "learning rate 0.13": {"hgb_learning_rate": 0.13},
    "15 leaves": {"max_leaf_nodes": 15},
    "positives above 60%": {"positive_fraction": 0.6},
    "positives above 80% (the paper's)": {"positive_fraction": 0.8},
    "2 negatives per positive": {"negative_ratio": 2.0},
    "at least 40000 negatives": {"min_negatives": 40000},
    "negatives only from frames with the class": {"negative_frames": "with_class"},
    "15% of frames held out": {"holdout": 0.15},
    "40% of frames held out": {"holdout": 0.4},
    "no pairwise term": {"crf_grid": [0.0]},
    "threshold shift up to +1": {"bias_grid": [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0]},
    "one ring of neighbours above and below": {"context": ["vertical"]},
    "no region context": {"context": []},
    "place in the room": {"context": ["vertical", "vertical_ring", "room"]},
    "frame mean": {"context": ["vertical", "vertical_ring", "frame"]},
}


def validation_split(frames, fraction: float = 0.2, seed: int = 0):
    """A fixed, seeded split of the train frames into fitting and validation frames."""
    order = np.random.default_rng(seed).permutation(len(frames))
    n_val = int(round(fraction * len(frames)))
    return [frames[i] for i in sorted(order[n_val:])], [frames[i] for i in sorted(order[:n_val])]


def validation_folds(frames, folds: int, seed: int = 0):
    """``[(fit, validate)]``: the seeded 80/20 split (``folds=1``) or a seeded k-fold partition
    of the train frames."""
    if folds == 1:
        return [validation_split(frames, seed=seed)]
    return kfold_frames(frames, folds, seed)


def validate(registry, cache, splits, names, jobs) -> tuple[list[dict], np.ndarray, float]:
    """Per-category pooled Jaccard over the validation frames of ``splits``, their per-frame
    counts (``(2, C, F, 2)``: unary then CRF, :func:`~rlseg_core.metrics.jaccard_counts` of each
    category) and the training seconds summed over the splits."""
    seconds, frames, masks = 0.0, [], {n: ([], []) for n in names}
    for fit, val in splits:
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            train_categories(registry, cache, fit, names, tmp, jobs=jobs, progress=False)
            seconds += time.perf_counter() - start
            models = {n: load_segmenter(registry, tmp, n, cache.extractor) for n in names}
            # one category's masks per job
            per = parallel_map(
                lambda name: binary_masks({name: models[name]}, val)[name],  # noqa: B023
                names,
                jobs=jobs,
                progress=False,
            )
            for name, (unary, crf_masks) in zip(names, per, strict=True):
                masks[name][0].extend(unary)
                masks[name][1].extend(crf_masks)
        frames += val
    counts = np.array(
        [
            [jaccard_counts(frames, masks[n][kind], models[n].category.class_id) for n in names]
            for kind in (0, 1)
        ]
    )
    return evaluate_binary(models, frames, masks), counts, seconds


def counts_path(results: Path) -> Path:
    """Where the per-frame counts of the results file ``results`` are kept (beside it)."""
    return results.with_name(results.stem + ".counts.npz")


def save_counts(path: Path, variants, counts, frame_ids, names) -> None:
    """Write the per-frame counts of every measured variant (``(2, C, F, 2)`` each) as plain
    arrays, atomically."""
    arrays = {
        "variants": np.array(variants, str),
        "counts": np.array(counts, np.int64),
        "frames": np.array(frame_ids, str),
        "categories": np.array(names, str),
    }
    write_with(path, lambda tmp: np.savez_compressed(tmp, **arrays))


def load_counts(results: Path) -> dict:
    """The per-frame counts beside the results file ``results``: ``variants``, ``counts``
    ``(V, 2, C, F, 2)``, ``frames`` and ``categories``; a missing or malformed file is named."""
    path = counts_path(results)
    if not path.is_file():
        raise SystemExit(
            f"{path}: no per-frame counts beside {results} (runs before they were kept)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            data = {k: z[k] for k in ("variants", "counts", "frames", "categories")}
    except (OSError, ValueError, KeyError) as e:
        raise SystemExit(f"{path}: not a per-frame counts file ({e})") from None
    shape = (len(data["variants"]), 2, len(data["categories"]), len(data["frames"]), 2)
    if data["counts"].shape != shape:
        raise SystemExit(f"{path}: counts of shape {data['counts'].shape}, expected {shape}")
    return data


def compare(base: Path, others: list[Path], out: Path, command: str) -> None:
    """Paired bootstrap over the validation frames of every variant of ``others`` against the
    first variant of ``base``: the difference in mean unary and CRF Jaccard with a 90%
    interval, each row naming its results file (the same variant may have run on other
    features); printed and written to ``out``."""
    reference = load_counts(base)
    rows = []
    for path in others:
        run = load_counts(path)
        for key in ("frames", "categories"):
            if not np.array_equal(run[key], reference[key]):
                raise SystemExit(f"{path}: other {key} than {base}; a paired comparison needs both")
        for variant, counts in zip(run["variants"], run["counts"], strict=True):
            row = {"results": Path(path).name, "variant": str(variant)}
            for kind, name in enumerate(("unary", "crf")):
                result = paired_bootstrap(reference["counts"][0][kind], counts[kind])
                row.update({f"{name}_{k}": v for k, v in result.items()})
            rows.append(row)
    print(f"against {reference['variants'][0]}:")
    print_table(
        rows,
        [
            "results",
            "variant",
            "crf_difference",
            "crf_low",
            "crf_high",
            "crf_share_above_zero",
            "unary_difference",
            "unary_low",
            "unary_high",
        ],
    )
    save(out, {"baseline": str(reference["variants"][0]), "level": 0.9, "rows": rows}, command)


def main():
    p = parser(__doc__, "accuracy_ablation.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, help="the feature cache (required unless --compare)")
    p.add_argument(
        "--categories",
        default=",".join(SHOWN),
        help="comma-separated categories, or 'paper': the background and every scene's objects",
    )
    p.add_argument(
        "--variants", help="comma-separated indices into the variant list (default: all)"
    )
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument(
        "--folds", type=int, default=1, help="k-fold validation (1: one seeded 80/20 split)"
    )
    p.add_argument(
        "--compare",
        type=Path,
        nargs="+",
        metavar="JSON",
        help="instead of measuring: the variants of the other results files against the first "
        "one's, by a paired bootstrap over the validation frames (their .counts.npz files)",
    )
    args = p.parse_args()
    if args.compare:
        if len(args.compare) < 2:
            p.error("--compare takes the baseline's results file and at least one other")
        return compare(
            args.compare[0], args.compare[1:], args.out, "python " + shlex.join(sys.argv)
        )
    if args.cache is None:
        p.error("--cache is required to measure")
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    names = registry.select(
        registry.scene_categories() if args.categories == "paper" else args.categories
    )
    cache = feature_cache(registry, args.cache)
    splits = validation_folds(cache.load_all(dataset.subset("train"), progress=False), args.folds)
    chosen = list(VARIANTS.items())
    if args.variants:
        chosen = [chosen[int(i)] for i in args.variants.split(",")]
    original = {n: registry.categories[n] for n in names}
    rows, per_category, counts = [], {}, {}
    frame_ids = [f.frame_id for _, val in splits for f in val]
    for variant, params in chosen:
        override_params(registry, original, params)
        result, counts[variant], seconds = validate(registry, cache, splits, names, args.jobs)
        per_category[variant] = result
        rows.append(
            {
                "variant": variant,
                "unary": 100 * float(np.mean([r["jaccard_unary"] for r in result])),
                "crf": 100 * float(np.mean([r["jaccard_crf"] for r in result])),
                "train_s": round(seconds, 1),
            }
        )
        print(
            f"{variant}: "
            + ", ".join(f"{r['category']} {100 * r['jaccard_crf']:.1f}" for r in result),
            f"({seconds:.0f} s)",
            flush=True,
        )
        # after every variant
        save(
            args.out,
            {
                "split": {
                    "folds": args.folds,
                    "fit_frames": len(splits[0][0]),
                    "validation_frames": sum(len(v) for _, v in splits),
                    "seed": 0,
                },
                "categories": names,
                "feature_blocks": [name for name, _ in cache.extractor.blocks],
                "feature_block_params": registry.config.defaults["feature_block_params"],
                "superpixelizer_params": registry.config.defaults["superpixelizer_params"],
                "rows": rows,
                "per_category": per_category,
            },
            command_line(),
        )
        save_counts(counts_path(args.out), list(counts), list(counts.values()), frame_ids, names)
    registry.categories.update(original)
    print_table(rows, ["variant", "unary", "crf", "train_s"])


if __name__ == "__main__":
    main()
