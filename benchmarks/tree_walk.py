"""The unary's tree ensembles: walked on their complete-tree layout against node by node.

For each category of a scene, its unary ensemble's decision values on the region rows of the
scene's first test frames, by :meth:`TreeEnsemble.decision_function` (the complete layout: a
child's position is computed, not looked up) and by the node-by-node walk it replaces; both
must give the same numbers. Medians in milliseconds per call, one core, beside one bare
``slic(rgb, n_segments=400)`` call on the same frames.

Run: ``python benchmarks/tree_walk.py --cache CACHE [--models M] [--scene bedroom] [--frames 20]``.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
from common import parser, print_table, save
from threadpoolctl import threadpool_limits

from rlseg_core.config.registry import Registry
from rlseg_core.io.cache import FeatureCache
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.pack import models_folder
from rlseg_core.regions.features import make_extractor
from rlseg_core.segmenter.training import load_models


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
    extractor = make_extractor(registry)
    dataset = open_dataset(args.data, registry.host).subset("test", scenes=[args.scene])
    dataset = dataset.subset("test", ids=dataset.ids[: args.frames])
    frames = FeatureCache(args.cache, extractor).load_all(dataset, progress=False)
    names = registry.choose(scene=args.scene)
    models = load_models(registry, models_folder(args.models), names, extractor)
    rows = []
    with threadpool_limits(1):
        slic_ms = float(
            np.median([median_ms(lambda r=r: slic(r.rgb, n_segments=400), 1) for r in dataset])
        )
        for name in names:
            ensemble = models[name].unary_
            designs = [models[name].design(f) for f in frames]
            for X in designs:
                assert np.array_equal(ensemble.decision_function(X), ensemble._walk_nodes(X))
            complete = np.median(
                [median_ms(lambda X=X, e=ensemble: e.decision_function(X)) for X in designs]
            )
            nodes = np.median(
                [median_ms(lambda X=X, e=ensemble: e._walk_nodes(X)) for X in designs]
            )
            rows.append(
                {
                    "category": name,
                    "trees": int(ensemble.feature.shape[0]),
                    "depth": int(ensemble.depth),
                    "complete_ms": float(complete),
                    "node_walk_ms": float(nodes),
                    "speedup": float(nodes / complete),
                }
            )
    print_table(rows, ["category", "trees", "depth", "complete_ms", "node_walk_ms", "speedup"])
    summary = {
        "slic_ms": slic_ms,
        "complete_ms": float(np.median([r["complete_ms"] for r in rows])),
        "node_walk_ms": float(np.median([r["node_walk_ms"] for r in rows])),
    }
    print(
        f"bare slic {slic_ms:.1f} ms; median per category: complete layout "
        f"{summary['complete_ms']:.2f} ms, node walk {summary['node_walk_ms']:.2f} ms"
    )
    save(
        args.out,
        {"scene": args.scene, "frames": len(frames), **summary, "rows": rows},
        " ".join(["python"] + sys.argv),
    )


if __name__ == "__main__":
    main()
