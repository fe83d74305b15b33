"""Dataset readers: the NYUv2 folder layout, the official ``nyu_depth_v2_labeled.mat``, and a
plain folder of colour and depth images from any RGB-D camera."""

from __future__ import annotations

import csv
import io
import logging
from importlib import resources
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.config.parameters import is_finite_number
from rlseg_core.errors import DatasetError, FrameError
from rlseg_core.io.bounded import MAX_TEXT_BYTES, read_regular_bytes
from rlseg_core.io.camera import Calibration, read_camera_file
from rlseg_core.io.dataset import Dataset, FrameRecord, nyu_frame_id
from rlseg_core.io.frame import (
    DEPTH_SUFFIXES,
    NYUV2_INTRINSICS_640,
    RGBDFrame,
    read_depth,
    read_label,
    read_rgb,
    to_working_width,
)
from rlseg_core.plugin.spec import hookimpl

log = logging.getLogger(__name__)


def _read_text(path: Path, what: str) -> str:
    """The UTF-8 text of a dataset's ``what`` file (a regular file within the size limit)."""
    data = read_regular_bytes(path, what, DatasetError, MAX_TEXT_BYTES)
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise DatasetError(f"{path}: {what} is not UTF-8 text ({exc})") from None


def _read_classes(path: Path) -> list[str]:
    names = [line.strip() for line in _read_text(path, "class list").splitlines() if line.strip()]
    if not names:
        raise DatasetError(f"{path}: no class names")
    return names


def _check_registered(rgb_path: Path, rgb: np.ndarray, images: dict) -> None:
    """Refuse a depth or label image (``{kind: (path, array or None)}``) whose size is not the
    colour image's."""
    for kind, (path, image) in images.items():
        if image is not None and image.shape != rgb.shape[:2]:
            raise FrameError(
                f"{path}: {kind} is {image.shape[1]}x{image.shape[0]} but {rgb_path.name} is "
                f"{rgb.shape[1]}x{rgb.shape[0]}; register it to the colour image"
            )


def _camera_file(path: Path) -> tuple[Calibration, float]:
    """The colour camera's calibration and the depth scale (depth units per metre, default
    1000) of a camera folder's ``intrinsics.json`` or ``camera_info.yaml``, read once."""
    calibration, info = read_camera_file(path)
    scale = info.get("depth_scale", 1000)
    if not is_finite_number(scale) or scale <= 0:
        raise DatasetError(
            f"{path}: field 'depth_scale' must be a positive number of depth units per metre, "
            f"got {scale!r}"
        )
    return calibration, float(scale)


def _size_problems(paths: dict[str, Path]) -> list[str]:
    """What is wrong with the images of one frame (``{kind: path}``, ``"rgb"`` among them; a
    missing file is skipped): files that cannot be read, sizes that are not the colour image's.
    Only the files' headers are read."""
    from PIL import Image

    found, sizes = [], {}
    for kind, path in paths.items():
        if not path.is_file():
            continue
        try:
            if path.suffix.lower() == ".npy":
                shape = np.load(path, mmap_mode="r", allow_pickle=False).shape
                if len(shape) != 2:
                    found.append(f"{path}: {kind} must be an HxW array, got shape {shape}")
                    continue
                sizes[kind] = shape[::-1]
            else:
                with Image.open(path) as image:
                    sizes[kind] = image.size
        except (OSError, ValueError) as exc:
            found.append(f"{path}: not a readable image ({exc})")
    found += [
        f"{kind} is {w}x{h} but rgb is {sizes['rgb'][0]}x{sizes['rgb'][1]}"
        for kind, (w, h) in sizes.items()
        if "rgb" in sizes and kind != "rgb" and (w, h) != sizes["rgb"]
    ]
    return found


