"""The RGB-D frame every stage of rlseg consumes, with its validation and file readers."""

from __future__ import annotations

import hashlib
import numbers
import re
import warnings
from dataclasses import astuple, dataclass, field
from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.errors import FrameError, MissingFrameFileError, ModelError
from rlseg_core.io.atomic import read_json
from rlseg_core.io.bounded import load_npy
from rlseg_core.io.images import check_image_shape, decode_image

#: Depth values above this many metres are taken for millimetres passed as metres.
MAX_PLAUSIBLE_DEPTH_M = 50.0
#: Range of a plausible median depth of an indoor depth image, in metres.
PLAUSIBLE_MEDIAN_DEPTH_M = (0.1, 20.0)
#: Least plausible far range (99th percentile of the valid depth) of a room seen by an RGB-D
#: camera, in metres: centimetres read as millimetres fall below it (chosen on the NYUv2 train
#: frames, ``docs/measured_choices.md``).
MIN_FAR_DEPTH_M = 1.0


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the colour camera, in pixels of the stored frame."""

    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self):
        for name in ("fx", "fy", "cx", "cy"):
            value = getattr(self, name)
            if not np.isfinite(value):
                raise FrameError(f"intrinsics field '{name}' must be finite, got {value!r}")
            if name in ("fx", "fy") and value <= 0:
                raise FrameError(
                    f"intrinsics field '{name}' must be a positive number, got {value!r}"
                )

    def scaled(self, factor: float) -> Intrinsics:
        """The intrinsics of the same camera with images resized by ``factor``."""
        return Intrinsics(self.fx * factor, self.fy * factor, self.cx * factor, self.cy * factor)

    @classmethod
    def from_mapping(cls, data, where: str) -> Intrinsics:
        """``fx, fy, cx, cy`` of a mapping (other keys are ignored); ``where`` names it in the
        error of a missing or non-numeric field."""
        if not isinstance(data, dict):
            raise FrameError(
                f"{where}: an intrinsics file holds a JSON object with fx, fy, cx, cy, not a "
                f"{type(data).__name__}"
            )
        missing = [k for k in ("fx", "fy", "cx", "cy") if k not in data]
        if missing:
            raise FrameError(f"{where}: missing intrinsics field(s) {', '.join(missing)}")
        values = []
        for k in ("fx", "fy", "cx", "cy"):
            value = data[k]
            if isinstance(value, bool) or not isinstance(value, numbers.Real):
                raise FrameError(
                    f"{where}: intrinsics field '{k}' must be a number of pixels, got {value!r}"
                )
            values.append(float(value))
        try:
            return cls(*values)
        except FrameError as exc:
            raise FrameError(f"{where}: {exc}") from None

    @classmethod
    def from_json(cls, path: str | Path) -> Intrinsics:
        """Read ``fx, fy, cx, cy`` from a JSON file such as NYUv2's ``intrinsics.json``."""
        path = Path(path)
        return cls.from_mapping(read_json(path, "intrinsics file", FrameError), str(path))


#: NYUv2 colour-camera intrinsics at the native 640x480 (scale them for other sizes).
NYUV2_INTRINSICS_640 = Intrinsics(fx=518.857901, fy=519.469611, cx=325.582449, cy=253.736166)


def nyuv2_intrinsics(width: int) -> Intrinsics:
    """NYUv2's colour-camera intrinsics for an image ``width`` pixels wide."""
    return NYUV2_INTRINSICS_640.scaled(width / 640.0)


#: Width (pixels) of the frames models are trained and run on (NYUv2 at 320x240).
WORKING_WIDTH = 320


