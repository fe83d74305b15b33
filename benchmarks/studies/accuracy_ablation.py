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
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from rlseg_core.config.parameters import without_retired
from rlseg_core.config.registry import Registry
from rlseg_core.errors import ParameterError
from rlseg_core.io.atomic import write_with
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import jaccard_counts, paired_bootstrap
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.boosted_crf import RETIRED
from rlseg_core.segmenter.loading import binary_masks, load_segmenter
from rlseg_core.training.categories import evaluate_binary, train_categories
from rlseg_core.training.cross_fit import kfold_frames

#: Feature blocks of the runs made before the cache recorded its blocks.
FIRST_BLOCKS = ["colour", "texture", "geometry", "perspective"]

#: Categories every table shows one by one: the background and five frequent objects.
SHOWN = ["wall", "floor", "ceiling", "bed", "chair", "table", "sofa", "pillow"]


BASE = {
    "classifier": "adaboost",
    "n_estimators": 100,
    "max_depth": 2,
    "max_positives": 4000,
    "negative_ratio": 1.0,
    "negative_frames": "with_class",
    "context": [],
}
MORE_DATA = {"max_positives": 12000, "negative_ratio": 3.0, "negative_frames": "all"}
CONTEXT = {"context": ["neighbours", "frame"]}
HGB = {"classifier": "hgb", "n_estimators": 300, "max_depth": 6, "max_leaf_nodes": 31}
GATE = {"gate_grid": [0.0, 0.2, 0.3, 0.4, 0.5, 0.6]}
ALL_DATA = {"max_positives": None, "min_negatives": 40000}
AUTO = {"auto_context_folds": 2}
NORMAL = {"normal_grid": [0.0, 0.5, 1.0, 2.0, 4.0]}
REFIT = {"refit": True}
CROSS_FIT = {"calibration_folds": 2}
WIDE_BIAS = {"bias_grid": [-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0]}
CHOSEN = {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **WIDE_BIAS}
ALL_BLOCKS = {"feature_blocks": None}
SIX_BLOCKS = ["colour", "texture", "local_pattern", "geometry", "surface_shape", "perspective"]
TEXTONS = {"feature_blocks": [*SIX_BLOCKS, "texton"]}
BOTH_TEXTONS = {"feature_blocks": [*SIX_BLOCKS, "texton", "geometry_texton"]}
#: The default's context: the neighbours above and below, one and two steps away.
TWO_RINGS = {**CHOSEN, **ALL_BLOCKS, "context": ["vertical", "vertical_ring"]}
#: The default since: both rings, at least 20000 negatives, positives more than half the class.
HALF_POSITIVES = {**TWO_RINGS, "min_negatives": 20000, "positive_fraction": 0.5}

#: AdaBoost given the default's capacity in trees: as many rounds as its gradient boosting has
#: trees, each of depth 3 (8 leaves), grown on a tenth of the columns at each split (a depth-3
#: tree on all 661 columns of chair's examples takes 4.9 s to grow, on a tenth 0.54 s).
ADABOOST_CAPACITY = {
    "classifier": "adaboost",
    "n_estimators": 300,
    "max_depth": 3,
    "max_features": 0.1,
}

