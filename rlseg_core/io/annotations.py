"""Annotations from the labelling tools people use, drawn as label maps of class ids.

Three sources, each read into ``{image stem: [(class name, mask), ...]}`` with the masks in
drawing order (a later mask overwrites an earlier one where they overlap):

- ``labelme``: a folder of LabelMe JSON files (``polygon``, ``rectangle``, ``circle`` shapes);
- ``coco``: a COCO instance annotation JSON (polygons and RLE, decoded by pycocotools);
- ``masks``: a folder with one subfolder per class name holding binary mask PNGs (non-zero:
  the class) named after the images, as CVAT and Label Studio export per-class masks.
"""

from __future__ import annotations

import numbers
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.errors import DatasetError
from rlseg_core.io.atomic import read_json
from rlseg_core.io.images import check_image_shape, decode_image

FORMATS = ("labelme", "coco", "masks")

#: Mask file suffixes of the ``masks`` source.
MASK_SUFFIXES = (".png",)

Shapes = dict[str, list[tuple[str, np.ndarray]]]


def read_annotations(source: str | Path, kind: str) -> tuple[Shapes, dict[str, tuple[int, int]]]:
    """The masks of each image in ``source`` (a ``kind`` of :data:`FORMATS`) and each image's
    ``(height, width)``."""
    source = Path(source)
    readers = {"labelme": _labelme, "coco": _coco, "masks": _masks}
    if kind not in readers:
        raise DatasetError(f"unknown annotation format '{kind}'; expected one of {FORMATS}")
    shapes, sizes = {}, {}
    for stem, size, masks in readers[kind](source):
        if stem in shapes:
            raise DatasetError(f"{source}: image '{stem}' is annotated twice")
        shapes[stem], sizes[stem] = masks, size
    if not shapes:
        raise DatasetError(f"{source}: no {kind} annotations found")
    return shapes, sizes


def class_ids(names: Sequence[str], known: Sequence[str]) -> tuple[dict[str, int], list[str]]:
    """Class ids of annotation ``names`` in the label space ``known`` (1-based), the names it
    lacks appended in the order met; returns the mapping and the appended names."""
    added = [n for n in dict.fromkeys(names) if n not in known]
    space = list(known) + added
    return {n: space.index(n) + 1 for n in dict.fromkeys(names)}, added


def label_map(
    masks: list[tuple[str, np.ndarray]], ids: dict[str, int], size, base: np.ndarray | None = None
) -> np.ndarray:
    """The uint8 label map of one image's masks drawn over ``base`` (default: 0, unlabelled)."""
    label = np.zeros(size, np.uint8) if base is None else base.copy()
    for name, mask in masks:
        label[mask] = ids[name]
    return label


