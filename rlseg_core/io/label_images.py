"""Label maps as files a person can open: a palette PNG of class ids, an overlay on the colour
image with a legend of the classes in the map, and a legend JSON naming the class and colour
of every id in the map."""

from __future__ import annotations

import contextlib
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.errors import RlsegError
from rlseg_core.io.atomic import atomic_path, json_text
from rlseg_core.palette import colour_labels, label_palette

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


#: The text chunk (key and value) of every PNG that :func:`write_label_png` writes: what lets a
#: later run overwrite it, decided from the file itself.
MARKER = ("Software", "rlseg label map")


def is_label_map_png(path: Path) -> bool:
    """Whether ``path`` is a PNG written by :func:`write_label_png` (it carries :data:`MARKER`);
    read from the PNG's header chunks alone."""
    from PIL import Image

    from rlseg_core.io.bounded import MAX_IMAGE_FILE_BYTES, read_regular_bytes

    try:
        data = read_regular_bytes(path, "label map", RlsegError, MAX_IMAGE_FILE_BYTES)
        with Image.open(io.BytesIO(data)) as image:
            return image.format == "PNG" and image.text.get(MARKER[0]) == MARKER[1]
    except (RlsegError, OSError, ValueError, SyntaxError):
        return False


def check_overwritable(paths: Sequence[Path]) -> None:
    """Refuse label-map paths whose files would overwrite anything but an earlier label map:
    each existing PNG must carry :data:`MARKER`, and an existing legend stands beside a label
    PNG that does (a dataset's own images, or a stray legend, are never overwritten)."""
    for path in paths:
        files = label_files(path)
        taken = [f for f in files if f.exists() or f.is_symlink()]
        for f in taken:
            if f.is_dir():
                raise RlsegError(f"{f}: is a folder")
            if f.is_symlink() or not f.is_file():
                raise RlsegError(f"{f}: is no regular file; label maps never replace one")
        images = [f for f in files[:2] if f in taken]
        ours = [f for f in images if is_label_map_png(f)]
        foreign = [f for f in images if f not in ours]
        if not foreign and files[2] in taken and files[0] not in ours:
            foreign = [files[2]]
        if foreign:
            raise RlsegError(
                f"{foreign[0]}: exists and is no label map of an earlier segmentation (rlseg "
                "marks the PNGs it writes); label maps never overwrite other files: choose "
                "another output"
            )


def class_id_png(label: np.ndarray) -> bytes:
    """An 8-bit single-channel PNG of the class ids of ``label`` (a dataset's label map)."""
    import cv2

    return cv2.imencode(".png", label.astype(np.uint8), [cv2.IMWRITE_PNG_COMPRESSION, 9])[
        1
    ].tobytes()


def write_label_png(
    path: Path, label: np.ndarray, rgb: np.ndarray, class_names: Sequence[str]
) -> None:
    """Write ``path`` (palette PNG of class ids), ``*_overlay.png`` (:func:`overlay_with_legend`)
    and ``*_legend.json`` (:func:`label_files`) together: all three are written to temporary
    files first and renamed into place only once every one is complete, so a failure (a full
    disk) leaves all or none. Both PNGs carry :data:`MARKER`, which lets a later run overwrite
    them (:func:`check_overwritable`)."""
    from PIL import Image, PngImagePlugin

    png, overlay_png, legend_json = label_files(path)
    palette = label_palette(len(class_names))
    info = PngImagePlugin.PngInfo()
    info.add_text(*MARKER)
    image = Image.fromarray(label.astype(np.uint8), mode="P")
    image.putpalette(palette.ravel().tolist())
    overlay = Image.fromarray(overlay_with_legend(label, rgb, class_names))
    legend = {
        int(c): {"name": _name(class_names, c), "rgb": [int(v) for v in palette[c]]}
        for c in np.unique(label)
    }
    with contextlib.ExitStack() as stack:
        tmp = [stack.enter_context(atomic_path(f)) for f in (png, overlay_png, legend_json)]
        image.save(tmp[0], format="PNG", pnginfo=info)
        overlay.save(tmp[1], format="PNG", pnginfo=info)
        tmp[2].write_text(json_text(legend), encoding="utf-8")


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
