"""Whether a tolerance in the CRF weight search makes the binary segmenters steadier across
training seeds without costing validation Jaccard.

The search (:func:`rlseg_core.segmenter.crf.search_weights`) keeps, at each of its three steps,
the candidate of the best pooled Jaccard on the category's calibration frames; candidates often
differ in the fourth digit, so noise in the unary can flip the choice. The rules compared keep
instead, among the candidates within ``tolerance`` of the best, the simplest: the smallest
pairwise weights, then the bias nearest zero (grid order breaks the remaining ties).

The models are fold models as ``rlseg reproduce`` trains them (the 795 train frames in two
seeded folds, each category trained on one fold), one folder per segmenter seed. For every
seed, fold and category the calibration frames are drawn again from the model's seed (the
current rule must give back the stored weights, or the study stops), the search runs under
each rule, and the weights it keeps segment the other fold's frames. Per rule: the mean over
the categories of the out-of-fold pooled Jaccard for each seed, per category the standard
deviation over seeds (its median over the categories), and the share of (fold, category)
pairs whose kept weights are the same for every seed. Only train frames are read.

Run: ``python -m benchmarks.studies.robust_choice --cache CACHE --fold-models 0=DIR0
--fold-models 1=DIR1 --fold-models 2=DIR2``, each ``DIR`` holding ``fold0/`` and
``fold1/`` (``rlseg reproduce --fold-models DIR`` with a registry whose
``defaults.segmenter_params`` sets the seed).
"""

from __future__ import annotations

from dataclasses import astuple
from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import jaccard_counts
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.training.cross_fit import CROSS_FIT_FOLDS, kfold_frames

#: Tolerances (pooled Jaccard, 0 to 1) of the rules compared; 0 is the current rule.
TOLERANCES = (0.0, 0.0025, 0.005, 0.01, 0.02)


def simplest_within(tolerance: float) -> crf.Choice:
    """The choice rule keeping, among candidates within ``tolerance`` of the best score, the
    one of the smallest pairwise weights, then of the bias nearest zero."""
    if tolerance == 0:
        return crf.first_best

    def choose(scored):
        top = max(s for s, _ in scored)
        near = [(s, w) for s, w in scored if s >= top - tolerance]
        return min(near, key=lambda t: (t[1].colour + t[1].spatial, abs(t[1].bias)))

    return choose


class FoldCategory:
    """One (seed, fold, category): the weights each rule keeps and their out-of-fold counts."""

    def __init__(self, registry, cache, splits, roots: dict[int, Path]):
        self.registry, self.cache, self.splits, self.roots = registry, cache, splits, roots

    def __call__(self, unit: tuple[int, int, str]) -> dict:
        seed, fold, name = unit
        fit, other = self.splits[fold]
        model = load_segmenter(
            self.registry, self.roots[seed] / f"fold{fold}", name, self.cache.extractor
        )
        cid, p = model.category.class_id, model.params
        held, _ = model._holdout_split(fit, np.random.default_rng([p["seed"], cid]))
        probs = [model.unary(f) for f in held]
        out_probs = [model.unary(f) for f in other]
        graphs = [crf.RegionGraph.from_features(f, crf.CRFWeights()) for f in other]
        rows = {}
        for tolerance in TOLERANCES:
            weights, _ = crf.search_weights(
                held, probs, cid, p["crf_grid"], p["bias_grid"], simplest_within(tolerance)
            )
            if tolerance == 0 and weights != model.crf_weights_:
                raise SystemExit(
                    f"seed {seed} fold {fold} {name}: the search gives {weights}, the stored "
                    f"model {model.crf_weights_}; the calibration frames were not rebuilt"
                )
            masks = [crf.solve(q, g, weights) for q, g in zip(out_probs, graphs, strict=True)]
            inter, union = (int(c) for c in jaccard_counts(other, masks, cid).sum(axis=0))
            rows[tolerance] = {"weights": astuple(weights)[1:4], "inter": inter, "union": union}
        return {"seed": seed, "fold": fold, "category": name, "rules": rows}


def summarise(results: list[dict], names: list[str]) -> list[dict]:
    """One row per rule: mean out-of-fold Jaccard per seed, their mean, the median over
    categories of the per-category sd over seeds, and the share of steady choices."""
    seeds = sorted({r["seed"] for r in results})
    rows = []
    for tolerance in TOLERANCES:
        jac = {}  # (seed, category) -> pooled Jaccard over both folds
        chosen = {}  # (fold, category) -> set of kept weights over seeds
        for r in results:
            rule = r["rules"][tolerance]
            key = (r["seed"], r["category"])
            i, u = jac.get(key, (0.0, 0.0))
            jac[key] = (i + rule["inter"], u + rule["union"])
            chosen.setdefault((r["fold"], r["category"]), set()).add(rule["weights"])
        score = {k: 100 * i / u if u else 0.0 for k, (i, u) in jac.items()}
        per_seed = [float(np.mean([score[(s, n)] for n in names])) for s in seeds]
        sds = [float(np.std([score[(s, n)] for s in seeds], ddof=1)) for n in names]
        rows.append(
            {
                "tolerance": tolerance,
                **{f"seed{s}": round(v, 2) for s, v in zip(seeds, per_seed, strict=True)},
                "mean": round(float(np.mean(per_seed)), 2),
                "median_category_sd": round(float(np.median(sds)), 2),
                "mean_category_sd": round(float(np.mean(sds)), 2),
                "steady_choices": round(float(np.mean([len(v) == 1 for v in chosen.values()])), 3),
            }
        )
    return rows


def main():
    p = parser(__doc__, "robust_choice.json", STUDY_RESULTS)
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument(
        "--fold-models",
        action="append",
        required=True,
        metavar="SEED=DIR",
        help="a segmenter seed and its fold models' folder (repeat for each seed)",
    )
    p.add_argument("--labels", help="comma-separated categories (default: the paper's 29)")
    p.add_argument(
        "--jobs", type=int, default=1, help="workers (each receives a copy of the train frames)"
    )
    args = p.parse_args()
    roots = {int(s): Path(d) for s, d in (a.split("=", 1) for a in args.fold_models)}
    if len(roots) < 2:
        p.error("give the fold models of at least two seeds")
    registry = Registry()
    names = args.labels.split(",") if args.labels else registry.scene_categories()
    cache = feature_cache(registry, args.cache)
    train = cache.load_all(open_dataset(args.data, registry.host).subset("train"))
    splits = kfold_frames(train, CROSS_FIT_FOLDS, registry.config.defaults["seed"])
    units = [(s, k, n) for s in sorted(roots) for k in range(len(splits)) for n in names]
    job = FoldCategory(registry, cache, splits, roots)
    results = parallel_map(job, units, jobs=args.jobs, desc="fold models")
    rows = summarise(results, names)
    print_table(rows, list(rows[0]))
    save(
        args.out,
        {
            "rows": rows,
            "seeds": sorted(roots),
            "categories": names,
            "units": [{**r, "rules": {str(t): v for t, v in r["rules"].items()}} for r in results],
            "feature_hash": cache.extractor.feature_hash,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