def to_working_width(
    rgb: np.ndarray, depth: np.ndarray, intrinsics: Intrinsics, width: int = WORKING_WIDTH
) -> tuple[np.ndarray, np.ndarray, Intrinsics, float]:
    """A frame resized to ``width`` (rgb by area averaging, depth by nearest neighbour), its
    intrinsics scaled with it, and the factor (1.0: unchanged)."""
    h, w = depth.shape
    factor = width / w
    if factor == 1.0:
        return rgb, depth, intrinsics, factor
    size = (width, max(1, int(round(h * factor))))
    rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
    depth = cv2.resize(depth, size, interpolation=cv2.INTER_NEAREST)
    return rgb, depth, intrinsics.scaled(factor), factor


#: How a frame's :attr:`RGBDFrame.content_hash` (a content key) is written.
CONTENT_KEY = re.compile(r"[0-9a-f]{32}")


def content_keys(data: dict, key: str, where) -> list[str]:
    """``data[key]`` of a model or policy file ``where``: a list of frame content keys (empty
    when absent); anything else is a :class:`~rlseg_core.errors.ModelError` naming the key."""
    keys = data.get(key, [])
    if not isinstance(keys, list) or not all(
        isinstance(k, str) and CONTENT_KEY.fullmatch(k) for k in keys
    ):
        raise ModelError(
            f"{where}: key '{key}' must be a list of frame content keys (32 lowercase "
            "hexadecimal digits each)"
        )
    return keys


