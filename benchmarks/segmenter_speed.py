"""Training time per category with cached features, and inference (unary + CRF) per category per
frame.

Run: ``python -m benchmarks.segmenter_speed --cache CACHE --models MODELS`` after
``rlseg features`` (and ``rlseg train --all`` for the inference part).
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from benchmarks.common import command_line, parser, print_table, save, stats
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.training.categories import train_categories


def main():
    p = parser(__doc__, "segmenter_speed.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models", type=Path, required=True)
    p.add_argument(
        "--train-categories",
        default="chair,pillow",
        help="categories to time training for (one process)",
    )
    p.add_argument("--test-frames", type=int, default=100)
    args = p.parse_args()
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    cache = feature_cache(registry, args.cache)
    t = time.perf_counter()
    train = cache.load_all(dataset.subset("train"), progress=False)
    load_s = time.perf_counter() - t
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for name in registry.select(args.train_categories):
            t = time.perf_counter()
            train_categories(registry, cache, train, [name], tmp, progress=False)
            rows.append({"what": f"train {name} (795 frames)", "seconds": time.perf_counter() - t})
    test = cache.load_all(dataset.subset("test"), progress=False)[: args.test_frames]
    unary_ms, crf_ms = [], []
    names = sorted(q.name for q in args.models.iterdir() if (q / "manifest.json").is_file())
    for name in names:
        model = load_segmenter(registry, args.models, name, cache.extractor)
        for f in test:
            t0 = time.perf_counter()
            prob = model.unary(f)
            t1 = time.perf_counter()
            crf.solve(
                prob, crf.RegionGraph.from_features(f, model.crf_weights_), model.crf_weights_
            )
            t2 = time.perf_counter()
            unary_ms.append(1e3 * (t1 - t0))
            crf_ms.append(1e3 * (t2 - t1))
    print_table(
        rows + [{"what": "load 795 cached train frames", "seconds": load_s}], ["what", "seconds"]
    )
    inference = [
        {"stage": "unary (boosted classifier + sigmoid)", **stats(unary_ms)},
        {"stage": "CRF (graph build + max-flow)", **stats(crf_ms)},
    ]
    print_table(inference, ["stage", "median", "p90", "mean", "n"])
    save(
        args.out,
        {
            "training": rows,
            "cache_load_s": load_s,
            "inference_ms_per_category_frame": inference,
            "categories": names,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
