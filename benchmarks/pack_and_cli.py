"""The installed model pack as a user meets it: its size, loading 12 bedroom models (in a fresh
Python, imports included), segmenting frames through the Python API (as they are and
flip-averaged), and one ``rlseg segment`` of a single frame from the shell, Python start
included; beside them a bare ``slic`` call on the same frames, the machine's speed at the time
of the run (timings vary with it).

Run: ``python -m benchmarks.pack_and_cli [--frames 30] [--repeats 5]``; frames are bedroom test
frames of the shared NYUv2 data (the bundled sample's when it is missing).
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import time

from benchmarks.common import parser, print_table, save, slic_yardstick_ms, stats
from rlseg_core import Registry, Segmenter
from rlseg_core.io.dataset import open_dataset, sample_dataset_path
from rlseg_core.segmenter.pack import installed_pack_path

LOAD = "import time; t = time.perf_counter(); from rlseg_core import Segmenter; \
s = Segmenter.load(scene='bedroom'); print(time.perf_counter() - t, len(s.run.models))"


def api_ms(seg, frames) -> list[float]:
    """Milliseconds of ``seg.segment`` on each of ``frames``."""
    times = []
    for f in frames:
        t = time.perf_counter()
        seg.segment(f.rgb, f.depth)
        times.append(1000 * (time.perf_counter() - t))
    return times


def main() -> None:
    p = parser(__doc__.splitlines()[0], "pack_and_cli.json")
    p.add_argument("--frames", type=int, default=30)
    p.add_argument("--repeats", type=int, default=5)
    args = p.parse_args()
    pack = installed_pack_path()
    size_mb = sum(f.stat().st_size for f in pack.rglob("*") if f.is_file()) / 2**20
    loads = []
    for _ in range(args.repeats):
        out = subprocess.run([sys.executable, "-c", LOAD], capture_output=True, text=True)
        loads.append(float(out.stdout.split()[0]))
    data = args.data if args.data.is_dir() else sample_dataset_path()
    frames = open_dataset(data, Registry().host).subset("test", scenes="bedroom")
    frames = [frames[i] for i in range(min(args.frames, len(frames)))]
    seg = Segmenter.load(scene="bedroom")
    seg.segment(frames[0].rgb, frames[0].depth)  # warm caches (imports, allocators)
    slic_ms = slic_yardstick_ms(frames)
    per_frame = api_ms(seg, frames)
    flipped = api_ms(Segmenter.load(scene="bedroom", flip_average=True), frames)
    rlseg = shutil.which("rlseg") or "rlseg"
    cli = []
    with tempfile.TemporaryDirectory() as tmp:
        f = frames[0]
        source = data / "rgb" / f"{f.frame_id}.jpg", data / "depth" / f"{f.frame_id}.png"
        for _ in range(args.repeats):
            t = time.perf_counter()
            subprocess.run(
                [
                    rlseg,
                    "segment",
                    "--rgb",
                    str(source[0]),
                    "--depth",
                    str(source[1]),
                    "--scene",
                    "bedroom",
                    "-o",
                    f"{tmp}/out.png",
                ],
                check=True,
                capture_output=True,
            )
            cli.append(time.perf_counter() - t)
    rows = [
        {"measure": "pack size (MB)", "value": size_mb, "target": 15.0},
        {
            "measure": "load 12 bedroom models, imports included (s)",
            "value": stats(loads)["median"],
            "target": 0.5,
        },
        {
            "measure": "API segment per frame, 12 categories (ms)",
            "value": stats(per_frame)["median"],
            "target": None,
        },
        {
            "measure": "the same, flip-averaged (ms)",
            "value": stats(flipped)["median"],
            "target": None,
        },
        {
            "measure": "bare slic(rgb, n_segments=400) per frame, the yardstick (ms)",
            "value": stats(slic_ms)["median"],
            "target": None,
        },
        {
            "measure": "rlseg segment one frame, Python start included (s)",
            "value": stats(cli)["median"],
            "target": 3.0,
        },
    ]
    print_table(rows, ["measure", "value", "target"])
    save(
        args.out,
        {
            "pack_mb": size_mb,
            "load_s": stats(loads),
            "api_frame_ms": stats(per_frame),
            "api_flip_average_frame_ms": stats(flipped),
            "slic_ms": stats(slic_ms),
            "api_to_slic": stats(per_frame)["median"] / stats(slic_ms)["median"],
            "cli_single_frame_s": stats(cli),
            "frames": len(frames),
            "data": str(data),
            "rows": rows,
        },
        "python -m benchmarks.pack_and_cli " + " ".join(sys.argv[1:]),
    )


if __name__ == "__main__":
    main()