@dataclass
class RGBDFrame:
    """One registered RGB-D frame.

    Attributes
    ----------
    rgb : ndarray, (H, W, 3) uint8
        Colour image, RGB channel order.
    depth : ndarray, (H, W) float32
        Depth along the optical axis in metres; ``NaN`` marks missing depth.
    intrinsics : Intrinsics
        Camera intrinsics at this resolution.
    label : ndarray, (H, W) uint8, optional
        Class ids, 0 = unlabelled.
    scene : str, optional
        Scene type (e.g. ``"bedroom"``).
    frame_id : str
        Identifier, unique within a dataset, for messages and reports (caching and seeds use
        :attr:`content_hash`).
    """

    rgb: np.ndarray
    depth: np.ndarray
    intrinsics: Intrinsics
    label: np.ndarray | None = None
    scene: str | None = None
    frame_id: str = "frame"
    source: str = field(default="<arrays>", repr=False)

    def __post_init__(self):
        where = self.source
        rgb, depth = np.asarray(self.rgb), np.asarray(self.depth)
        if rgb.ndim == 2 or (rgb.ndim == 3 and rgb.shape[2] != 3):
            channels = 1 if rgb.ndim == 2 else rgb.shape[2]
            hint = (
                " (RGBA? drop the alpha channel)"
                if channels == 4
                else " (grayscale? stack it to 3 channels)"
            )
            raise FrameError(f"{where}: rgb has {channels} channel(s); expected 3{hint}")
        if rgb.ndim != 3:
            raise FrameError(f"{where}: rgb must be an HxWx3 array, got shape {rgb.shape}")
        if rgb.dtype != np.uint8:
            raise FrameError(f"{where}: rgb must be uint8, got {rgb.dtype}{rgb_dtype_hint(rgb)}")
        if not rgb.size:
            raise FrameError(f"{where}: rgb holds no pixels ({_hw(rgb.shape)})")
        check_image_shape(*rgb.shape[:2], where)
        if depth.ndim != 2:
            raise FrameError(f"{where}: depth must be an HxW array, got shape {depth.shape}")
        if depth.shape != rgb.shape[:2]:
            raise FrameError(
                f"{where}: depth is {_hw(depth.shape)} but rgb is {_hw(rgb.shape)}; they must match"
            )
        if not np.issubdtype(depth.dtype, np.floating):
            raise FrameError(
                f"{where}: depth must be float metres, got {depth.dtype} (divide integer "
                f"millimetres by 1000)"
            )
        depth = depth.astype(np.float32, copy=False)
        if np.isinf(depth).any():
            raise FrameError(
                f"{where}: depth contains infinite values; use NaN to mark missing depth"
            )
        finite = depth[np.isfinite(depth)]
        if not (finite > 0).any():
            warnings.warn(
                f"{where}: depth holds no valid value (every pixel is 0 or NaN, missing): the "
                "geometry features describe nothing and the map cannot be trusted; is this the "
                "frame's depth image?",
                RuntimeWarning,
                stacklevel=3,
            )
        if finite.size and finite.min() < 0:
            raise FrameError(f"{where}: depth contains negative values (min {finite.min():.3f})")
        if finite.size and np.median(finite) > MAX_PLAUSIBLE_DEPTH_M:
            raise FrameError(
                f"{where}: depth median is {np.median(finite):.0f}, which looks like millimetres; "
                "depth must be in metres"
            )
        if self.label is not None:
            label = np.asarray(self.label)
            if label.shape != rgb.shape[:2]:
                raise FrameError(
                    f"{where}: label is {_hw(label.shape)} but rgb is {_hw(rgb.shape)}; they must "
                    f"match"
                )
            if not np.issubdtype(label.dtype, np.integer):
                raise FrameError(f"{where}: label must be an integer array, got {label.dtype}")
            self.label = label
        self.rgb, self.depth = rgb, depth

    def check_label_space(self, n_classes: int) -> None:
        """Refuse labels outside a label space of ``n_classes`` classes (0 is unlabelled)."""
        if self.label is None or not self.label.size:
            return
        low, high = int(self.label.min()), int(self.label.max())
        if low < 0 or high > n_classes:
            raise FrameError(
                f"{self.source}: label {low if low < 0 else high} is outside the label "
                f"space's {n_classes} classes (0 unlabelled, 1 to {n_classes}); "
                "add the class to the registry's dataset.classes, or relabel"
            )

    @cached_property
    def content_hash(self) -> str:
        """Hex digest of the pixels, depth, labels and intrinsics: the frame's identity for caching
        and seeding, so that renaming a file changes no result and other pixels never share one."""
        digest = hashlib.sha256()
        digest.update(
            repr((self.rgb.shape, tuple(float(v) for v in astuple(self.intrinsics)))).encode()
        )
        digest.update(np.ascontiguousarray(self.rgb).tobytes())
        digest.update(np.ascontiguousarray(self.depth, np.float32).tobytes())
        if self.label is not None:
            digest.update(b"label" + np.ascontiguousarray(self.label, np.int64).tobytes())
        return digest.hexdigest()[:32]

    @property
    def shape(self) -> tuple[int, int]:
        """``(H, W)`` of the frame."""
        return self.rgb.shape[:2]

    def mirrored(self) -> RGBDFrame:
        """The frame flipped left-right (colour, depth, labels, and the principal point
        ``cx' = W - 1 - cx``), as a camera would see the mirrored scene."""
        k = self.intrinsics
        return RGBDFrame(
            np.ascontiguousarray(self.rgb[:, ::-1]),
            np.ascontiguousarray(self.depth[:, ::-1]),
            Intrinsics(k.fx, k.fy, self.shape[1] - 1 - k.cx, k.cy),
            None if self.label is None else np.ascontiguousarray(self.label[:, ::-1]),
            self.scene,
            self.frame_id,
            f"{self.source} (mirrored)",
        )


def rgb_dtype_hint(rgb: np.ndarray) -> str:
    """How to turn a colour image of another type into 8-bit (empty if none applies)."""
    if np.issubdtype(rgb.dtype, np.floating):
        finite = rgb[np.isfinite(rgb)]
        if finite.size and finite.min() >= 0 and finite.max() <= 1:
            return " (floats in [0, 1]? use (rgb * 255).round().astype(np.uint8))"
    if rgb.dtype == np.uint16:
        return " (16-bit colour? use (rgb >> 8).astype(np.uint8))"
    return ""


def _hw(shape) -> str:
    return f"{shape[1]}x{shape[0]}" if len(shape) >= 2 else str(shape)


