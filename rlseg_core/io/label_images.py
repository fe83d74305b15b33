"""Label maps as files a person can open: a palette PNG of class ids, an overlay on the colour
image with a legend of the classes in the map, and a legend JSON naming the class and colour
of every id in the map."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.errors import RlsegError
from rlseg_core.experiments.figures import colour_labels, label_palette
from rlseg_core.io.atomic import write_json, write_with

#: The legend panel's background and text colours (no class colour is grey).
LEGEND_BACKGROUND = (32, 32, 32)
LEGEND_TEXT = (235, 235, 235)


def label_files(path: Path) -> tuple[Path, Path, Path]:
    """The files :func:`write_label_png` writes for ``path``: the label PNG, its overlay and
    its legend."""
    path = Path(path)
    return (
        path,
        path.with_name(path.stem + "_overlay.png"),
        path.with_name(path.stem + "_legend.json"),
    )


def check_overwritable(paths: Sequence[Path]) -> None:
    """Refuse label-map paths whose files would overwrite anything but an earlier label map
    (one with its legend beside it), e.g. a dataset's own depth or label images."""
    for path in paths:
        files = label_files(path)
        taken = [f for f in files if f.exists()]
        if any(f.is_dir() for f in taken):
            raise RlsegError(f"{next(f for f in taken if f.is_dir())}: is a folder")
        if taken and not files[2].is_file():
            raise RlsegError(
                f"{taken[0]}: exists and is no label map of an earlier segmentation (no "
                f"{files[2].name} beside it); label maps never overwrite other files: "
                "choose another output"
            )


def write_label_png(
    path: Path, label: np.ndarray, rgb: np.ndarray, class_names: Sequence[str]
) -> None:
    """Write ``path`` (palette PNG of class ids), ``*_overlay.png`` (:func:`overlay_with_legend`)
    and ``*_legend.json`` (:func:`label_files`); the legend, written last, marks the files as a
    label map that a later run may overwrite (:func:`check_overwritable`)."""
    from PIL import Image

    png, overlay_png, legend_json = label_files(path)
    palette = label_palette(len(class_names))
    image = Image.fromarray(label.astype(np.uint8), mode="P")
    image.putpalette(palette.ravel().tolist())
    write_with(png, lambda tmp: image.save(tmp, format="PNG"))
    overlay = Image.fromarray(overlay_with_legend(label, rgb, class_names))
    write_with(overlay_png, lambda tmp: overlay.save(tmp, format="PNG"))
    legend = {
        int(c): {"name": _name(class_names, c), "rgb": [int(v) for v in palette[c]]}
        for c in np.unique(label)
    }
    write_json(legend_json, legend)


def overlay_with_legend(
    label: np.ndarray, rgb: np.ndarray, class_names: Sequence[str]
) -> np.ndarray:
    """``(H, W + panel width, 3)`` uint8: the label colours blended over the ``(H, W, 3)``
    colour image, and on its right a panel listing every class of the map, largest first, as a
    swatch of its colour, its name and its share of the pixels (in as many columns as the
    image height needs). Text and rows scale with the image height (rows of 14 pixels at
    240)."""
    import cv2

    n = len(class_names)
    h, w = label.shape
    blend = (0.45 * rgb + 0.55 * colour_labels(label, n)).astype(np.uint8)
    counts = np.bincount(label.ravel(), minlength=n + 1)
    present = sorted(np.flatnonzero(counts), key=lambda c: (-counts[c], c))
    scale = max(h / 240, 0.5)
    row, pad, font = max(int(round(14 * scale)), 8), max(int(round(4 * scale)), 2), 0.35 * scale
    shares = [100 * counts[c] / label.size for c in present]
    texts = [
        f"{_name(class_names, c)} {f'{s:.0f}' if s >= 1 else '<1'}%"
        for c, s in zip(present, shares, strict=True)
    ]
    text_w = max(cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, font, 1)[0][0] for t in texts)
    per_column = max((h - 2 * pad) // row, 1)
    column_w = 2 * pad + row + text_w
    columns = -(-len(present) // per_column)
    out = np.empty((h, w + pad + columns * column_w, 3), np.uint8)
    out[...] = LEGEND_BACKGROUND
    out[:, :w] = blend
    palette = label_palette(n)
    for i, (c, text) in enumerate(zip(present, texts, strict=True)):
        top, left = pad + (i % per_column) * row, w + pad + (i // per_column) * column_w
        out[top + 1 : top + row - 1, left : left + row - 2] = palette[c]
        baseline = top + row - max(int(round(3 * scale)), 2)
        origin = (left + row + pad, baseline)
        cv2.putText(out, text, origin, cv2.FONT_HERSHEY_SIMPLEX, font, LEGEND_TEXT, 1, cv2.LINE_AA)
    return out


def _name(class_names: Sequence[str], class_id: int) -> str:
    """The name of ``class_id`` (0: no class)."""
    return class_names[class_id - 1] if class_id else "(none)"