def _read_frame_table(path: Path, key: str, frame_id) -> list[FrameRecord]:
    """The frames listed in the CSV file ``path`` (columns ``key``, ``split``, optional
    ``scene``); ``frame_id(value)`` turns a ``key`` field into a frame id or raises
    ``ValueError`` with what it expected."""
    with io.StringIO(_read_text(path, "frame table"), newline="") as fh:
        reader = csv.DictReader(fh)
        missing = {key, "split"} - set(reader.fieldnames or ())
        if missing:
            raise DatasetError(
                f"{path}: missing column(s) {', '.join(sorted(missing))}; expected "
                f"{key},split,scene"
            )
        records = []
        for line, row in enumerate(reader, start=2):
            try:
                fid = frame_id(row[key])
            except (TypeError, ValueError) as exc:
                raise DatasetError(
                    f"{path}, line {line}: field '{key}' must be {exc}, got {row[key]!r}"
                ) from None
            split = (row.get("split") or "").strip() or None
            if split not in (None, "train", "test"):
                raise DatasetError(
                    f"{path}, line {line}: field 'split' must be train or test, got {split!r}"
                )
            records.append(FrameRecord(fid, split, (row.get("scene") or "").strip() or None))
    if not records:
        raise DatasetError(f"{path}: no frames listed")
    return records


def _nyu_index(value) -> str:
    """The frame id (``NNNN``) of a 1-based NYUv2 index."""
    try:
        return nyu_frame_id(value)
    except (TypeError, ValueError):
        raise ValueError("an integer") from None


class NYUFolder(Dataset):
    """The folder layout of NYUv2 at any resolution.

    ``rgb/NNNN.jpg``, ``depth/NNNN.png`` (uint16, ``depth_scale`` per metre, 0 = missing),
    ``label40/NNNN.png``, ``frames.csv`` (``index,split,scene``), ``intrinsics.json`` and
    ``classes40.txt``. Frames are read when accessed.
    """

    layout = "a folder with frames.csv, rgb/, depth/ and label40/"

    def __init__(self, path: str | Path):
        self.root = Path(path)
        self.source = str(self.root)
        calibration, self.depth_scale = _camera_file(self.root / "intrinsics.json")
        self.intrinsics = calibration.intrinsics
        classes = self.root / "classes40.txt"
        self.class_names = _read_classes(classes) if classes.is_file() else []
        self.records = _read_frame_table(self.root / "frames.csv", "index", _nyu_index)

    @classmethod
    def can_open(cls, path: Path) -> bool:
        return path.is_dir() and (path / "frames.csv").is_file()

    def _load(self, record: FrameRecord) -> RGBDFrame:
        fid = record.frame_id
        rgb_path = self.root / "rgb" / f"{fid}.jpg"
        rgb = read_rgb(rgb_path)
        depth_path = self.root / "depth" / f"{fid}.png"
        depth = read_depth(depth_path, self.depth_scale)
        label = self._load_label(record)
        _check_registered(
            rgb_path,
            rgb,
            {"depth": (depth_path, depth), "label": (self.root / "label40" / f"{fid}.png", label)},
        )
        return RGBDFrame(
            rgb, depth, self.intrinsics, label, record.scene, fid, source=str(rgb_path)
        )

    def problems(self, record: FrameRecord) -> list[str]:
        fid = record.frame_id
        paths = {
            "rgb": self.root / "rgb" / f"{fid}.jpg",
            "depth": self.root / "depth" / f"{fid}.png",
            "label": self.root / "label40" / f"{fid}.png",
        }
        found = [
            f"{kind} file {path} is missing"
            for kind, path in paths.items()
            if kind != "label" and not path.is_file()
        ]
        return found or _size_problems(paths)

    def _load_label(self, record: FrameRecord) -> np.ndarray | None:
        path = self.root / "label40" / f"{record.frame_id}.png"
        if not path.is_file():
            return None
        return read_label(path, len(self.class_names) or 255)