def _require_file(path: Path, kind: str) -> None:
    """Refuse a ``kind`` file (``"rgb"``, ``"depth"``, ...) that is missing or a folder."""
    if path.is_dir():
        raise FrameError(f"{path}: is a folder; expected the {kind} file")
    if not path.is_file():
        raise MissingFrameFileError(f"{path}: {kind} file not found")


def _imread(path: Path, kind: str, flags: int) -> np.ndarray:
    """Decode an image file (:func:`~rlseg_core.io.images.decode_image`); a missing or
    undecodable file is a :class:`FrameError` naming it."""
    _require_file(path, kind)
    return decode_image(path, kind, flags)


def read_rgb(path: str | Path) -> np.ndarray:
    """Read a colour image as ``(H, W, 3)`` uint8 RGB.

    Grayscale files are expanded to three channels and an alpha channel is dropped, as
    OpenCV's ``IMREAD_COLOR`` does; a file of more than 8 bits per channel (often a depth image
    given as colour) is refused.
    """
    image = _imread(Path(path), "rgb", cv2.IMREAD_COLOR | cv2.IMREAD_ANYDEPTH)
    if image.dtype != np.uint8:
        raise FrameError(
            f"{path}: colour image of {image.dtype} values; expected 8 bits per channel "
            "(is this the depth image?)"
        )
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


#: Depth file types :func:`read_depth` reads.
DEPTH_SUFFIXES = (".png", ".tif", ".tiff", ".npy")


def read_depth(path: str | Path, depth_scale: float = 1000.0) -> np.ndarray:
    """Read a depth image as float32 metres (NaN = missing).

    A 16-bit PNG or TIFF, or an integer ``.npy`` array, holds ``depth_scale`` units per metre
    (1000: millimetres, as Kinect and RealSense tools write; 0 = missing); a float32 TIFF or a
    float ``.npy`` array holds metres (0 or NaN = missing). Negative values are missing too,
    but depth that is mostly negative is refused.
    """
    path = Path(path)
    if path.suffix.lower() not in DEPTH_SUFFIXES:
        raise FrameError(f"{path}: depth must be one of {', '.join(DEPTH_SUFFIXES)}")
    if path.suffix.lower() == ".npy":
        raw = _read_npy(path)
    else:
        raw = _imread(path, "depth", cv2.IMREAD_UNCHANGED)
    if raw.ndim != 2:
        raise FrameError(f"{path}: depth must be single-channel, got shape {raw.shape}")
    if raw.dtype in (np.uint16, np.int32, np.int64, np.uint32):
        return depth_to_metres(raw, depth_scale, path)
    if raw.dtype in (np.float32, np.float64):
        return float_depth_to_metres(raw, path)
    raise FrameError(
        f"{path}: depth must be 16-bit integers ({depth_scale:g} per metre) or float metres, "
        f"got {raw.dtype}"
    )


def _read_npy(path: Path) -> np.ndarray:
    """A plain ``.npy`` array (no pickled objects)."""
    _require_file(path, "depth")
    depth = load_npy(path, "depth array", FrameError)
    if depth.ndim == 2:
        check_image_shape(*depth.shape, path)
    return depth


def depth_to_metres(raw: np.ndarray, depth_scale: float, where) -> np.ndarray:
    """Integer depth (``depth_scale`` units per metre, 0 = missing) as float32 metres with NaN
    for missing values, checked for plausible units (:func:`check_depth_units`)."""
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise FrameError(
            f"depth scale must be a positive number of depth units per metre, got {depth_scale!r}"
        )
    depth = _mark_missing(raw.astype(np.float32) / float(depth_scale), where)
    check_depth_units(depth, where, depth_scale)
    return depth


def float_depth_to_metres(depth: np.ndarray, where) -> np.ndarray:
    """Float depth in metres as float32 with NaN where missing (0, negative or not finite),
    checked for plausible units (:func:`check_depth_units`)."""
    out = _mark_missing(depth.astype(np.float32), where)
    check_depth_units(out, where, None)
    return out


