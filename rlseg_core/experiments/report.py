"""Figures, tables and the markdown report of a
:class:`~rlseg_core.experiments.reproduce.Reproduction`."""

from __future__ import annotations

import csv
import io
import math
import platform
from dataclasses import asdict
from pathlib import Path

import numpy as np

from rlseg_core.experiments.figures import plot_policy_weights, pyplot
from rlseg_core.experiments.paper import paper_table
from rlseg_core.io.atomic import write_json, write_text, write_with
from rlseg_core.io.dataset import shown_path
from rlseg_core.metrics import bootstrap_jaccard, format_percent, percentile_interval
from rlseg_core.palette import colour_labels
from rlseg_core.segmenter.loading import training_fingerprint
from rlseg_core.version import __version__, machine

COLOURS = {
    "lspi": "tab:green",
    "fixed": "tab:blue",
    "random": "tab:red",
    "oracle": "tab:cyan",
    "max-confidence": "tab:purple",
    "optimal": "gold",
}


def _save(fig, path: Path) -> None:
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    pyplot().close(fig)


def plot_curves(path: Path, panels: dict[str, dict], title: str) -> None:
    """A grid of reward-vs-actions plots, one per panel (``{name: {policy: curve}}``)."""
    plt = pyplot()
    n = len(panels)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.2 * cols, 3.2 * rows), squeeze=False)
    for ax, (name, curves) in zip(axes.ravel(), panels.items(), strict=False):
        for policy, curve in curves.items():
            ax.plot(
                range(len(curve)), curve, marker="o", ms=3, label=policy, color=COLOURS.get(policy)
            )
        ax.set_title(name, fontsize=10)
        ax.set_xlabel("number of actions (0: background only)", fontsize=8)
        ax.set_ylabel("mean reward (fw. Jaccard)", fontsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[n:]:
        ax.axis("off")
    axes.ravel()[0].legend(fontsize=7)
    fig.suptitle(title, fontsize=11)
    fig.tight_layout()
    _save(fig, path)


def plot_qualitative(path: Path, reproduction, scene_result: dict, policies: list[str]) -> None:
    """rgb, ground truth and each policy's final map for the scene's qualitative frames."""
    plt = pyplot()
    n_classes = len(reproduction.registry.class_names)
    first = scene_result["policies"][policies[0]]["qualitative"]
    ids = list(first)
    if not ids:
        return
    features = {f.frame_id: f for f in reproduction.features("test")}
    cols = 2 + len(policies)
    fig, axes = plt.subplots(len(ids), cols, figsize=(2.2 * cols, 1.75 * len(ids)), squeeze=False)
    for row, fid in zip(axes, ids, strict=False):
        frame = reproduction.dataset.frame(fid)
        regions = features[fid].regions
        panels = [frame.rgb, colour_labels(frame.label, n_classes)]
        panels += [
            colour_labels(
                np.asarray(scene_result["policies"][p]["qualitative"][fid])[regions], n_classes
            )
            for p in policies
        ]
        for ax, image, title in zip(row, panels, ["rgb", "ground truth"] + policies, strict=False):
            ax.imshow(image)
            ax.set_title(f"{title}" if fid == ids[0] else "", fontsize=8)
            ax.axis("off")
        row[0].set_ylabel(fid)
    fig.tight_layout()
    _save(fig, path)


#: Coverage of the intervals the report gives, and the bootstrap draws behind them.
INTERVAL_LEVEL, RESAMPLES = 0.9, 1000


def scene_draws(res: dict) -> dict[str, np.ndarray]:
    """A scene's bootstrap draws of each class's LSPI Jaccard (percent), over its test frames
    (empty for a result without per-frame counts)."""
    counts = res.get("jaccard_counts")
    if not counts:
        return {}
    names = list(counts)
    draws = bootstrap_jaccard(np.array([counts[n] for n in names]), RESAMPLES)
    return {n: draws[:, k] for k, n in enumerate(names)}


def jaccard_rows(reproduction, results: dict) -> list[dict]:
    """Per scene and class: our LSPI Jaccard (percent) with its bootstrap interval over the
    scene's test frames, the paper's and Gupta et al.'s."""
    paper = paper_table()
    rows = []
    for scene, res in results["scenes"].items():
        draws = scene_draws(res)
        for name, value in res["policies"]["lspi"]["jaccard"].items():
            ref = paper.get(name, {})
            ours = (
                None
                if value is None or (isinstance(value, float) and math.isnan(value))
                else 100 * value
            )
            theirs = ref.get(scene)
            drawn = draws.get(name)
            low, high = (
                percentile_interval(drawn, INTERVAL_LEVEL).tolist()
                if ours is not None and drawn is not None and not np.isnan(drawn).all()
                else (None, None)  # a class none of the scene's test frames holds
            )
            rows.append(
                {
                    "scene": scene,
                    "class": name,
                    "ours": ours,
                    "ours_low": low,
                    "ours_high": high,
                    "paper": theirs,
                    "gupta_cvpr13": ref.get("gupta_cvpr13"),
                    "gupta_eccv14": ref.get("gupta_eccv14"),
                    "ours_minus_paper": None if ours is None or theirs is None else ours - theirs,
                }
            )
    return rows


def write_report(reproduction, results: dict) -> None:
    """Write curves, control-set and optimal plots, the qualitative figure, Jaccard tables,
    results.json and report.md."""
    out = reproduction.out
    _write_figures(reproduction, results)
    rows = jaccard_rows(reproduction, results)
    _write_jaccard_tables(out, rows)
    run = describe_run(reproduction)
    slim = {
        **results,
        "scenes": {
            s: {
                **r,
                "policies": {
                    p: {k: v for k, v in pr.items() if k != "qualitative"}
                    for p, pr in r["policies"].items()
                },
            }
            for s, r in results["scenes"].items()
        },
    }
    write_json(out / "results.json", {"run": run, **slim, "jaccard": rows})
    write_text(out / "report.md", _report_text(reproduction, results, rows, run))


def _protocol(config) -> tuple[str, str]:
    """How the run's policies learn and are scored: a plot title and a report sentence."""
    if config.policy_frames == "scene":
        return (
            f"{config.folds}-fold cross-validation per scene",
            "each scene's policies are cross-validated on that scene's test frames "
            f"({config.folds} folds: learn on the others, score the held-out fold)",
        )
    seen = (
        "models trained on the other folds of a "
        f"{config.cross_fit_folds}-fold split of the train frames"
        if config.policy_frames == "cross-fitted"
        else "those segmenters"
    )
    return (
        f"policies learned on the train frames ({config.policy_frames}), scored on each "
        "scene's test frames",
        f"each scene's policies learn from every train frame (as {seen} see them) and are "
        "scored on all of the scene's test frames",
    )


def _write_figures(reproduction, results: dict) -> None:
    """``curves.png``, ``control_sets.png``, ``optimal.png``, ``qualitative.png`` and
    ``lspi_weights.png`` (each where its results exist)."""
    out = reproduction.out
    policies = reproduction.config.policies
    scenes = results["scenes"]
    plot_curves(
        out / "curves.png",
        {s: {p: r["policies"][p]["curve"] for p in policies} for s, r in scenes.items()},
        _protocol(reproduction.config)[0],
    )
    if results["control"]:
        plot_curves(
            out / "control_sets.png",
            {
                f"control set {t} ({', '.join(r['pair'])} not both; {r['frames']} frames)": {
                    p: r["policies"][p]["curve"] for p in policies
                }
                for t, r in results["control"].items()
            },
            "living room, control sets",
        )
    if results["optimal"]:
        opt = results["optimal"]
        plot_curves(
            out / "optimal.png",
            {
                f"living room, {len(opt['objects'])} objects, all {opt['orders_per_image']} "
                f"orders": {p: r["curve"] for p, r in opt["policies"].items()}
            },
            "optimal order vs policies",
        )
    if "living_room" in scenes:
        plot_qualitative(
            out / "qualitative.png",
            reproduction,
            scenes["living_room"],
            [p for p in ("lspi", "fixed", "random", "oracle") if p in policies],
        )
        weights = scenes["living_room"]["policies"].get("lspi", {}).get("weights")
        if weights:
            plot_policy_weights(
                out / "lspi_weights.png", np.asarray(weights[0]), scenes["living_room"]["actions"]
            )


def _write_jaccard_tables(out: Path, rows: list[dict]) -> None:
    """``jaccard.csv`` and ``jaccard.md``: per scene and class, ours beside the paper's."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]) if rows else ["scene"])
    writer.writeheader()
    for r in rows:
        writer.writerow(
            {
                k: ("" if v is None else (f"{v:.2f}" if isinstance(v, float) else v))
                for k, v in r.items()
            }
        )
    write_text(out / "jaccard.csv", buf.getvalue())
    md = [
        f"| scene | class | ours (LSPI) | {INTERVAL_LEVEL:.0%} interval | paper | ours - paper | "
        "Gupta CVPR13 | Gupta ECCV14 |",
        "| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |",
    ]
    md += [
        f"| {r['scene']} | {r['class']} | {format_percent(r['ours'])} | {_interval(r)} | "
        + " | ".join(
            format_percent(r[k], signed=k == "ours_minus_paper")
            for k in ("paper", "ours_minus_paper", "gupta_cvpr13", "gupta_eccv14")
        )
        + " |"
        for r in rows
    ]
    write_text(
        out / "jaccard.md",
        "# Per-class Jaccard (%) per scene: LSPI policy, folds pooled\n\n"
        f"Intervals: {INTERVAL_LEVEL:.0%} percentile bootstrap over the scene's test frames "
        f"({RESAMPLES} draws).\n\n" + "\n".join(md) + "\n",
    )


def _report_text(reproduction, results, rows, run) -> str:
    """The markdown of ``report.md``, section by section."""
    policies = reproduction.config.policies
    lines = _header(reproduction, results, run)
    lines += _scene_tables(results, policies)
    lines += _control_section(results, policies)
    lines += _optimal_section(results, policies)
    lines += _closing_section(reproduction, results, rows)
    return "\n".join(lines) + "\n"


def _header(reproduction, results, run) -> list[str]:
    lines = [
        '# Reproduction of Reza & Kosecka, "Reinforcement Learning for Semantic Segmentation in '
        'Indoor Scenes"',
        "",
        f"Command: `{reproduction.command}`; rlseg {run['rlseg']}, Python {run['python']}, "
        f"numpy {run['numpy']}, scikit-learn {run['scikit-learn']}, {run['machine']}; feature "
        f"config `{run['feature_config']}`.",
        f"This run took {results['seconds_this_run'] / 60:.1f} min; steps run: "
        f"{', '.join(results['steps_run']) or 'none'}; reused: "
        f"{', '.join(results['steps_skipped']) or 'none'}.",
        "",
        "Segmenters are trained on the train split; "
        + _protocol(reproduction.config)[1]
        + ". The reward is the paper's pixel-wise",
        "frequency-weighted Jaccard of the map after background (wall, floor, ceiling) and each "
        "action.",
    ]
    if results["untrainable"]:
        lines += [
            "",
            f"Categories without a positive training region, left out of the action sets: "
            f"{', '.join(results['untrainable'])}.",
        ]
    return lines


def _scene_tables(results, policies) -> list[str]:
    lines: list[str] = []
    lines += [
        "",
        "## Mean reward after all actions, per scene",
        "",
        "Step 0 is the background-only map (the same for every policy); `lspi after 1` the map "
        "after LSPI's first object.",
        "",
        "| scene | frames | background only | lspi after 1 | " + " | ".join(policies) + " |",
        "| --- | ---: | ---: | ---: |" + " ---: |" * len(policies),
    ]
    for scene, r in results["scenes"].items():
        first = r["policies"][policies[0]]["curve"]
        lines.append(
            f"| {scene} | {r['frames']} | {first[0]:.3f} | "
            f"{r['policies'].get('lspi', r['policies'][policies[0]])['curve'][1]:.3f} | "
            + " | ".join(f"{r['policies'][p]['curve'][-1]:.3f}" for p in policies)
            + " |"
        )
    lines += [
        "",
        "## Mean reward summed over the action steps (area under the curve), per scene",
        "",
        "| scene | " + " | ".join(policies) + " |",
        "| --- |" + " ---: |" * len(policies),
    ]
    for scene, r in results["scenes"].items():
        lines.append(
            f"| {scene} | "
            + " | ".join(f"{sum(r['policies'][p]['curve']):.3f}" for p in policies)
            + " |"
        )
    lines += ["", "![curves](curves.png)"]
    return lines


def _control_section(results, policies) -> list[str]:
    lines: list[str] = []
    if results["control"]:
        lines += [
            "",
            "## Living-room control sets",
            "",
            "The paper chooses the folds' images so that a pair of frequent objects does not "
            "appear in every image; here a control",
            "set is the living-room test frames that do not contain both objects of the pair, with "
            "the paper's 9 control objects as actions.",
            "",
        ]
        for tag, r in results["control"].items():
            lines.append(
                f"- Set {tag} ({', '.join(r['pair'])}): {r['frames']} of {r['of']} frames; reward "
                f"after {len(r['actions'])} actions: "
                + ", ".join(f"{p} {r['policies'][p]['curve'][-1]:.3f}" for p in policies)
            )
        lines += ["", "![control sets](control_sets.png)"]
    return lines


def _optimal_section(results, policies) -> list[str]:
    lines: list[str] = []
    if results["optimal"]:
        o = results["optimal"]
        lines += [
            "",
            "## Optimal order",
            "",
            f"The {len(o['objects'])} most frequent living-room objects "
            f"({', '.join(o['objects'])}); every one of the {o['orders_per_image']} orders per "
            f"image, "
            "keeping the one with the largest summed reward. Mean reward after each action:",
            "",
            "| policy | " + " | ".join(str(i) for i in range(len(o["objects"]) + 1)) + " |",
            "| --- |" + " ---: |" * (len(o["objects"]) + 1),
        ]
        # the run's policy order, whether the step was computed now or read back from its record
        shown = [p for p in policies if p in o["policies"]] + ["optimal"]
        for p in shown:
            curve = o["policies"][p]["curve"]
            lines.append(f"| {p} | " + " | ".join(f"{v:.3f}" for v in curve) + " |")
        lines += ["", "![optimal](optimal.png)"]
    return lines


def _closing_section(reproduction, results, rows) -> list[str]:
    lines: list[str] = []
    lines += [
        "",
        "## Per-class Jaccard (LSPI, folds pooled) beside the paper",
        "",
        "See [jaccard.md](jaccard.md) and `jaccard.csv`.",
    ]
    counts = paper_comparison(rows)
    if counts["cells"]:
        lines.append(
            f"Ours at least the paper's in {counts['at_least_paper']} of {counts['cells']} "
            f"(scene, class) cells as point estimates; mean difference "
            f"{counts['mean_difference']:+.1f} points."
        )
        if counts["with_interval"]:
            lines.append(
                f"With {INTERVAL_LEVEL:.0%} intervals over each scene's test frames: above the "
                f"paper's in {counts['interval_above_paper']} of {counts['with_interval']} "
                f"cells, below in {counts['interval_below_paper']}, the rest within noise."
            )
    mean = mean_interval(results)
    if mean is not None:
        lines.append(
            f"Mean over the cells: {mean[0]:.1f}, {INTERVAL_LEVEL:.0%} interval {mean[1]:.1f} to "
            f"{mean[2]:.1f} (the scenes' frames drawn independently)."
        )
    if (reproduction.out / "qualitative.png").is_file():
        lines += ["", "## Living-room examples", "", "![qualitative](qualitative.png)"]
    if (reproduction.out / "lspi_weights.png").is_file():
        lines += ["", "![LSPI weights](lspi_weights.png)"]
    return lines


def paper_comparison(rows: list[dict]) -> dict:
    """How :func:`jaccard_rows` compare with the paper's: the cells both score, ours at least
    the paper's as point estimates, the cells with an interval and those whose interval lies
    above or below the paper's value, and the mean difference (points)."""
    both = [r for r in rows if r["ours"] is not None and r["paper"] is not None]
    sure = [r for r in both if r["ours_low"] is not None]
    return {
        "cells": len(both),
        "at_least_paper": sum(r["ours"] >= r["paper"] for r in both),
        "with_interval": len(sure),
        "interval_above_paper": sum(r["ours_low"] > r["paper"] for r in sure),
        "interval_below_paper": sum(r["ours_high"] < r["paper"] for r in sure),
        "mean_difference": float(np.mean([r["ours_minus_paper"] for r in both])) if both else 0.0,
    }


def mean_interval(results: dict) -> tuple[float, float, float] | None:
    """The mean of every scene's LSPI class Jaccards (percent) and its interval, each scene's
    test frames drawn independently (None without per-frame counts)."""
    draws = [scene_draws(res) for res in results["scenes"].values()]
    if not draws or not all(draws):
        return None
    cells = np.column_stack([d for scene in draws for d in scene.values()])
    point = [
        100 * v
        for res in results["scenes"].values()
        for v in res["policies"]["lspi"]["jaccard"].values()
        if v is not None and not math.isnan(v)
    ]
    low, high = percentile_interval(np.nanmean(cells, axis=1), INTERVAL_LEVEL).tolist()
    return float(np.mean(point)), low, high


def _interval(row: dict) -> str:
    """``low-high`` of a row's interval, or ``-``."""
    if row["ours_low"] is None:
        return "-"
    return f"{row['ours_low']:.1f}-{row['ours_high']:.1f}"


def describe_run(reproduction) -> dict:
    """Versions, machine and configuration for the report."""
    import sklearn

    return {
        "rlseg": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "scikit-learn": sklearn.__version__,
        "machine": machine(),
        "config": asdict(reproduction.config),
        "segmenter_params": reproduction.registry.config.defaults["segmenter_params"],
        "feature_config": reproduction.cache.extractor.config_hash,
        "data": shown_path(reproduction.dataset.source),
        "frames": len(reproduction.dataset),
        "data_fingerprint": training_fingerprint(
            reproduction.features("train") + reproduction.features("test")
        ),
    }
