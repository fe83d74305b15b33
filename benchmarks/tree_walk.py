"""The unary's tree ensembles: the compiled walk, numpy's complete-tree walk and the node walk.

For each category of a scene, its unary ensemble's decision values on the region rows of the
scene's first test frames, by :meth:`TreeEnsemble.decision_function` (the compiled walk of the
complete layout), by numpy on the complete layout (a child's position is computed, not looked
up) and by numpy node by node; all three must give the same numbers. Medians in milliseconds per
call, one core, beside one bare ``slic(rgb, n_segments=400)`` call on the same frames.

Run: ``python -m benchmarks.tree_walk --cache CACHE [--models M] [--scene bedroom] [--frames 20]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from threadpoolctl import threadpool_limits

from benchmarks.common import parser, print_table, save
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.loading import load_models
from rlseg_core.segmenter.pack import models_folder
from rlseg_core.segmenter.trees import native_walk


def median_ms(call, repeats: int = 5) -> float:
    """Median wall time of ``call()`` in milliseconds (after one warm-up call)."""
    call()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(1000 * (time.perf_counter() - start))
    return float(np.median(times))


def main():
    p = parser(__doc__, "tree_walk.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models", type=Path, help="models folder (default: the installed pack)")
    p.add_argument("--scene", default="bedroom")
    p.add_argument("--frames", type=int, default=20)
    args = p.parse_args()
    from skimage.segmentation import slic

    registry = Registry()
    cache = feature_cache(registry, args.cache)
    dataset = open_dataset(args.data, registry.host).subset("test", scenes=[args.scene])
    dataset = dataset.subset("test", ids=dataset.ids[: args.frames])
    frames = cache.load_all(dataset, progress=False)
    names = registry.choose(scene=args.scene)
    models = load_models(registry, models_folder(args.models), names, cache.extractor)
    if native_walk() is None:
        sys.exit("the compiled tree walk was not built: reinstall rlseg with a C compiler")
    rows = []
    with threadpool_limits(1):
        slic_ms = float(
            np.median([median_ms(lambda r=r: slic(r.rgb, n_segments=400), 1) for r in dataset])
        )
        for name in names:
            ensemble = models[name].unary_
            designs = [models[name].design(f) for f in frames]
            walks = {
                "compiled_ms": ensemble.decision_function,
                "complete_ms": ensemble._walk_complete,
                "node_walk_ms": ensemble._walk_nodes,
            }
            for X in designs:
                values = [walk(X) for walk in walks.values()]
                assert all(np.array_equal(values[0], v) for v in values[1:])
            row = {
                "category": name,
                "trees": int(ensemble.feature.shape[0]),
                "depth": int(ensemble.depth),
            }
            for key, walk in walks.items():
                row[key] = float(np.median([median_ms(lambda X=X, w=walk: w(X)) for X in designs]))
            row["speedup"] = row["complete_ms"] / row["compiled_ms"]
            rows.append(row)
    columns = ["compiled_ms", "complete_ms", "node_walk_ms"]
    print_table(rows, ["category", "trees", "depth", *columns, "speedup"])
    summary = {"slic_ms": slic_ms, **{c: float(np.median([r[c] for r in rows])) for c in columns}}
    print(
        f"bare slic {slic_ms:.1f} ms; median per category: compiled "
        f"{summary['compiled_ms']:.2f} ms, numpy complete layout {summary['complete_ms']:.2f} ms, "
        f"node walk {summary['node_walk_ms']:.2f} ms"
    )
    save(
        args.out,
        {"scene": args.scene, "frames": len(frames), **summary, "rows": rows},
        " ".join(["python -m benchmarks.tree_walk", *sys.argv[1:]]),
    )


if __name__ == "__main__":
    main()
