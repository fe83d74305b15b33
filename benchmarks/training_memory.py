"""Peak memory of training: the resident set of every process of one ``rlseg train`` run.

Runs ``rlseg train DATA --cache CACHE --models TMP --jobs N`` (``--categories``, default
``--all``) in a fresh process and samples the resident set size of it and of every process it
starts (the joblib workers) every 0.2 s with psutil, keeping each process's peak. The largest
categories (wall, then floor) have the largest example sets, so ``--categories wall,floor``
gives the per-process peak of a full run in a few minutes. Memory-mapped feature pages count in
each process that touches them, so the sum over processes overstates the machine's use.
psutil comes with the ``dask`` extra.
Run: ``python -m benchmarks.training_memory --cache CACHE [--categories wall,floor] [--jobs 2]``.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from benchmarks.common import command_line, parser, print_table, save


def peak_rss(command: list[str], interval: float = 0.2) -> tuple[dict[int, dict], float, int]:
    """Run ``command``; each process's peak resident set (MB) and command line, the seconds
    taken and the exit code."""
    start = time.perf_counter()
    child = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    root, peaks = psutil.Process(child.pid), {}
    while child.poll() is None:
        try:
            tree = [root, *root.children(recursive=True)]
        except psutil.NoSuchProcess:
            break
        for proc in tree:
            try:
                rss = proc.memory_info().rss / 2**20
                entry = peaks.setdefault(
                    proc.pid, {"peak_mb": 0.0, "cmd": " ".join(proc.cmdline())}
                )
            except psutil.Error:
                continue
            entry["peak_mb"] = max(entry["peak_mb"], rss)
        time.sleep(interval)
    return peaks, time.perf_counter() - start, child.wait()


def main():
    p = parser(__doc__.splitlines()[0], "training_memory.json")
    p.add_argument("--cache", type=Path, required=True)
    p.add_argument("--categories", help="comma-separated categories (default: --all)")
    p.add_argument("--jobs", type=int, default=2)
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as models:
        command = [sys.executable, "-m", "rlseg_core.cli", "train", str(args.data)]
        command += ["--cache", str(args.cache), "--models", models, "--jobs", str(args.jobs)]
        command += ["--categories", args.categories] if args.categories else ["--all"]
        peaks, seconds, code = peak_rss(command)
    if code:
        sys.exit(f"rlseg train exited with {code}")
    rows = sorted(({"pid": pid, **v} for pid, v in peaks.items()), key=lambda r: -r["peak_mb"])
    for r in rows:
        r["cmd"] = r["cmd"][:60]
    print_table(rows, ["pid", "peak_mb", "cmd"])
    largest = rows[0]["peak_mb"] if rows else 0.0
    print(f"largest process {largest:.0f} MB; {len(rows)} processes; {seconds:.0f} s")
    save(
        args.out,
        {
            "categories": args.categories or "all",
            "jobs": args.jobs,
            "seconds": round(seconds, 1),
            "largest_process_mb": largest,
            "processes": rows,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