#: Cumulative levers, each a full parameter override of the measured categories.
VARIANTS = {
    "paper: adaboost 100x2, 4000 positives, 1x negatives": BASE,
    "+ 12000 positives, 3x negatives from all frames": {**BASE, **MORE_DATA},
    "hgb 300x31 leaves, more data": {**BASE, **MORE_DATA, **HGB},
    "hgb 300x31 leaves, more data, context": {**BASE, **MORE_DATA, **HGB, **CONTEXT},
    "hgb, more data, context, presence gate": {**BASE, **MORE_DATA, **HGB, **CONTEXT, **GATE},
    "adaboost 100x2, context": {**BASE, **CONTEXT},
    "adaboost 100x2, context, presence gate": {**BASE, **CONTEXT, **GATE},
    "hgb, more data, random negatives": {**BASE, **MORE_DATA, **HGB, "mining": "random"},
    "hgb, all positives, >= 40000 negatives": {**BASE, **MORE_DATA, **HGB, **ALL_DATA},
    "hgb, all data, auto-context": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **AUTO},
    "hgb, all data, context": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **CONTEXT},
    "hgb, more data, auto-context": {**BASE, **MORE_DATA, **HGB, **AUTO},
    "hgb, all data, CRF normal term": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **NORMAL},
    "hgb, all data, unary refit on all frames": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **REFIT},
    "hgb, all data, context, refit": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **CONTEXT, **REFIT},
    "hgb, all data, bias up to +4": {**BASE, **MORE_DATA, **HGB, **ALL_DATA, **WIDE_BIAS},
    "hgb, all data, context, bias up to +4": {
        **BASE,
        **MORE_DATA,
        **HGB,
        **ALL_DATA,
        **CONTEXT,
        **WIDE_BIAS,
    },
    "hgb, all data, bias up to +4, every feature block (surfaces too)": {**CHOSEN, **ALL_BLOCKS},
    "hgb, all data, bias up to +4, every feature block (surfaces too), context": {
        **CHOSEN,
        **ALL_BLOCKS,
        **CONTEXT,
    },
    "hgb, all data, bias up to +4, every feature block, early stopping": {
        **CHOSEN,
        **ALL_BLOCKS,
        "early_stopping": True,
    },
    "hgb, all data, bias up to +4, every feature block, pixel-weighted examples": {
        **CHOSEN,
        **ALL_BLOCKS,
        "example_weight": "pixels",
    },
    "hgb, all data, bias up to +4, every feature block, auto-context": {
        **CHOSEN,
        **ALL_BLOCKS,
        **AUTO,
    },
    "hgb, all data, bias up to +4, six feature blocks and textons": {**CHOSEN, **TEXTONS},
    "hgb, all data, bias up to +4, six feature blocks and textons, context": {
        **CHOSEN,
        **TEXTONS,
        **CONTEXT,
    },
    "hgb, all data, bias up to +4, six feature blocks, colour and geometry textons": {
        **CHOSEN,
        **BOTH_TEXTONS,
    },
    "hgb, all data, bias up to +4, every feature block, 40% of frames held out": {
        **CHOSEN,
        **ALL_BLOCKS,
        "holdout": 0.4,
    },
    "hgb, all data, bias up to +4, every feature block, unary refit": {
        **CHOSEN,
        **ALL_BLOCKS,
        **REFIT,
    },
    "hgb, all data, bias up to +4, every feature block, 2-fold cross-fitted calibration": {
        **CHOSEN,
        **ALL_BLOCKS,
        **CROSS_FIT,
    },
    "hgb, all data, bias up to +4, every feature block, 2-fold cross-fitted calibration, refit": {
        **CHOSEN,
        **ALL_BLOCKS,
        **CROSS_FIT,
        **REFIT,
    },
    "hgb, all data, bias up to +4, every feature block, classes balanced": {
        **CHOSEN,
        **ALL_BLOCKS,
        "class_weight": "balanced",
    },
    "hgb, all data, bias up to +4, every feature block, leaves of 100, L2 1": {
        **CHOSEN,
        **ALL_BLOCKS,
        "min_samples_leaf": 100,
        "l2_regularization": 1.0,
    },
    "hgb, all data, bias up to +4, every feature block, half as many hard negatives again": {
        **CHOSEN,
        **ALL_BLOCKS,
        "hard_negatives": 0.5,
    },
    "hgb, all data, bias up to +4, every feature block, trees of 63 leaves, depth 8": {
        **CHOSEN,
        **ALL_BLOCKS,
        "max_leaf_nodes": 63,
        "max_depth": 8,
    },
    "hgb, all data, bias up to +4, every feature block, neighbours' mean as context": {
        **CHOSEN,
        **ALL_BLOCKS,
        "context": ["neighbours"],
    },
    "hgb, all data, bias up to +4, every feature block, neighbours' means, all, above, below": {
        **CHOSEN,
        **ALL_BLOCKS,
        "context": ["neighbours", "vertical"],
    },
    "hgb, all data, bias up to +4, every feature block, neighbours' means above and below": {
        **CHOSEN,
        **ALL_BLOCKS,
        "context": ["vertical"],
    },
    "hgb, all data, bias up to +4, every feature block, above and below, place in the room": {
        **CHOSEN,
        **ALL_BLOCKS,
        "context": ["vertical", "room"],
    },
    "hgb, all data, bias up to +4, every feature block, above and below, one and two steps away": {
        **TWO_RINGS,
    },
    "hgb, all data, bias up to +4, every feature block, above and below, two rings, 200 trees": {
        **TWO_RINGS,
        "n_estimators": 200,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, 200 trees at rate 0.15": {
        **TWO_RINGS,
        "n_estimators": 200,
        "hgb_learning_rate": 0.15,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, trees of 15 leaves": {
        **TWO_RINGS,
        "max_leaf_nodes": 15,
    },
    "hgb, all data, bias up to +4, every feature block, two rings and the frame's means": {
        **CHOSEN,
        **ALL_BLOCKS,
        "context": ["vertical", "vertical_ring", "frame"],
    },
    "hgb, all data, bias up to +4, every feature block, two rings, >= 20000 negatives": {
        **TWO_RINGS,
        "min_negatives": 20000,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, >= 20000 negatives, 63 bins": {
        **TWO_RINGS,
        "min_negatives": 20000,
        "max_bins": 63,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, >= 10000 negatives": {
        **TWO_RINGS,
        "min_negatives": 10000,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, surface shape as context": {
        **TWO_RINGS,
        "min_negatives": 20000,
        "context_blocks": ["colour", "geometry", "perspective", "surface_shape"],
    },
    "hgb, all data, bias up to +4, every feature block, three rings": {
        **TWO_RINGS,
        "min_negatives": 20000,
        "context": ["vertical", "vertical_ring", "vertical_ring3"],
    },
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half": (
        HALF_POSITIVES
    ),
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "surface shape as context": {
        **HALF_POSITIVES,
        "context_blocks": ["colour", "geometry", "perspective", "surface_shape"],
    },
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "region shape": {**HALF_POSITIVES, "feature_blocks": [*SIX_BLOCKS, "region_shape"]},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "half the columns at each split": {**HALF_POSITIVES, "max_features": 0.5},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above 60%": {
        **HALF_POSITIVES,
        "positive_fraction": 0.6,
    },
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "15% of frames held out": {**HALF_POSITIVES, "holdout": 0.15},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "learning rate 0.07": {**HALF_POSITIVES, "hgb_learning_rate": 0.07},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "learning rate 0.13": {**HALF_POSITIVES, "hgb_learning_rate": 0.13},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "leaves of 10": {**HALF_POSITIVES, "min_samples_leaf": 10},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "2 negatives per positive": {**HALF_POSITIVES, "negative_ratio": 2.0},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "CRF distance scales searched": {
        **HALF_POSITIVES,
        "colour_scale_grid": [5.0, 10.0, 20.0],
        "spatial_scale_grid": [0.1, 0.3, 1.0],
    },
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "threshold shift alone, no pairwise term": {**HALF_POSITIVES, "crf_grid": [0.0]},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "place in the room": {**HALF_POSITIVES, "context": ["vertical", "vertical_ring", "room"]},
    "hgb, all data, bias up to +4, every feature block, two rings, positives above half, "
    "frame mean": {**HALF_POSITIVES, "context": ["vertical", "vertical_ring", "frame"]},
    "adaboost 300x3, a tenth of the columns at each split, all data, bias up to +4, every "
    "feature block, two rings, positives above half": {**HALF_POSITIVES, **ADABOOST_CAPACITY},
}


