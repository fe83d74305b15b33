"""Shared helpers of the benchmark scripts: argument defaults, a table printer, JSON output."""

from __future__ import annotations

import argparse
import platform
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from rlseg_core.io.atomic import write_json
from rlseg_core.version import machine as processor

DEFAULT_DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data" / "nyuv2"

#: Where the benchmarks and the accuracy studies write their result files.
RESULTS = Path(__file__).resolve().parent / "results"
STUDY_RESULTS = Path(__file__).resolve().parent / "studies" / "results"


def parser(description: str, default_out: str, results: Path = RESULTS) -> argparse.ArgumentParser:
    """Arguments every script takes: ``--data`` and ``--out`` (default: ``results/default_out``)."""
    p = argparse.ArgumentParser(description=description)
    p.add_argument(
        "--data",
        type=Path,
        default=DEFAULT_DATA,
        help="NYUv2 folder (default: ../shared/data/nyuv2)",
    )
    p.add_argument("--out", type=Path, default=results / default_out, help="JSON output")
    return p


def stats(values) -> dict:
    v = np.asarray(values, dtype=np.float64)
    return {
        "median": float(np.median(v)),
        "p90": float(np.percentile(v, 90)),
        "mean": float(v.mean()),
        "n": int(v.size),
    }


def slic_yardstick_ms(frames) -> list[float]:
    """Milliseconds of a bare ``skimage.segmentation.slic(rgb, n_segments=400)`` on each of
    ``frames``: the machine's speed at the time of a run, so that timings from runs on other
    machines, or on this one when it is busier, compare as multiples of it."""
    from skimage.segmentation import slic

    times = []
    for f in frames:
        t = time.perf_counter()
        slic(f.rgb, n_segments=400)
        times.append(1000 * (time.perf_counter() - t))
    return times


def print_table(rows: list[dict], columns: list[str]) -> None:
    widths = [max(len(c), *(len(_fmt(r.get(c))) for r in rows)) for c in columns]
    print("  ".join(c.rjust(w) for c, w in zip(columns, widths, strict=True)))
    for r in rows:
        print("  ".join(_fmt(r.get(c)).rjust(w) for c, w in zip(columns, widths, strict=True)))


def _fmt(v) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v if v is not None else "")


def machine() -> dict:
    """The Python, the processor (:func:`rlseg_core.version.machine`) and the instruction sets
    numpy's kernels use here."""
    from numpy._core._multiarray_umath import __cpu_features__

    simd = [
        k for k in ("AVX2", "FMA3", "AVX512F", "AVX512_SKX", "ASIMD") if __cpu_features__.get(k)
    ]
    return {"python": platform.python_version(), "processor": processor(), "simd": simd}


def command_line() -> str:
    """This run's command as a result file records it: ``python -m MODULE ARGS``."""
    import __main__

    spec = getattr(__main__, "__spec__", None)
    name = spec.name if spec is not None else Path(sys.argv[0]).stem
    return " ".join([f"python -m {name}", *sys.argv[1:]])


def save(path: Path, payload: dict, command: str) -> None:
    write_json(
        path,
        {
            "command": command,
            "machine": machine(),
            "date": time.strftime("%Y-%m-%d %H:%M:%S"),
            **payload,
        },
    )
    print(f"wrote {path}")


def override_params(registry, categories: dict, params: dict) -> None:
    """Put each of ``categories`` (name: its registry entry) back into ``registry`` with its own
    parameters overridden by ``params``."""
    for name, category in categories.items():
        registry.categories[name] = replace(category, params={**category.params, **params})


def seed_stats(seeds, values) -> dict:
    """``seed<N>`` for each of ``values`` (one per seed), their mean, sample standard deviation
    (0 for one seed) and range, rounded to 0.01."""
    values = [float(v) for v in values]
    return {
        **{f"seed{s}": round(v, 2) for s, v in zip(seeds, values, strict=True)},
        "mean": round(float(np.mean(values)), 2),
        "sd": round(float(np.std(values, ddof=1)), 2) if len(values) > 1 else 0.0,
        "range": round(float(np.ptp(values)), 2),
    }
