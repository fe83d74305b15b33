"""The colours of class ids in label maps, overlays and figures (class 0, unlabelled, black).

Each class gets the colour of a grid of sRGB colours farthest, in CIELAB, from black and from
every lower class's colour (greedy farthest-point selection, as Glasbey et al.'s palettes are
made), so that any two of the first few dozen look different; a class appended to the label
space leaves the others' colours as they were.
"""

from __future__ import annotations

import functools

import numpy as np

#: Levels per channel of the sRGB grid the colours are chosen from.
GRID_LEVELS = 12


def label_palette(n_classes: int) -> np.ndarray:
    """``(n_classes + 1, 3)`` uint8 colours; class 0 (unlabelled) is black. Deterministic."""
    return _palette(n_classes).copy()


@functools.lru_cache(maxsize=8)
def _palette(n_classes: int) -> np.ndarray:
    from skimage.color import rgb2lab

    levels = np.linspace(0, 255, GRID_LEVELS).round().astype(np.uint8)
    grid = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), -1).reshape(-1, 3)
    lab = rgb2lab(grid[None].astype(np.float64) / 255.0)[0]
    chosen = [0]  # black: the grid's first colour
    nearest = np.linalg.norm(lab - lab[0], axis=1)
    for _ in range(n_classes):  # label maps are 8-bit: far fewer classes than grid colours
        pick = int(np.argmax(nearest))
        chosen.append(pick)
        nearest = np.minimum(nearest, np.linalg.norm(lab - lab[pick], axis=1))
    return grid[chosen]


def colour_labels(label: np.ndarray, n_classes: int) -> np.ndarray:
    """RGB picture of a label map."""
    return label_palette(n_classes)[np.clip(label, 0, n_classes)]