class NYUMat(Dataset):
    """The official ``nyu_depth_v2_labeled.mat`` (MATLAB v7.3, i.e. HDF5), read with h5py.

    Parameters
    ----------
    path : path-like
        The ``.mat`` file.
    class_mapping : path-like, optional
        Gupta et al.'s ``classMapping40.mat`` (field ``mapClass``: the 40-class id of each of
        the 894 NYU classes) or a text file of 894 integers. Without it frames carry no label.
    scale : float
        Resize factor (0.5 gives the 320x240 of the folder layout; labels and depth by nearest
        neighbour, rgb by area averaging).

    Notes
    -----
    MATLAB stores arrays column-major, so h5py sees ``images`` as (N, 3, W, H) and
    ``depths``/``labels`` as (N, W, H); frames are transposed back to (H, W[, 3]). The split
    is the standard one (795 train / 654 test, ``splits.mat``), shipped with rlseg.
    """

    layout = "the official nyu_depth_v2_labeled.mat (HDF5)"

    def __init__(
        self, path: str | Path, class_mapping: str | Path | None = None, scale: float = 1.0
    ):
        import h5py

        self.path = Path(path)
        self.source = str(self.path)
        self.scale = float(scale)
        try:
            self._file = h5py.File(self.path, "r")
        except OSError as exc:
            raise DatasetError(f"{self.path}: cannot open as MATLAB v7.3 (HDF5): {exc}") from None
        for key in ("images", "depths"):
            if key not in self._file:
                raise DatasetError(
                    f"{self.path}: missing field '{key}' (is this nyu_depth_v2_labeled.mat?)"
                )
        n = self._file["images"].shape[0]
        if self._file["depths"].shape[0] != n:
            raise DatasetError(
                f"{self.path}: 'images' has {n} frames but 'depths' has "
                f"{self._file['depths'].shape[0]}"
            )
        self.mapping = (
            self._read_mapping(Path(class_mapping)) if class_mapping is not None else None
        )
        if self.mapping is None and "labels" in self._file:
            log.warning("%s: no class_mapping given, frames are loaded without labels", self.path)
        classes = resources.files("rlseg_core").joinpath("sample_data/nyuv2/classes40.txt")
        self.class_names = [
            line.strip() for line in classes.read_text().splitlines() if line.strip()
        ]
        splits = self._standard_split() if n == 1449 else {}
        scenes = self._scene_types(n)
        self.records = [
            FrameRecord(nyu_frame_id(i + 1), splits.get(i + 1), scenes[i]) for i in range(n)
        ]
        self.intrinsics = NYUV2_INTRINSICS_640.scaled(self.scale)

    @classmethod
    def can_open(cls, path: Path) -> bool:
        if not (path.is_file() and path.suffix.lower() == ".mat"):
            return False
        import h5py

        return h5py.is_hdf5(path)

    def _read_mapping(self, path: Path) -> np.ndarray:
        if not path.is_file():
            raise DatasetError(f"{path}: class mapping file not found")
        if path.suffix.lower() == ".mat":
            from scipy.io import loadmat

            try:
                data = loadmat(path)
            except Exception as exc:  # noqa: BLE001 - scipy raises several types on bad files
                raise DatasetError(f"{path}: cannot read as a MATLAB file: {exc}") from None
            if "mapClass" not in data:
                raise DatasetError(
                    f"{path}: missing field 'mapClass' (expected Gupta's classMapping40.mat)"
                )
            values = np.asarray(data["mapClass"]).ravel()
        else:
            try:
                values = np.loadtxt(
                    io.StringIO(_read_text(path, "class mapping")), dtype=np.int64
                ).ravel()
            except ValueError as exc:
                raise DatasetError(
                    f"{path}: expected whitespace-separated integers: {exc}"
                ) from None
        if values.min() < 0 or values.max() > 40:
            raise DatasetError(
                f"{path}: mapped class ids must lie in 0..40, got {values.min()}..{values.max()}"
            )
        return np.concatenate([[0], values]).astype(np.uint8)  # NYU class 0 = unlabelled

    @staticmethod
    def _standard_split() -> dict[int, str]:
        text = resources.files("rlseg_core").joinpath("resources/nyuv2_split.csv").read_text()
        rows = csv.DictReader(text.splitlines())
        return {int(r["index"]): r["split"] for r in rows}

    def _scene_types(self, n: int) -> list[str | None]:
        if "sceneTypes" not in self._file:
            return [None] * n
        refs = self._file["sceneTypes"][()].ravel()
        if refs.size != n:
            raise DatasetError(f"{self.path}: 'sceneTypes' has {refs.size} entries for {n} frames")
        return ["".join(chr(c) for c in self._file[ref][()].ravel()) or None for ref in refs]

    def _resize(self, image: np.ndarray, nearest: bool) -> np.ndarray:
        if self.scale == 1.0:
            return image
        import cv2

        h, w = image.shape[:2]
        size = (int(round(w * self.scale)), int(round(h * self.scale)))
        return cv2.resize(
            image, size, interpolation=cv2.INTER_NEAREST if nearest else cv2.INTER_AREA
        )

    def _load(self, record: FrameRecord) -> RGBDFrame:
        i = int(record.frame_id) - 1
        rgb = np.ascontiguousarray(self._file["images"][i].transpose(2, 1, 0)).astype(np.uint8)
        depth = np.ascontiguousarray(self._file["depths"][i].T).astype(np.float32)
        depth[~(depth > 0)] = np.nan
        where = f"{self.path}[frame {record.frame_id}]"
        return RGBDFrame(
            self._resize(rgb, nearest=False),
            self._resize(depth, nearest=True),
            self.intrinsics,
            self._load_label(record),
            record.scene,
            record.frame_id,
            source=where,
        )

    def _load_label(self, record: FrameRecord) -> np.ndarray | None:
        if self.mapping is None or "labels" not in self._file:
            return None
        raw = np.ascontiguousarray(self._file["labels"][int(record.frame_id) - 1].T)
        if raw.max() >= self.mapping.size:
            raise FrameError(
                f"{self.path}[frame {record.frame_id}]: label {int(raw.max())} exceeds the "
                f"{self.mapping.size - 1} classes of the mapping"
            )
        return self._resize(self.mapping[raw], nearest=True)


