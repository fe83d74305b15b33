"""Time each stage of the superpixel + feature pipeline per 320x240 frame, single process.

Stages: geometry (points, normals, gravity), RANSAC planes, SLIC + plane cut/merge, and each
feature block. Reports median and p90 per frame and the process's peak resident memory, with
numpy and OpenCV held to one thread.
Run: ``python -m benchmarks.feature_speed [--frames 100]``.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, as the target says; set before numpy loads

import resource
import sys
import time
import warnings

import cv2
import numpy as np

from benchmarks.common import parser, print_table, save, stats
from rlseg_core.config.registry import Registry
from rlseg_core.geometry.gravity import compute_geometry
from rlseg_core.geometry.planes import find_planes
from rlseg_core.io.dataset import open_dataset
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.features import RegionContext


def main():
    p = parser(__doc__, "feature_speed.json")
    p.add_argument("--frames", type=int, default=100)
    args = p.parse_args()
    warnings.simplefilter("ignore", RuntimeWarning)
    cv2.setNumThreads(1)
    registry = Registry()
    dataset = open_dataset(args.data, registry.host)
    step = max(1, len(dataset) // args.frames)
    extractor = make_extractor(registry)
    times: dict[str, list[float]] = {}

    def timed(name, fn, *a):
        t = time.perf_counter()
        out = fn(*a)
        times.setdefault(name, []).append(1e3 * (time.perf_counter() - t))
        return out

    extractor.extract(dataset[0])  # warm up imports and caches
    for i in list(range(0, len(dataset), step))[: args.frames]:
        frame = dataset[i]
        t0 = time.perf_counter()
        geometry = timed("geometry", compute_geometry, frame)
        timed(
            "ransac planes (alone)",
            find_planes,
            geometry,
            np.random.default_rng(0),
            extractor.superpixelizer.plane_params,
        )
        rng = np.random.default_rng(0)
        sp = timed(
            "superpixels (planes + SLIC + merge)",
            extractor.superpixelizer.segment,
            frame,
            geometry,
            rng,
        )
        ctx = RegionContext(frame, geometry, sp)
        for name, block in extractor.blocks:
            timed(f"block {name}", block.compute, ctx)
        times.setdefault("total per frame (excl. 'alone')", []).append(
            1e3 * (time.perf_counter() - t0) - times["ransac planes (alone)"][-1]
        )
        t1 = time.perf_counter()
        extractor.extract(frame)
        times.setdefault("FeatureExtractor.extract", []).append(1e3 * (time.perf_counter() - t1))
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows = [
        {"stage": k, **{f"{m}_ms": v for m, v in stats(t).items() if m != "n"}, "frames": len(t)}
        for k, t in times.items()
    ]
    print_table(rows, ["stage", "median_ms", "p90_ms", "mean_ms", "frames"])
    print(f"peak resident memory: {peak_mb:.0f} MB")
    save(
        args.out,
        {"rows": rows, "peak_rss_mb": peak_mb, "superpixelizer": extractor.superpixelizer.config},
        " ".join(["python -m benchmarks.feature_speed", *sys.argv[1:]]),
    )


if __name__ == "__main__":
    main()
