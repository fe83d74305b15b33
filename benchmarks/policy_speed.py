"""Combination + policy time per frame (K = 9 objects) and LSPI training time per scene.

Needs cached features and trained models (see ``benchmarks/studies/binary_jaccard.py``). The
per-frame time covers the policy's ordering and laying background and objects with the
overlap rule; the segmenters' own time is in ``benchmarks/segmenter_speed.py``.
Run: ``python -m benchmarks.policy_speed --cache CACHE --models MODELS``.
"""

from __future__ import annotations

import time
from pathlib import Path

from benchmarks.common import command_line, parser, print_table, save, stats
from rlseg_core.combine.mdp import Episode
from rlseg_core.combine.policy import make_policy
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.run import feature_cache, observe_frames
from rlseg_core.segmenter.loading import load_models


def main():
    p = parser(__doc__, "policy_speed.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--models", type=Path, required=True)
    p.add_argument("--scenes", default="living_room,bedroom,kitchen")
    args = p.parse_args()
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    cache = feature_cache(registry, args.cache)
    test = cache.load_all(dataset.subset("test"), progress=False)
    per_frame, training = [], []
    for scene in args.scenes.split(","):
        scenario = scenario_for(registry, registry.choose(scene=scene))
        models = load_models(registry, args.models, scenario.names, cache.extractor)
        obs = observe_frames([f for f in test if f.scene == scene], models, progress=False)
        t = time.perf_counter()
        lspi = make_policy(registry, "lspi", scenario).fit(obs)
        training.append(
            {
                "scene": scene,
                "frames": len(obs),
                "lspi_fit_s": time.perf_counter() - t,
                "iterations": len(lspi.history),
                "converged": lspi.converged,
            }
        )
        for name in ("lspi", "fixed", "max-confidence"):
            policy = lspi if name == "lspi" else make_policy(registry, name, scenario)
            times = []
            for o in obs:
                t0 = time.perf_counter()
                episode = Episode(o, scenario)
                for a in policy.order(o):
                    episode.step(a, scored=False)
                times.append(1e3 * (time.perf_counter() - t0))
            per_frame.append(
                {
                    "scene": scene,
                    "policy": name,
                    "k": scenario.k,
                    **{f"{k}_ms": v for k, v in stats(times).items() if k != "n"},
                    "frames": len(times),
                }
            )
    print_table(per_frame, ["scene", "policy", "k", "median_ms", "p90_ms", "mean_ms", "frames"])
    print_table(training, ["scene", "frames", "lspi_fit_s", "iterations", "converged"])
    save(
        args.out,
        {"combination_ms_per_frame": per_frame, "lspi_training": training},
        command_line(),
    )


if __name__ == "__main__":
    main()
