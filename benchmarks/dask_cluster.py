"""The reproduction on a Dask cluster gives the local run's table: a LocalCluster of 2 workers.

A seeded subset of a NYUv2 folder is written first (``--train`` train frames, ``--test`` test
frames of each of ``--scenes``), so that both runs fit in minutes. ``rlseg reproduce`` then runs
on it twice, each from an empty feature cache and models folder: with ``--jobs 2`` on local
processes, and with ``--backend dask --scheduler ADDR`` on a ``LocalCluster`` of 2
single-threaded worker processes (features, training and the per-scene experiments all go to
the cluster). The two ``results.json`` must agree in every number but the run's own settings
and timings. Run: ``python -m benchmarks.dask_cluster [--data DIR] [--train 200] [--test 30]``.
"""

from __future__ import annotations

import csv
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.common import command_line, parser, print_table, save
from rlseg_core.io.atomic import read_json
from rlseg_core.io.dataset import nyu_frame_id

#: What may differ between the two runs: how they were run, not what they found.
RUN_KEYS = ("seconds_this_run", "steps_run", "steps_skipped")


def write_subset(data: Path, out: Path, n_train: int, n_test: int, scenes, seed: int = 0):
    """Copy a seeded subset of the NYUv2 folder ``data`` to ``out`` (same layout)."""
    with open(data / "frames.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    rng = np.random.default_rng(seed)
    train = [r for r in rows if r["split"] == "train"]
    keep = [train[i] for i in rng.choice(len(train), n_train, replace=False)]
    for scene in scenes:
        test = [r for r in rows if r["split"] == "test" and r["scene"] == scene]
        keep += [test[i] for i in rng.choice(len(test), min(n_test, len(test)), replace=False)]
    keep.sort(key=lambda r: int(r["index"]))
    out.mkdir(parents=True)
    for name in ("classes40.txt", "intrinsics.json"):
        shutil.copy(data / name, out / name)
    for folder in ("rgb", "depth", "label40", "label40_ambiguous"):
        (out / folder).mkdir()
        for r in keep:
            for src in (data / folder).glob(f"{nyu_frame_id(r['index'])}.*"):
                shutil.copy(src, out / folder / src.name)
    with open(out / "frames.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(keep)
    return len(keep)


def reproduce(subset: Path, out: Path, scenes, extra: list[str]) -> float:
    """Run ``rlseg reproduce`` on ``subset`` into ``out``; returns its wall time."""
    command = [
        sys.executable,
        "-m",
        "rlseg_core.cli",
        "reproduce",
        str(subset),
        "--out",
        str(out / "report"),
        "--cache",
        str(out / "cache"),
        "--scenes",
        ",".join(scenes),
        "--no-control",
        *extra,
    ]
    start = time.perf_counter()
    subprocess.run(command, check=True)
    return time.perf_counter() - start


def comparable(results: dict) -> dict:
    """``results`` without what depends on how the run was made."""
    out = {k: v for k, v in results.items() if k not in RUN_KEYS}
    out["run"] = {k: v for k, v in results["run"].items() if k not in ("config", "data")}
    out["run"]["config"] = {k: v for k, v in results["run"]["config"].items() if k != "jobs"}
    return out


def differences(a, b, path: str = "") -> list[str]:
    """Paths (``key/key/index``) at which ``a`` and ``b`` differ."""
    if isinstance(a, dict) and isinstance(b, dict):
        keys = sorted(set(a) | set(b))
        return [d for k in keys for d in differences(a.get(k), b.get(k), f"{path}/{k}")]
    if isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
        return [
            d
            for i, (x, y) in enumerate(zip(a, b, strict=True))
            for d in differences(x, y, f"{path}/{i}")
        ]
    return [] if a == b else [path]


def main() -> None:
    p = parser(__doc__.splitlines()[0], "dask_cluster.json")
    p.add_argument("--train", type=int, default=200, help="train frames in the subset")
    p.add_argument("--test", type=int, default=30, help="test frames of each scene")
    p.add_argument("--scenes", default="bedroom,kitchen")
    args = p.parse_args()
    from dask.distributed import LocalCluster

    scenes = args.scenes.split(",")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        n_frames = write_subset(args.data, tmp / "subset", args.train, args.test, scenes)
        local_s = reproduce(tmp / "subset", tmp / "local", scenes, ["--jobs", "2"])
        with LocalCluster(
            n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
        ) as cluster:
            dask_s = reproduce(
                tmp / "subset",
                tmp / "dask",
                scenes,
                ["--jobs", "2", "--backend", "dask", "--scheduler", cluster.scheduler_address],
            )
        local, on_cluster = (
            read_json(tmp / run / "report" / "results.json", "results", ValueError)
            for run in ("local", "dask")
        )
    differ = differences(comparable(local), comparable(on_cluster))
    identical = not differ
    rows = [
        {"run": "local processes (--jobs 2)", "seconds": local_s},
        {"run": "Dask LocalCluster, 2 workers", "seconds": dask_s},
    ]
    print_table(rows, ["run", "seconds"])
    print(f"frames {n_frames}, scenes {args.scenes}: results identical: {identical}")
    for path in differ[:20]:
        print(f"  differs: {path}")
    save(
        args.out,
        {
            "subset": {"train": args.train, "test_per_scene": args.test, "scenes": scenes},
            "frames": n_frames,
            "rows": rows,
            "identical": identical,
            "differences": differ,
        },
        command_line(),
    )
    if not identical:
        sys.exit("the Dask run's results differ from the local run's")


if __name__ == "__main__":
    main()
