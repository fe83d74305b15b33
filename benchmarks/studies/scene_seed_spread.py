"""How much the paper's table (per-scene class Jaccard under LSPI) moves with the training seed.

Each run is an ``rlseg reproduce`` output folder made with one segmenter seed for every
category (a registry whose ``defaults.segmenter_params`` is ``{seed: N}``, which
``results.json`` records; the features, the folds and everything else the same). The seed
drives each category's example draws and its calibration hold-out, in the models and in the
fold models the policies learn from. Per (scene, class) cell: each seed's Jaccard, their mean,
standard deviation and range; per seed: the mean over the cells, the cells at least the
paper's (as point estimates, and with the run's 90% interval above the paper's value) and the
scenes whose LSPI curve area is at least the fixed order's. The test frames are read to report
only; nothing is chosen by them.

Run: ``python -m benchmarks.studies.scene_seed_spread --run 0=OUT0 --run 1=OUT1 --run 2=OUT2``.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from benchmarks.common import STUDY_RESULTS, command_line, parser, print_table, save, seed_stats
from rlseg_core.experiments.report import paper_comparison


def seed_summary(results: dict) -> dict:
    """One run's headline figures from its ``results.json``."""
    counts = paper_comparison(results["jaccard"])
    cells = [r for r in results["jaccard"] if r["ours"] is not None and r["paper"] is not None]
    scenes = results["scenes"].values()
    return {
        "mean_of_cells": round(float(np.mean([r["ours"] for r in cells])), 2),
        "cells": counts["cells"],
        "at_least_paper": counts["at_least_paper"],
        "interval_above_paper": counts["interval_above_paper"],
        "lspi_area_at_least_fixed": sum(
            sum(s["policies"]["lspi"]["curve"]) >= sum(s["policies"]["fixed"]["curve"])
            for s in scenes
        ),
        "scenes": len(results["scenes"]),
    }


def cell_spread(runs: dict[int, dict]) -> list[dict]:
    """One row per (scene, class) cell every run scores: the Jaccard of each seed, their mean,
    sample standard deviation and range, and the paper's value."""
    seeds = sorted(runs)
    by_cell = {
        s: {(r["scene"], r["class"]): r for r in runs[s]["jaccard"] if r["ours"] is not None}
        for s in seeds
    }
    shared = [c for c in by_cell[seeds[0]] if all(c in by_cell[s] for s in seeds)]
    rows = []
    for scene, name in shared:
        values = [by_cell[s][(scene, name)]["ours"] for s in seeds]
        rows.append(
            {
                "scene": scene,
                "class": name,
                **seed_stats(seeds, values),
                "paper": by_cell[seeds[0]][(scene, name)]["paper"],
            }
        )
    return rows


def main():
    p = parser(__doc__, "scene_seed_spread.json", STUDY_RESULTS)
    p.add_argument(
        "--run",
        action="append",
        required=True,
        metavar="SEED=OUT",
        help="a segmenter seed and its rlseg reproduce output folder (repeat for each seed)",
    )
    args = p.parse_args()
    runs = {}
    for given in args.run:
        seed, _, folder = given.partition("=")
        path = Path(folder) / "results.json"
        if not seed.isdigit() or not path.is_file():
            p.error(f"--run {given}: expected SEED=OUT with OUT/results.json")
        results = json.loads(path.read_text())
        made_with = results["run"].get("segmenter_params", {}).get("seed", int(seed))
        if made_with != int(seed):  # runs of earlier versions do not record it
            p.error(f"--run {given}: that run's segmenters were trained with seed {made_with}")
        runs[int(seed)] = results
    if len(runs) < 2:
        p.error("give at least two runs")
    per_seed = {s: seed_summary(r) for s, r in sorted(runs.items())}
    cells = cell_spread(runs)
    print_table(cells, list(cells[0]))
    seed_rows = [{"seed": s, **v} for s, v in per_seed.items()]
    print_table(seed_rows, list(seed_rows[0]))
    means = [v["mean_of_cells"] for v in per_seed.values()]
    summary = {
        "mean_of_cells": {
            "mean": round(float(np.mean(means)), 2),
            "sd": round(float(np.std(means, ddof=1)), 2),
        },
        "median_cell_sd": round(float(np.median([c["sd"] for c in cells])), 2),
        "mean_abs_cell_change_from_seed0": {
            s: round(float(np.mean([abs(c[f"seed{s}"] - c["seed0"]) for c in cells])), 2)
            for s in per_seed
            if s != 0 and "seed0" in cells[0]
        },
        "largest_cell_ranges": sorted(cells, key=lambda c: -c["range"])[:5],
    }
    print(
        f"mean of cells {summary['mean_of_cells']['mean']:.2f} +- "
        f"{summary['mean_of_cells']['sd']:.2f} (sd over {len(runs)} seeds); median cell sd "
        f"{summary['median_cell_sd']:.2f} points"
    )
    save(args.out, {"seeds": per_seed, **summary, "cells": cells}, command_line())


if __name__ == "__main__":
    main()