def _frame_stem(value) -> str:
    """A frame id given as a colour image's file stem."""
    stem = (value or "").strip()
    if not stem:
        raise ValueError("the file stem of a colour image")
    return stem


class RGBDFolder(Dataset):
    """Colour and depth images from any RGB-D camera, optionally labelled.

    ``rgb/`` (or ``color/``) holds the colour images (``.jpg``/``.png``); ``depth/`` the depth
    registered to them, same file stem (16-bit ``.png``/``.tif`` or integer ``.npy`` in
    ``depth_scale`` units per metre, or float metres in ``.tif``/``.npy``); ``intrinsics.json``
    (rlseg's ``fx, fy, cx, cy`` or Open3D's form) or ``camera_info.yaml`` (a ROS
    ``CameraInfo``) the colour camera's intrinsics (:mod:`rlseg_core.io.camera`; those that
    record their image size are scaled to each frame) and optionally ``depth_scale`` (default
    1000, millimetres). Optionally, ``label/`` holds 8-bit label PNGs of
    the same stems (0 unlabelled, else the class id in the registry's label space) and
    ``splits.csv`` (columns ``frame,split,scene``: a colour image's stem, ``train`` or
    ``test``, a scene name or nothing) puts frames in splits, so that ``rlseg train`` learns
    from the train frames and ``rlseg evaluate`` scores the test frames. Frames are read at the
    models' working width (:data:`~rlseg_core.io.frame.WORKING_WIDTH`), intrinsics scaled with
    them, labels by nearest neighbour; colour images without a depth image are reported by
    ``rlseg data info``.
    """

    layout = "a folder with intrinsics.json (or camera_info.yaml), depth/ and rgb/ or color/"

    COLOUR = ("rgb", "color")
    CAMERA_FILES = ("intrinsics.json", "camera_info.yaml")

    def __init__(self, path: str | Path):
        self.root = Path(path)
        self.source = str(self.root)
        camera = next(p for p in (self.root / n for n in self.CAMERA_FILES) if p.is_file())
        self.calibration, self.depth_scale = _camera_file(camera)
        self.class_names = []
        self.colour_dir = next(self.root / d for d in self.COLOUR if (self.root / d).is_dir())
        images = sorted(
            p for p in self.colour_dir.iterdir() if p.suffix.lower() in (".jpg", ".jpeg", ".png")
        )
        if not images:
            raise DatasetError(f"{self.colour_dir}: no .jpg or .png colour images")
        self._colour = {p.stem: p for p in images}
        splits = self.root / "splits.csv"
        listed = {}
        if splits.is_file():
            listed = {r.frame_id: r for r in _read_frame_table(splits, "frame", _frame_stem)}
            unknown = sorted(set(listed) - set(self._colour))
            if unknown:
                raise DatasetError(
                    f"{splits}: frame(s) {', '.join(unknown[:5])} have no colour image in "
                    f"{self.colour_dir}"
                )
        self.records = [listed.get(p.stem, FrameRecord(p.stem, None, None)) for p in images]

    @classmethod
    def can_open(cls, path: Path) -> bool:
        return (
            path.is_dir()
            and any((path / n).is_file() for n in cls.CAMERA_FILES)
            and (path / "depth").is_dir()
            and any((path / d).is_dir() for d in cls.COLOUR)
            and not (path / "frames.csv").is_file()
        )

    def _depth_path(self, frame_id: str) -> Path | None:
        found = [self.root / "depth" / f"{frame_id}{s}" for s in DEPTH_SUFFIXES]
        return next((p for p in found if p.is_file()), None)

    def problems(self, record: FrameRecord) -> list[str]:
        fid = record.frame_id
        depth = self._depth_path(fid)
        if depth is None:
            kinds = ", ".join(DEPTH_SUFFIXES)
            return [f"no depth image depth/{fid} ({kinds}) for its colour image"]
        return _size_problems(
            {"rgb": self._colour[fid], "depth": depth, "label": self._label_path(fid)}
        )

    def _label_path(self, frame_id: str) -> Path:
        return self.root / "label" / f"{frame_id}.png"

    def _load_label(self, record: FrameRecord) -> np.ndarray | None:
        path = self._label_path(record.frame_id)
        return read_label(path, 255) if path.is_file() else None

    def input_rgb(self, i: int) -> np.ndarray:
        return read_rgb(self._colour[self.records[i].frame_id])

    def _load(self, record: FrameRecord) -> RGBDFrame:
        fid, rgb_path = record.frame_id, self._colour[record.frame_id]
        depth_path = self._depth_path(fid)
        if depth_path is None:
            raise FrameError(f"{rgb_path}: no depth image depth/{fid} beside it")
        rgb, depth = read_rgb(rgb_path), read_depth(depth_path, self.depth_scale)
        label = self._load_label(record)
        _check_registered(
            rgb_path, rgb, {"depth": (depth_path, depth), "label": (self._label_path(fid), label)}
        )
        camera = self.calibration.for_frame(depth.shape[1], depth.shape[0])
        rgb, small, intrinsics, _ = to_working_width(rgb, depth, camera)
        if label is not None and small.shape != label.shape:
            label = cv2.resize(label, small.shape[::-1], interpolation=cv2.INTER_NEAREST)
        return RGBDFrame(rgb, small, intrinsics, label, record.scene, fid, source=str(rgb_path))


@hookimpl
def rlseg_register_datasets(register):
    register("nyuv2-folder", NYUFolder)
    register("nyuv2-mat", NYUMat)
    register("rgbd-folder", RGBDFolder)
