"""Pictures: label colours, depth colour maps, region boundaries and labelled panels."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.io.atomic import write_with


def pyplot():
    """Matplotlib's pyplot on the non-interactive Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def colour_depth(depth: np.ndarray) -> np.ndarray:
    """RGB picture of a depth map (turbo colour map; missing depth is black)."""
    import matplotlib

    valid = np.isfinite(depth)
    out = np.zeros(depth.shape + (3,), np.uint8)
    if valid.any():
        lo, hi = np.percentile(depth[valid], [1, 99])
        norm = np.clip((depth - lo) / max(hi - lo, 1e-6), 0, 1)
        rgba = matplotlib.colormaps["turbo"](np.where(valid, norm, 0))
        out = (rgba[..., :3] * 255).astype(np.uint8)
        out[~valid] = 0
    return out


def draw_boundaries(
    rgb: np.ndarray, regions: np.ndarray, colour_of_region: np.ndarray
) -> np.ndarray:
    """Draw each region's boundary pixels over ``rgb`` in its colour (``(R, 3)`` uint8)."""
    out = rgb.copy()
    edge = np.zeros(regions.shape, bool)
    edge[:, 1:] |= regions[:, 1:] != regions[:, :-1]
    edge[1:, :] |= regions[1:, :] != regions[:-1, :]
    out[edge] = colour_of_region[regions[edge]]
    return out


def save_panels(
    path: str | Path,
    panels: Sequence[np.ndarray],
    titles: Sequence[str],
    legend: dict[str, np.ndarray] | None = None,
    panel_width: float = 3.6,
) -> None:
    """Save images side by side with titles, and an optional colour legend, as a PNG
    (atomically)."""
    from matplotlib.patches import Patch

    plt = pyplot()

    height = panel_width * 0.8 + (0.8 if legend else 0.4)
    fig, axes = plt.subplots(1, len(panels), figsize=(panel_width * len(panels), height))
    axes = np.atleast_1d(axes)
    for ax, image, title in zip(axes, panels, titles, strict=False):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    if legend:
        handles = [Patch(color=np.asarray(c) / 255.0, label=name) for name, c in legend.items()]
        fig.legend(
            handles=handles,
            loc="lower center",
            ncol=min(6, len(handles)),
            fontsize=7,
            frameon=False,
        )
    fig.tight_layout(rect=(0, 0.12 if legend else 0, 1, 1))
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def plot_policy_weights(path: str | Path, weights: np.ndarray, actions: Sequence[str]) -> None:
    """The LSPI weight vector reshaped by action block (one row per action), as in the paper's
    figure."""
    plt = pyplot()

    k = len(actions)
    grid = np.asarray(weights).reshape(k, -1)
    fig, ax = plt.subplots(figsize=(0.35 * (1 + 2 * k) + 2.5, 0.35 * k + 1.5))
    lim = max(float(np.abs(grid).max()), 1e-9)
    im = ax.imshow(grid, cmap="coolwarm", vmin=-lim, vmax=lim)
    ax.set_yticks(range(k), actions, fontsize=8)
    names = (
        ["prior"]
        + [f"P{i + 1}" for i in range(k)]
        + [f"U{i + 1}" for i in range(k)]
        + ["bias"] * (grid.shape[1] - 1 - 2 * k)
    )
    ax.set_xticks(range(grid.shape[1]), names, fontsize=6, rotation=90)
    ax.set_title("LSPI weights by action block", fontsize=9)
    fig.colorbar(im, ax=ax, fraction=0.04)
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)


def plot_confusion(path, conf: np.ndarray, class_ids, class_names) -> None:
    """A row-normalised confusion matrix (ground truth rows, prediction columns) as a PNG."""
    plt = pyplot()
    ids = list(class_ids)
    cols = [0] + ids
    sub = conf[np.ix_(ids, cols)].astype(np.float64)
    sub = sub / np.maximum(sub.sum(axis=1, keepdims=True), 1)
    names = [class_names[c - 1] for c in ids]
    size = 3 + 0.22 * len(ids)
    fig, ax = plt.subplots(figsize=(size + 1, size))
    im = ax.imshow(100 * sub, cmap="viridis", vmin=0, vmax=100)
    ax.set_xticks(range(len(cols)), ["(none)"] + names, rotation=90, fontsize=7)
    ax.set_yticks(range(len(ids)), names, fontsize=7)
    ax.set_xlabel("predicted")
    ax.set_ylabel("ground truth")
    fig.colorbar(im, ax=ax, label="% of the ground-truth class")
    fig.tight_layout()
    write_with(path, lambda tmp: fig.savefig(tmp, format="png", dpi=110))
    plt.close(fig)