def _checked_size(height, width, where) -> tuple[int, int]:
    for name, v in (("height", height), ("width", width)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or v <= 0:
            raise DatasetError(f"{where}: image {name} must be a positive integer, got {v!r}")
    check_image_shape(int(height), int(width), where)
    return int(height), int(width)


def _label(value, where) -> str:
    if not isinstance(value, str) or not value.strip():
        raise DatasetError(f"{where}: a shape's label must be a class name, got {value!r}")
    return value.strip()


def _points(value, where) -> np.ndarray:
    try:
        points = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise DatasetError(f"{where}: points must be [x, y] pairs of numbers") from None
    if points.ndim != 2 or points.shape[1] != 2 or not np.isfinite(points).all():
        raise DatasetError(f"{where}: points must be [x, y] pairs of finite numbers")
    return points


def _labelme(source: Path) -> Iterator[tuple[str, tuple[int, int], list]]:
    """LabelMe files: ``shapes`` (``label``, ``points``, ``shape_type``) and the image size."""
    if not source.is_dir():
        raise DatasetError(f"{source}: LabelMe annotations are a folder of .json files")
    for path in sorted(source.glob("*.json")):
        data = read_json(path, "LabelMe file", DatasetError)
        if not isinstance(data, dict) or not isinstance(data.get("shapes"), list):
            raise DatasetError(f"{path}: a LabelMe file holds a 'shapes' list")
        size = _checked_size(data.get("imageHeight"), data.get("imageWidth"), path)
        stem = Path(str(data.get("imagePath") or path.name)).stem
        masks = []
        for i, shape in enumerate(data["shapes"]):
            where = f"{path}, shape {i + 1}"
            if not isinstance(shape, dict):
                raise DatasetError(f"{where}: a shape is a mapping")
            name = _label(shape.get("label"), where)
            points = _points(shape.get("points"), where)
            masks.append((name, _draw(shape.get("shape_type") or "polygon", points, size, where)))
        yield stem, size, masks


def _draw(kind: str, points: np.ndarray, size, where) -> np.ndarray:
    """The mask of one LabelMe shape."""
    canvas = np.zeros(size, np.uint8)
    if kind == "polygon" and len(points) >= 3:
        cv2.fillPoly(canvas, [np.round(points).astype(np.int32)], 1)
    elif kind == "rectangle" and len(points) == 2:
        (x0, y0), (x1, y1) = np.round(points).astype(np.int32)
        cv2.rectangle(canvas, (x0, y0), (x1, y1), 1, thickness=-1)
    elif kind == "circle" and len(points) == 2:
        centre, rim = points
        radius = int(round(float(np.hypot(*(rim - centre)))))
        cv2.circle(canvas, tuple(np.round(centre).astype(int).tolist()), radius, 1, -1)
    else:
        raise DatasetError(
            f"{where}: shape_type '{kind}' with {len(points)} points is not an area (polygons of "
            "3 or more points, rectangles and circles of 2 are)"
        )
    return canvas.astype(bool)


def _coco(source: Path) -> Iterator[tuple[str, tuple[int, int], list]]:
    """A COCO instance file: ``images``, ``categories``, ``annotations`` (polygons or RLE)."""
    from pycocotools import mask as coco_mask

    data = read_json(source, "COCO annotation file", DatasetError)
    if not isinstance(data, dict) or not all(
        isinstance(data.get(k), list) for k in ("images", "categories", "annotations")
    ):
        raise DatasetError(f"{source}: a COCO file holds 'images', 'categories', 'annotations'")
    names = {}
    for c in data["categories"]:
        if not isinstance(c, dict) or not isinstance(c.get("id"), int):
            raise DatasetError(f"{source}: every category has an integer 'id' and a 'name'")
        names[c["id"]] = _label(c.get("name"), f"{source}, category {c['id']}")
    images = {}
    for im in data["images"]:
        if not isinstance(im, dict) or not isinstance(im.get("id"), int):
            raise DatasetError(f"{source}: every image has an integer 'id'")
        where = f"{source}, image {im['id']}"
        size = _checked_size(im.get("height"), im.get("width"), where)
        images[im["id"]] = (Path(str(im.get("file_name", im["id"]))).stem, size, [])
    for k, ann in enumerate(data["annotations"]):
        where = f"{source}, annotation {k + 1}"
        if not isinstance(ann, dict) or ann.get("image_id") not in images:
            raise DatasetError(f"{where}: 'image_id' names no image of the file")
        if ann.get("category_id") not in names:
            raise DatasetError(f"{where}: 'category_id' names no category of the file")
        _, (h, w), masks = images[ann["image_id"]]
        seg = ann.get("segmentation")
        try:
            if isinstance(seg, list):
                for polygon in seg:
                    _points(np.reshape(polygon, (-1, 2)), where)
                rles = coco_mask.frPyObjects(seg, h, w)
                rle = coco_mask.merge(rles)
            elif isinstance(seg, dict) and "counts" in seg and "size" in seg:
                rle = coco_mask.frPyObjects(seg, h, w) if isinstance(seg["counts"], list) else seg
            else:
                raise DatasetError(f"{where}: 'segmentation' must be polygons or an RLE")
            with warnings.catch_warnings():  # pycocotools' own use of numpy's __array__
                warnings.simplefilter("ignore", DeprecationWarning)
                mask = coco_mask.decode(rle).astype(bool)
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"{where}: unreadable segmentation ({exc})") from None
        if mask.shape != (h, w):
            raise DatasetError(f"{where}: the mask is {mask.shape}, the image ({h}, {w})")
        masks.append((names[ann["category_id"]], mask))
    yield from images.values()


def _masks(source: Path) -> Iterator[tuple[str, tuple[int, int], list]]:
    """``source/<class name>/<image stem>.png`` binary masks."""
    if not source.is_dir():
        raise DatasetError(f"{source}: mask annotations are a folder of class folders")
    per_image: dict[str, list] = {}
    sizes: dict[str, tuple[int, int]] = {}
    for folder in sorted(p for p in source.iterdir() if p.is_dir()):
        for path in sorted(p for p in folder.iterdir() if p.suffix.lower() in MASK_SUFFIXES):
            mask = decode_image(path, "mask", cv2.IMREAD_GRAYSCALE) > 0
            if sizes.setdefault(path.stem, mask.shape) != mask.shape:
                raise DatasetError(
                    f"{path}: mask is {mask.shape[1]}x{mask.shape[0]}, other masks of the image "
                    f"are {sizes[path.stem][1]}x{sizes[path.stem][0]}"
                )
            per_image.setdefault(path.stem, []).append((folder.name, mask))
    for stem, masks in per_image.items():
        yield stem, sizes[stem], masks
