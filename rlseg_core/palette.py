"""The colours of class ids in label maps, overlays and figures (class 0, unlabelled, black)."""

from __future__ import annotations

import numpy as np


def label_palette(n_classes: int, seed: int = 7) -> np.ndarray:
    """``(n_classes + 1, 3)`` uint8 colours; class 0 (unlabelled) is black. Deterministic."""
    rng = np.random.default_rng(seed)
    hues = (np.arange(n_classes) * 0.618033988749895) % 1.0
    sat = 0.55 + 0.4 * rng.random(n_classes)
    val = 0.65 + 0.35 * rng.random(n_classes)
    import colorsys

    colours = [colorsys.hsv_to_rgb(h, s, v) for h, s, v in zip(hues, sat, val, strict=True)]
    return np.vstack([[0, 0, 0], (np.array(colours) * 255).round()]).astype(np.uint8)


def colour_labels(label: np.ndarray, n_classes: int) -> np.ndarray:
    """RGB picture of a label map."""
    return label_palette(n_classes)[np.clip(label, 0, n_classes)]
