"""Time to teach rlseg one new category from a few labelled frames, by native threads per job.

Run: ``python -m benchmarks.train_one_category --cache CACHE`` after ``rlseg features DATA
--cache CACHE``. Trains each of ``--categories`` from ``--frames`` train frames that hold it
(drawn by ``--seed``) with 1 and with every core's native threads, ``--repeats`` times each,
with cached features (the feature stage is timed apart by ``feature_speed.py``). Writes
``benchmarks/results/train_one_category.json``; the target is at most 60 s on one core.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import parser, print_table, save, stats
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.training.categories import train_categories


def frames_holding(frames, class_id: int, n: int, seed: int) -> list:
    """``n`` of ``frames`` holding a labelled pixel of ``class_id``, drawn by ``seed``."""
    holding = [f for f in frames if f.label_hist[:, class_id].sum() > 0]
    picked = np.random.default_rng(seed).choice(len(holding), size=n, replace=False)
    return [holding[i] for i in sorted(picked)]


def main() -> None:
    p = parser(__doc__.splitlines()[0], "train_one_category.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--categories", default="pillow,lamp")
    p.add_argument("--frames", type=int, default=20)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--seed", type=int, default=0)
    args = p.parse_args()
    registry = Registry()
    cache = feature_cache(registry, args.cache)
    train = cache.load_all(open_dataset(args.data, registry.host).subset("train"), progress=False)
    cores = len(os.sched_getaffinity(0))
    rows = []
    for name in registry.select(args.categories):
        frames = frames_holding(train, registry.category(name).class_id, args.frames, args.seed)
        for threads in sorted({1, cores}):
            seconds = []
            for _ in range(args.repeats):
                with tempfile.TemporaryDirectory() as tmp:
                    t = time.perf_counter()
                    train_categories(
                        registry, cache, frames, [name], tmp, progress=False, threads=threads
                    )
                    seconds.append(time.perf_counter() - t)
            rows.append(
                {
                    "category": name,
                    "frames": len(frames),
                    "threads": threads,
                    **{f"seconds_{k}": v for k, v in stats(seconds).items() if k != "n"},
                    "runs": len(seconds),
                }
            )
    print_table(rows, ["category", "frames", "threads", "seconds_median", "seconds_p90", "runs"])
    save(
        args.out,
        {"cores": cores, "target_seconds_one_core": 60, "rows": rows},
        "python -m benchmarks.train_one_category " + " ".join(sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
