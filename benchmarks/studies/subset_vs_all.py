"""Does focusing on a task's labels help? Per scene, the IoU of the scene's classes when only
they are segmented (the background and the scene's objects, the pack's learned policy of the
scene) against the same classes in the 40-class map (every trained category, the fixed order
by training frequency, the regions no mask covers filled as by default), on the scene's NYUv2
test frames, with the installed pack.

Run:
``python -m benchmarks.studies.subset_vs_all --cache CACHE [--scenes bedroom,kitchen] [--jobs 2]``
(writes ``benchmarks/results/subset_vs_all.json``).
"""

from __future__ import annotations

import sys

import numpy as np

from benchmarks.common import STUDY_RESULTS, parser, print_table, save
from rlseg_core import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.metrics import region_confusion, scores
from rlseg_core.pipeline import RunOptions, prepare_run


def main() -> None:
    p = parser(__doc__.splitlines()[0], "subset_vs_all.json", STUDY_RESULTS)
    p.add_argument("--cache", required=True)
    p.add_argument("--scenes", default="bedroom,living_room,kitchen,office")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    everything = prepare_run(RunOptions(labels="all"), registry)
    cache = everything.cache(args.cache)
    n = len(registry.class_names)
    rows, per_scene = [], {}
    for scene in args.scenes.split(","):
        focused = prepare_run(RunOptions(scene=scene), registry)
        frames = cache.load_all(dataset.subset("test", scenes=scene), jobs=args.jobs)
        observations = everything.observe_all(frames, jobs=args.jobs)
        confusions = {"scene only": np.zeros((n + 1, n + 1), np.int64)}
        confusions["all 39"] = confusions["scene only"].copy()
        for obs in observations:
            for name, run in (("scene only", focused), ("all 39", everything)):
                episode, _ = run.play(obs)
                confusions[name] += region_confusion(
                    obs.features.label_hist, episode.canvas.label, n
                )
        ids = [registry.category(c).class_id for c in focused.scenario.names]
        measured = {k: scores(c, ids) for k, c in confusions.items()}
        per_class = {
            registry.class_names[c - 1]: {k: m["per_class_iou"][c] for k, m in measured.items()}
            for c in ids
        }
        per_scene[scene] = {"frames": len(frames), "classes": per_class, "scores": measured}
        better = sum(
            v["scene only"] > v["all 39"]
            for v in per_class.values()
            if v["scene only"] is not None and v["all 39"] is not None
        )
        rows.append(
            {
                "scene": scene,
                "frames": len(frames),
                "mIoU scene only": measured["scene only"]["mean_iou"],
                "mIoU in all 39": measured["all 39"]["mean_iou"],
                "classes better alone": f"{better}/{len(ids)}",
            }
        )
    print_table(rows, list(rows[0]))
    save(
        args.out,
        {"scenes": per_scene, "rows": rows},
        "python -m benchmarks.studies.subset_vs_all " + " ".join(sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