def _mark_missing(depth: np.ndarray, where) -> np.ndarray:
    """``depth`` with NaN where it is 0, negative (e.g. a -1 marker) or not finite; refuses
    depth that is mostly negative, the sign of a camera whose z axis points backwards."""
    finite = np.isfinite(depth)
    negative = int(np.count_nonzero(finite & (depth < 0)))
    if negative > np.count_nonzero(finite & (depth > 0)):
        raise FrameError(
            f"{where}: {100 * negative / depth.size:.0f}% of the depth values are negative; "
            "depth is the distance in front of the camera along its optical axis (positive): "
            "negate depth whose z axis points backwards"
        )
    depth[~finite | (depth <= 0)] = np.nan
    return depth


def check_depth_units(depth: np.ndarray, path, depth_scale: float | None) -> None:
    """Refuse depth whose median is no plausible indoor distance (units off by a factor of 10+);
    ``depth_scale`` None: the depth was given as float metres."""
    finite = depth[np.isfinite(depth) & (depth > 0)]
    if finite.size < 0.01 * depth.size:
        return
    median = float(np.median(finite))
    low, high = PLAUSIBLE_MEDIAN_DEPTH_M
    if low <= median <= high:
        _check_far_range(finite, path, depth_scale)
        return
    if depth_scale is None:
        fix = (
            "float depth is read as metres: divide millimetres by 1000, or give integers with "
            "their units per metre (--depth-scale, depth_scale= in Python)"
        )
    elif low <= median * depth_scale**2 <= high:
        # the raw median read with the inverse scale would be plausible
        fix = (
            f"read with a depth scale of {depth_scale:g} units per metre; a scale in metres "
            f"per unit (as a RealSense camera reports its depth scale) is the inverse of "
            f"rlseg's: use --depth-scale {1 / depth_scale:g} (depth_scale={1 / depth_scale:g} "
            "in Python)"
        )
    else:
        fix = (
            f"read with a depth scale of {depth_scale:g} units per metre; expected millimetres "
            "in a 16-bit PNG (--depth-scale 1000), or set --depth-scale (depth_scale= in "
            "Python) to the file's units per metre"
        )
    raise FrameError(
        f"{path}: median depth is {median:.4g} m, outside the plausible {low:g}-{high:g} m; {fix}"
    )


def _check_far_range(valid: np.ndarray, path, depth_scale: float | None) -> None:
    """Refuse depth whose far range (99th percentile) is below :data:`MIN_FAR_DEPTH_M`: no room
    is that shallow, depth given ten times too small (centimetres read as millimetres) is."""
    far = float(np.percentile(valid, 99))
    if far >= MIN_FAR_DEPTH_M:
        return
    if depth_scale is None:
        fix = "float depth is read as metres: divide centimetres by 100"
    else:
        fix = (
            f"read with {depth_scale:g} units per metre; if the file holds centimetres, use "
            f"--depth-scale {depth_scale / 10:g} (depth_scale={depth_scale / 10:g} in Python)"
        )
    raise FrameError(
        f"{path}: 99% of the depth lies within {far:.3g} m, nearer than any room "
        f"(at least {MIN_FAR_DEPTH_M:g} m); {fix}"
    )


def read_label(path: str | Path, n_classes: int) -> np.ndarray:
    """Read an 8-bit label PNG (0 = unlabelled, 1..n_classes) and check its value range."""
    path = Path(path)
    label = _imread(path, "label", cv2.IMREAD_UNCHANGED)
    if label.ndim != 2 or label.dtype != np.uint8:
        raise FrameError(
            f"{path}: label must be a single-channel 8-bit PNG, got {label.dtype} {label.shape}"
        )
    if label.max() > n_classes:
        raise FrameError(f"{path}: label value {int(label.max())} exceeds the {n_classes} classes")
    return label
