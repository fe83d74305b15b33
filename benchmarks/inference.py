"""Whole inference on one core: rgb + depth to a label map with the installed pack, beside a
bare ``skimage.segmentation.slic(rgb, n_segments=400)`` call on the same frames, by number of
categories (3, 12, 20, 39) and input size (320x240, 640x480), with the stage breakdown
(features, per-category segmenting, combination), and model loading in a fresh Python.

Run: ``python -m benchmarks.inference [--frames 30]``; frames are bedroom test frames of the
shared NYUv2 data. Writes ``benchmarks/results/inference.json`` (medians at top level:
``slic_ms``, ``total_ms``, ``ratio_to_slic``, ``per_category_ms``, ``load_s``) and, with
``--markdown``, a table and a plot.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"  # one core, as the target says; set before numpy loads

import subprocess
import sys
import time
from pathlib import Path

import cv2
import numpy as np

from benchmarks.common import parser, print_table, save, slic_yardstick_ms
from rlseg_core import Registry, RGBDFrame, Segmenter
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import to_working_width

LOAD = """import time; t = time.perf_counter(); from rlseg_core import Segmenter
s = Segmenter.load(labels={labels!r}); print(time.perf_counter() - t)"""


def _subsets(registry) -> dict[int, str]:
    objects = [n for n in registry.categories if n not in registry.background and n != "otherprop"]
    bedroom = registry.scene_objects("bedroom")
    rest = [n for n in objects if n not in bedroom]
    return {
        3: "wall,floor,ceiling",
        12: ",".join(registry.background + bedroom),
        20: ",".join(registry.background + bedroom + rest[:8]),
        39: "all",
    }


def _time_frame(seg: Segmenter, frame, size) -> dict:
    """Stage times (ms) of one frame at ``size`` (width, height), as ``Segmenter.segment``."""
    t0 = time.perf_counter()
    rgb = cv2.resize(frame.rgb, size, interpolation=cv2.INTER_AREA)
    depth = cv2.resize(frame.depth, size, interpolation=cv2.INTER_NEAREST)
    k = frame.intrinsics.scaled(size[0] / frame.rgb.shape[1])
    rgb, depth, k, _ = to_working_width(rgb, depth, k)
    features = seg.run.extractor.extract(RGBDFrame(rgb, depth, k))
    t1 = time.perf_counter()
    obs = seg.run.observe(features)
    t2 = time.perf_counter()
    seg.run.play(obs)
    t3 = time.perf_counter()
    return {"features": t1 - t0, "segmenting": t2 - t1, "combination": t3 - t2, "total": t3 - t0}


def main() -> None:
    p = parser(__doc__.splitlines()[0], "inference.json")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--markdown", type=Path, help="write a table here and a plot beside it")
    args = p.parse_args()
    cv2.setNumThreads(1)
    registry = Registry()
    bedroom = open_dataset(args.data, registry.host).subset("test", scenes="bedroom")
    frames = [bedroom[i] for i in range(min(args.frames, len(bedroom)))]
    slic_ms = slic_yardstick_ms(frames)
    rows = []
    for k, labels in _subsets(registry).items():
        seg = Segmenter.load(labels=labels)
        for size in ((320, 240), (640, 480)) if k in (12, 39) else ((320, 240),):
            _time_frame(seg, frames[0], size)  # warm up
            times = [_time_frame(seg, f, size) for f in frames]
            med = {s: 1000 * float(np.median([t[s] for t in times])) for s in times[0]}
            rows.append({"categories": k, "size": f"{size[0]}x{size[1]}", **med})
    loads = {}
    for k in (12, 39):
        labels = _subsets(registry)[k]
        runs = [
            float(
                subprocess.run(
                    [sys.executable, "-c", LOAD.format(labels=labels)],
                    capture_output=True,
                    text=True,
                    check=True,
                ).stdout
            )
            for _ in range(3)
        ]
        loads[k] = float(np.median(runs))
    small = [r for r in rows if r["size"] == "320x240"]
    ks = np.array([r["categories"] for r in small], float)
    per_category = float(np.polyfit(ks, [r["segmenting"] + r["combination"] for r in small], 1)[0])
    twelve = next(r for r in small if r["categories"] == 12)
    slic_median = float(np.median(slic_ms))
    print_table(rows, ["categories", "size", "features", "segmenting", "combination", "total"])
    print(
        f"bare slic {slic_median:.1f} ms; 12 categories {twelve['total']:.1f} ms "
        f"({twelve['total'] / slic_median:.2f} x slic); {per_category:.2f} ms per category; "
        f"load 12: {loads[12]:.2f} s, 39: {loads[39]:.2f} s"
    )
    save(
        args.out,
        {
            "slic_ms": slic_median,
            "total_ms": twelve["total"],
            "ratio_to_slic": twelve["total"] / slic_median,
            "per_category_ms": per_category,
            "load_s": loads[12],
            "load_39_s": loads[39],
            "frames": len(frames),
            "rows": rows,
        },
        "python -m benchmarks.inference " + " ".join(sys.argv[1:]),
    )
    if args.markdown:
        _write_markdown(args.markdown, rows, slic_median, per_category, loads, len(frames))


def _write_markdown(path: Path, rows, slic_median, per_category, loads, n_frames) -> None:
    from rlseg_core.experiments.figures import pyplot
    from rlseg_core.io.atomic import write_text, write_with

    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.4))
    small = [r for r in rows if r["size"] == "320x240"]
    ks = [r["categories"] for r in small]
    bottom = np.zeros(len(small))
    for stage in ("features", "segmenting", "combination"):
        values = np.array([r[stage] for r in small])
        ax.bar([str(k) for k in ks], values, bottom=bottom, label=stage)
        bottom += values
    ax.axhline(slic_median, color="k", ls="--", lw=1, label="bare SLIC")
    ax.set_xlabel("categories laid")
    ax.set_ylabel("ms per 320x240 frame, one core")
    ax.legend(fontsize=8)
    fig.tight_layout()
    png = path.with_suffix(".png")
    write_with(png, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    lines = [
        "# Inference cost per frame",
        "",
        f"Medians over {n_frames} bedroom test frames of NYUv2, one process held to one core, the "
        "installed pack, the fixed policy. Made by `python -m benchmarks.inference --frames "
        f"{n_frames} --markdown docs/inference_cost.md`.",
        "",
        f"Bare `slic(rgb, n_segments=400)`: {slic_median:.1f} ms. Each added category costs "
        f"{per_category:.2f} ms (slope over 3 to 39 categories). Loading the models in a fresh "
        f"Python, imports included: {loads[12]:.2f} s for 12, {loads[39]:.2f} s for 39.",
        "",
        "| categories | input | features (ms) | segmenting (ms) | combination (ms) | total (ms) |",
        "| ---: | --- | ---: | ---: | ---: | ---: |",
    ]
    lines += [
        f"| {r['categories']} | {r['size']} | {r['features']:.1f} | {r['segmenting']:.1f} | "
        f"{r['combination']:.1f} | {r['total']:.1f} |"
        for r in rows
    ]
    lines += ["", f"![cost]({png.name})", ""]
    write_text(path, "\n".join(lines))


if __name__ == "__main__":
    main()
