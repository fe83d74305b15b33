"""Camera intrinsics as cameras and their tools write them, fitted to the frames they describe.

Read by :func:`read_calibration`: rlseg's JSON (``fx, fy, cx, cy`` and optionally ``width``,
``height``), Open3D's ``PinholeCameraIntrinsic`` JSON (``intrinsic_matrix`` column-major,
``width``, ``height``) and a ROS ``CameraInfo`` YAML (``K`` or ``k``, or the calibration file's
``camera_matrix.data``; ``width``/``height`` or ``image_width``/``image_height``). Intrinsics
that record their image size are scaled to a frame of the same aspect ratio; a frame of another
aspect ratio, or a principal point outside the frame, is refused with the fix named.
"""

from __future__ import annotations

import numbers
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from rlseg_core.errors import FrameError
from rlseg_core.io.atomic import read_json
from rlseg_core.io.bounded import read_yaml
from rlseg_core.io.frame import Intrinsics, nyuv2_intrinsics

#: Largest relative difference of the two scale factors (width and height) of a frame whose
#: intrinsics were recorded at another size, for the frame to count as the same aspect ratio.
ASPECT_TOLERANCE = 0.01
#: NYUv2's frames' aspect ratio (width / height), for which its intrinsics are a fair default.
NYUV2_ASPECT = 4 / 3


@dataclass(frozen=True)
class Calibration:
    """A colour camera's intrinsics and, where the source records it, the image size
    (``(width, height)``) they are in pixels of.

    Attributes
    ----------
    intrinsics : Intrinsics
    size : tuple of int, optional
    source : str
        Names the file or argument they came from, in errors.
    """

    intrinsics: Intrinsics
    size: tuple[int, int] | None = None
    source: str = "intrinsics"

    def for_frame(self, width: int, height: int) -> Intrinsics:
        """The intrinsics in pixels of a ``width`` x ``height`` frame: scaled from the recorded
        size, refused for a frame of another aspect ratio or a principal point outside it."""
        k = self.intrinsics
        if self.size is not None and self.size != (width, height):
            w0, h0 = self.size
            sx, sy = width / w0, height / h0
            if abs(sx - sy) > ASPECT_TOLERANCE * max(sx, sy):
                raise FrameError(
                    f"{self.source}: intrinsics are for a {w0}x{h0} image but the frame is "
                    f"{width}x{height}, another aspect ratio; calibrate the camera at "
                    f"{width}x{height} or give frames of {w0}x{h0}"
                )
            k = k.scaled(sx)
        if not (0 <= k.cx < width and 0 <= k.cy < height):
            raise FrameError(
                f"{self.source}: principal point ({k.cx:g}, {k.cy:g}) lies outside the "
                f"{width}x{height} frame: intrinsics of another resolution? record the image "
                "size they are for (width and height) so that they are scaled to the frame"
            )
        return k


def read_calibration(path: str | Path) -> Calibration:
    """The calibration in ``path``: ``.json`` (rlseg's or Open3D's) or ``.yaml``/``.yml``
    (ROS ``CameraInfo``), see the module docstring."""
    return read_camera_file(path)[0]


def read_camera_file(path: str | Path) -> tuple[Calibration, dict]:
    """:func:`read_calibration` and the file's mapping itself (for fields beside the camera,
    such as a camera folder's ``depth_scale``), the file read once."""
    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml"):
        data = read_yaml(path, "camera info file", FrameError)
        return _from_camera_info(data, str(path)), data
    data = read_json(path, "intrinsics file", FrameError)
    if isinstance(data, dict) and "intrinsic_matrix" in data:
        return _from_open3d(data, str(path)), data
    return calibration_from_mapping(data, str(path)), data


def calibration_from_mapping(data, where: str) -> Calibration:
    """rlseg's form: ``fx, fy, cx, cy`` and optionally ``width`` and ``height``."""
    return Calibration(Intrinsics.from_mapping(data, where), _size(data, where), where)


def calibration_from_matrix(
    k, width: int | None = None, height: int | None = None, where: str = "K"
) -> Calibration:
    """A 3x3 camera matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]`` (and optionally the image
    size it is for)."""
    try:
        m = np.asarray(k, dtype=np.float64)
    except (TypeError, ValueError):
        raise FrameError(f"{where}: a camera matrix is a 3x3 array of numbers") from None
    if m.shape != (3, 3):
        raise FrameError(f"{where}: a camera matrix is 3x3, got shape {m.shape}")
    if not np.isfinite(m).all():
        raise FrameError(f"{where}: a camera matrix holds finite numbers only")
    if not (m[2] == (0, 0, 1)).all() or m[1, 0] != 0:
        raise FrameError(
            f"{where}: a pinhole camera matrix has the last row 0, 0, 1 and 0 below fx; got "
            f"{m.tolist()}"
        )
    size = None
    if width is not None or height is not None:
        size = _size({"width": width, "height": height}, where)
    values = {"fx": m[0, 0], "fy": m[1, 1], "cx": m[0, 2], "cy": m[1, 2]}
    return Calibration(Intrinsics.from_mapping(values, where), size, where)