#: The last commit whose segmenter holds the levers measured no better and then removed
#: (``rlseg_core.segmenter.boosted_crf.RETIRED``); the variants that switch them on run there.
LEVERS_COMMIT = "822118c"


def removed_lever(params: dict) -> bool:
    """Whether a variant switches on a lever the segmenter no longer has."""
    try:
        without_retired("variant", params, RETIRED)
    except ParameterError:
        return True
    return False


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
    p.add_argument("--cache", type=Path, help="the feature cache (required unless --markdown)")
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
        "--markdown", type=Path, help="instead of measuring: write this table from --results files"
    )
    p.add_argument(
        "--results", type=Path, nargs="*", default=[], help="ablation JSON files for --markdown"
    )
    p.add_argument(
        "--test", type=Path, help="binary_jaccard.json of the chosen configuration, for --markdown"
    )
    p.add_argument(
        "--before",
        nargs="*",
        default=[],
        metavar="LABEL=JSON",
        help="binary_jaccard.json files of earlier configurations, for --markdown",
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
    if args.markdown:
        command = "python " + shlex.join(sys.argv)
        return markdown(args.results, args.markdown, args.test, args.before, command)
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
    removed = [name for name, params in chosen if removed_lever(params)]
    if removed:
        raise SystemExit(
            f"variants {removed} measure levers removed from the segmenter as no better; their "
            f"scores are in docs/measured_choices.md and the code is at commit {LEVERS_COMMIT}"
        )
    if not args.variants:
        chosen = [(name, params) for name, params in chosen if not removed_lever(params)]
    original = {n: registry.categories[n] for n in names}
    rows, per_category, counts = [], {}, {}
    frame_ids = [f.frame_id for _, val in splits for f in val]
    for variant, params in chosen:
        for name in names:
            registry.categories[name] = replace(
                original[name], params={**original[name].params, **params}
            )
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


def features_label(run: dict) -> str:
    """The table's *features* cell of a results file: its blocks beyond the first four, then
    each block or superpixelizer parameter its registry changed (e.g. ``4 blocks +
    surface_shape, texture n_orientations=4``)."""
    extra = [b for b in run.get("feature_blocks", FIRST_BLOCKS) if b not in FIRST_BLOCKS]
    changed = [
        f"{block} " + ", ".join(f"{key}={value}" for key, value in params.items())
        for block, params in [
            *run.get("feature_block_params", {}).items(),
            ("superpixels", run.get("superpixelizer_params") or {}),
        ]
        if params
    ]
    return ", ".join([" + ".join(["4 blocks", *extra]), *changed])


def markdown(
    results: list[Path], target: Path, test: Path | None, before: list[str], regenerate: str
) -> None:
    """``target``: the validation rows of every results file, and the test numbers of the chosen
    configuration beside earlier ones (``before``: ``LABEL=binary_jaccard.json`` entries), made
    by the command ``regenerate``."""
    from rlseg_core.io.atomic import read_json, write_text

    runs = [read_json(p, "ablation results", ValueError) for p in results]
    lines = [
        "# Accuracy levers of the category segmenters",
        "",
        "Validation on the 795 train frames only; the test frames are not read. *80/20*: one "
        "seeded split (seed 0), 636 frames to fit and 159 to validate. *2-fold*: a seeded "
        "partition into two halves, each validated by models fitted on the other, so every train "
        "frame is validated once and the rare categories are scored on five times as many frames "
        "(the models see half the frames, so every score is lower than with 636). Pooled Jaccard "
        "(percent) per category, unary (`p > 0.5`) and after the CRF, its mean over the run's "
        "categories (8: the columns shown; 29: the background and every scene's objects, the "
        "categories of the paper's tables), and the training time of the run's categories with 2 "
        "jobs (summed over folds). *features*: the feature blocks of the cache the run read (4 "
        "blocks: colour, texture, geometry, perspective) and the block parameters its registry "
        "changed (`texture n_orientations=4`: the texture block's orientations 0, 45, 90 and "
        "135 degrees, exactly the even ones of the default's 8). On one 80/20 split, "
        "differences under about 2 points are noise "
        "(sofa alone moves by 18 points between neighbouring variants). `--variants` takes indices "
        "into the script's list; `5,4` was run while two AdaBoost-capacity variants were still "
        "listed (they are 3,2 now); a run stopped early lists the variants it finished. The "
        "pixel-weighted, class-balanced and above-and-below runs shared the machine with other "
        "work, so their training times overstate the cost (compare the train s of the runs "
        "beside them; the pack's build times the chosen one on an idle machine); the "
        "chosen configuration's run was repeated on an idle machine (the same scores, 781 s "
        "instead of the 1376 s first measured), the time to compare the last runs with. The "
        "200-tree run was made on another machine, its second fold beside a test run, so its "
        "training time compares with none of the others; the runs after it were made on that "
        "machine, the output of those written elsewhere copied into `benchmarks/results/`. The "
        "surface-shape context run shared a minute with a test run, on another day than the "
        "runs before it, so its training time compares with none of the others either; nor "
        "does the three-ring run's, made on a third day with nothing else running. The two "
        "texture runs read features made under `RLSEG_REGISTRY=REGISTRY`, the built-in registry "
        "with `feature_block_params: {texture: {n_orientations: 4}}` (its cache filled by `rlseg "
        "features DATA --split train` under it); they ran on the machine of the surface-shape "
        "context run, with nothing else running, so the 2505 s of that variant on 4 "
        "orientations roughly compare with its 2984 s on 8. The region-shape run read features "
        "made the same way under `RLSEG_REGISTRY=SHAPE_REGISTRY`, the built-in registry with "
        "`region_shape` added to `defaults.feature_blocks`, alone on a machine of yet another "
        "day, so its training time compares with none of the others; the half-columns run "
        "followed it on the same machine, alone, from the built-in registry's cache, and so did "
        "the positives-above-60% run. The 15%-held-out and rate-0.07 runs ran side by side, "
        "one job and one thread each, on another day's machine, so their training times (about "
        "twice the others') compare only with each other, and with the rate-0.13 run, made the "
        "same way beside a re-run of the default that scored every category as its first run "
        "(`ablation29_positives_half_counts.json`). The leaves-of-10 run followed them alone on "
        "that machine. The two superpixel runs read features made under "
        "`RLSEG_REGISTRY=SLIC600_REGISTRY` and `SLIC300_REGISTRY`, the built-in registry with "
        "`superpixelizer_params: {n_segments: 600}` and `{n_segments: 300}` (SLIC into about 600 "
        "or 300 pieces before the planes cut them, instead of 400; caches filled by `rlseg "
        "features DATA --split train` under each), one after the other with the CRF-scale run "
        "between them on one machine of another day; the 300-piece features were made during "
        "the CRF-scale run, whose training time is therefore a little long. In the 4-fold run "
        "of the surfaces, the default's folds shared the machine with test runs (999 s), the "
        "room context's did not (668 s). Made by (the table "
        "itself by the last command):",
        "",
        "```",
        *[r["command"] for r in runs],
        regenerate,
        "```",
        "",
        "| variant | features | validation | categories | unary | CRF | "
        + " | ".join(SHOWN)
        + " | train s |",
        "| --- | --- | --- | ---: | ---: | ---: |" + " ---: |" * len(SHOWN) + " ---: |",
    ]
    for run in runs:
        folds = run["split"].get("folds", 1)
        scheme = "80/20" if folds == 1 else f"{folds}-fold"
        features = features_label(run)
        for row in run["rows"]:
            per = {
                r["category"]: 100 * r["jaccard_crf"] for r in run["per_category"][row["variant"]]
            }
            lines.append(
                f"| {row['variant']} | {features} | {scheme} | {len(run['categories'])} | "
                f"{row['unary']:.1f} | "
                f"{row['crf']:.1f} | "
                + " | ".join(f"{per[n]:.1f}" if n in per else "" for n in SHOWN)
                + f" | {row['train_s']:.0f} |"
            )
    if test is not None:
        tables = [("chosen", test)] + [tuple(b.split("=", 1)) for b in before]
        lines += [
            "",
            "Test split (all 29 categories trained on the 795 train frames; see",
            "[binary_jaccard.md](binary_jaccard.md)), CRF masks:",
            "",
            "| configuration | mean of 29 | " + " | ".join(SHOWN) + " |",
            "| --- | ---: |" + " ---: |" * len(SHOWN),
        ]
        for label, path in tables:
            t = read_json(Path(path), "binary Jaccard results", ValueError)
            by = {r["category"]: r for r in t["rows"]}
            lines.append(
                f"| {label} | {100 * t['mean']['jaccard_crf']:.1f} | "
                + " | ".join(f"{100 * by[n]['jaccard_crf']:.1f}" for n in SHOWN)
                + " |"
            )
    write_text(target, "\n".join(lines) + "\n")
    print(f"wrote {target}")


if __name__ == "__main__":
    main()
