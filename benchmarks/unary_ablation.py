"""Unary choices measured: co-occurrence vs random negative mining, AdaBoost vs HistGradientBoosting.

Trains each category under each variant on the 795 train frames (cached features) and reports
the pooled test Jaccard, unary only and with the CRF.
Run: ``python benchmarks/unary_ablation.py --cache CACHE [--categories a,b] [--jobs 2]``.
"""

from __future__ import annotations

import sys
import tempfile
from dataclasses import replace
from pathlib import Path

import numpy as np

from common import parser, print_table, save
from rlseg_core.cache import FeatureCache
from rlseg_core.dataset import open_dataset
from rlseg_core.features import make_extractor
from rlseg_core.registry import Registry
from rlseg_core.trainer import evaluate_binary, load_segmenter, train_categories

VARIANTS = {
    "adaboost + co-occurrence (default)": {},
    "adaboost + random negatives": {"mining": "random"},
    "hgb + co-occurrence": {"classifier": "hgb"},
}


def main():
    p = parser(__doc__, "unary_ablation.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--categories", default="bed,pillow,chair,sofa,table,cabinet,lamp,books,night stand,counter")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    names = registry.select(args.categories)
    cache = FeatureCache(args.cache, make_extractor(registry))
    train = cache.load_all(dataset.subset("train"), progress=False)
    test = cache.load_all(dataset.subset("test"), progress=False)
    rows, per_category = [], {}
    for variant, params in VARIANTS.items():
        for name in names:
            cat = registry.categories[name]
            registry.categories[name] = replace(cat, params={**cat.params, **params})
        with tempfile.TemporaryDirectory() as tmp:
            train_categories(registry, cache, train, names, tmp, jobs=args.jobs, progress=False)
            models = {n: load_segmenter(registry, tmp, n, cache.extractor) for n in names}
            result = evaluate_binary(models, test)
        for name in names:
            registry.categories[name] = replace(registry.categories[name], params={k: v for k, v in registry.categories[name].params.items() if k not in params})
        per_category[variant] = result
        rows.append({"variant": variant, "mean_jaccard_unary": float(np.mean([r["jaccard_unary"] for r in result])),
                     "mean_jaccard_crf": float(np.mean([r["jaccard_crf"] for r in result])), "categories": len(result)})
        print(f"{variant}: " + ", ".join(f"{r['category']} {r['jaccard_crf']:.3f}" for r in result), flush=True)
    print_table(rows, ["variant", "mean_jaccard_unary", "mean_jaccard_crf", "categories"])
    save(args.out, {"rows": rows, "per_category": per_category, "categories": names}, " ".join(["python"] + sys.argv))


if __name__ == "__main__":
    main()
