"""The far range of real indoor depth: the 99th percentile of each NYUv2 train frame's valid
depth, in metres, as read with the right scale and as centimetres read as millimetres would
read. The floor rlseg puts on it (``rlseg_core.io.frame.MIN_FAR_DEPTH_M``) must lie between
the two. Prints a table and writes JSON.

Run: ``python -m benchmarks.studies.depth_units [--data ../shared/data/nyuv2]``.
"""

from __future__ import annotations

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save
from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import MIN_FAR_DEPTH_M


def main():
    args = parser(__doc__, "depth_units.json", STUDY_RESULTS).parse_args()
    train = open_dataset(args.data, Registry().host).subset("train")
    far = []
    for k in range(len(train)):
        depth = train[k].depth
        far.append(float(np.percentile(depth[np.isfinite(depth)], 99)))
    far = np.asarray(far)
    rows = [
        {"read as": "millimetres (right)", "min": far.min(), "p1": np.percentile(far, 1)},
        {"read as": "centimetres as mm", "min": far.min() / 10, "p99": far.max() / 10},
    ]
    print_table(rows, ["read as", "min", "p1", "p99"])
    below = int((far < MIN_FAR_DEPTH_M).sum())
    print(f"floor {MIN_FAR_DEPTH_M} m; frames below it when read right: {below}")
    save(
        args.out,
        {
            "frames": int(far.size),
            "far_range_m": {"min": far.min(), "p1": np.percentile(far, 1), "max": far.max()},
            "as_centimetres_max_m": far.max() / 10,
            "floor_m": MIN_FAR_DEPTH_M,
            "frames_below_floor": below,
        },
        command_line(),
    )


if __name__ == "__main__":
    main()