def fitted_intrinsics(given, width: int, height: int, where: str = "intrinsics") -> Intrinsics:
    """Intrinsics for a ``width`` x ``height`` frame from what a user gives: None (NYUv2's,
    scaled to the width, with a warning when the frame is not 4:3), an :class:`Intrinsics` (of
    this frame), a :class:`Calibration`, a dict (rlseg's form) or a 3x3 camera matrix."""
    if given is None:
        if abs(width / height - NYUV2_ASPECT) > ASPECT_TOLERANCE * NYUV2_ASPECT:
            warnings.warn(
                f"{where}: none given for a {width}x{height} frame, which is not NYUv2's 4:3; "
                "NYUv2's colour camera scaled to its width is used and the 3D geometry is "
                "likely wrong: give this camera's intrinsics",
                RuntimeWarning,
                stacklevel=3,
            )
        return nyuv2_intrinsics(width)
    if isinstance(given, Intrinsics):
        calibration = Calibration(given, None, where)
    elif isinstance(given, Calibration):
        calibration = given
    elif isinstance(given, dict):
        calibration = calibration_from_mapping(given, where)
    elif isinstance(given, (np.ndarray, list, tuple)):
        calibration = calibration_from_matrix(given, where=where)
    else:
        raise FrameError(
            f"{where}: intrinsics are an Intrinsics, a Calibration, a dict with fx, fy, cx, cy, "
            f"a 3x3 camera matrix, or None; got {type(given).__name__}"
        )
    return calibration.for_frame(width, height)


def _is_number(value) -> bool:
    """Whether ``value`` is a real number (not a bool, not a string)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _size(data, where: str) -> tuple[int, int] | None:
    """``(width, height)`` of a mapping's ``width`` and ``height`` (both or neither)."""
    w, h = data.get("width"), data.get("height")
    if w is None and h is None:
        return None
    for name, v in (("width", w), ("height", h)):
        if isinstance(v, bool) or not isinstance(v, numbers.Integral) or not 0 < v <= 2**16:
            raise FrameError(
                f"{where}: field '{name}' must be the image's {name} in pixels (a positive "
                f"integer), got {v!r}"
            )
    return int(w), int(h)


def _from_open3d(data: dict, where: str) -> Calibration:
    """Open3D's ``PinholeCameraIntrinsic`` JSON: a column-major 3x3 ``intrinsic_matrix``."""
    m = data["intrinsic_matrix"]
    if not isinstance(m, list) or len(m) != 9 or not all(_is_number(v) for v in m):
        raise FrameError(f"{where}: field 'intrinsic_matrix' must list the 9 matrix numbers")
    k = np.asarray(m, dtype=np.float64).reshape(3, 3).T
    size = _size(data, where)
    if size is None:
        raise FrameError(f"{where}: an Open3D intrinsics file gives width and height")
    return calibration_from_matrix(k.tolist(), *size, where=where)


def _from_camera_info(data, where: str) -> Calibration:
    """A ROS ``CameraInfo`` (``K``/``k``, ``width``, ``height``) or a camera calibration file
    (``camera_matrix.data``, ``image_width``, ``image_height``)."""
    if not isinstance(data, dict):
        raise FrameError(f"{where}: a camera info file holds a mapping")
    k = data.get("K", data.get("k"))
    if k is None and isinstance(data.get("camera_matrix"), dict):
        k = data["camera_matrix"].get("data")
    if not isinstance(k, list) or len(k) != 9:
        raise FrameError(
            f"{where}: no camera matrix: expected 'K' (or 'k', or 'camera_matrix: data') "
            "listing 9 numbers, row by row"
        )
    size = {
        "width": data.get("width", data.get("image_width")),
        "height": data.get("height", data.get("image_height")),
    }
    if size["width"] is None or size["height"] is None:
        raise FrameError(f"{where}: a camera info file gives width and height")
    if not all(_is_number(v) for v in k):
        raise FrameError(f"{where}: the camera matrix must hold 9 numbers")
    return calibration_from_matrix(np.reshape(k, (3, 3)), size["width"], size["height"], where)
