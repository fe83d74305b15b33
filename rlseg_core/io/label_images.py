"""Label maps as files a person can open: a palette PNG of class ids, an overlay on the colour
image, and a legend JSON naming the class and colour of every id in the map."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.experiments.figures import colour_labels, label_palette
from rlseg_core.io.atomic import write_json, write_with


def write_label_png(
    path: Path, label: np.ndarray, rgb: np.ndarray, class_names: Sequence[str]
) -> None:
    """Write ``path`` (palette PNG of class ids), ``*_overlay.png`` and ``*_legend.json``."""
    from PIL import Image

    n = len(class_names)
    palette = label_palette(n)
    image = Image.fromarray(label.astype(np.uint8), mode="P")
    image.putpalette(palette.ravel().tolist())
    write_with(path, lambda tmp: image.save(tmp, format="PNG"))
    overlay = Image.fromarray((0.45 * rgb + 0.55 * colour_labels(label, n)).astype(np.uint8))
    write_with(
        path.with_name(path.stem + "_overlay.png"), lambda tmp: overlay.save(tmp, format="PNG")
    )
    legend = {
        int(c): {"name": class_names[c - 1] if c else "(none)", "rgb": [int(v) for v in palette[c]]}
        for c in np.unique(label)
    }
    write_json(path.with_name(path.stem + "_legend.json"), legend)
