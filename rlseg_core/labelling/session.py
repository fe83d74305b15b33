"""A labelling session: a camera folder's frames, their variegated superpixels, and label maps
edited region by region.

The browser page (:mod:`.server`) shows each frame at the models' working width with its
superpixels; a click marks a whole region as a class. Saving writes the frame's ``label/``
PNG at the colour image's own size, atomically: the pixels of every edited region (its
superpixel, scaled up by nearest neighbour) take the region's new class, and every other
pixel keeps the label it had. Which frames were saved for which class is kept in
``label/.labelled.json``, so a session resumes at the first frame not yet saved.
"""

from __future__ import annotations

from functools import cached_property
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.config.registry import Registry
from rlseg_core.errors import DatasetError, ParameterError
from rlseg_core.io.atomic import read_json, write_json, write_with
from rlseg_core.io.dataset import open_dataset
from rlseg_core.io.frame import read_label
from rlseg_core.io.label_images import class_id_png
from rlseg_core.palette import label_palette
from rlseg_core.pipeline.features import frame_superpixels
from rlseg_core.segmenter.label_space import registry_with_label_space, with_classes

#: The file in ``label/`` listing the frames saved for each class.
PROGRESS_FILE = ".labelled.json"


class LabelSession:
    """Label ``folder``'s frames (a camera folder, see the ``rgbd-folder`` reader) with
    ``class_name`` first; a class the folder's label space lacks is added to it.

    Parameters
    ----------
    folder : path
        A camera folder: ``rgb/`` (or ``color/``), ``depth/``, its intrinsics file.
    class_name : str
        The class to label; the page can switch to any other class of the label space.
    registry : Registry
    """

    def __init__(self, folder: str | Path, class_name: str, registry: Registry):
        self.folder = Path(folder)
        if not class_name or not class_name.strip():
            raise ParameterError("--class: name the class to label (e.g. --class mug)")
        registry = registry_with_label_space(registry, self.folder)
        self.dataset = open_dataset(self.folder, registry.host)
        if not hasattr(self.dataset, "colour_dir"):
            raise DatasetError(
                f"{self.folder}: not a camera folder (rgb/ or color/, depth/ and intrinsics.json "
                "or camera_info.yaml); the labeller writes label/ PNGs beside its colour images"
            )
        self.registry, ids, self.added = with_classes(self.folder, registry, [class_name])
        self.class_name, self.class_id = class_name, ids[class_name]
        self._views: dict[str, tuple[np.ndarray, np.ndarray]] = {}

    # -- what the page shows ---------------------------------------------------------------
    @property
    def frame_ids(self) -> list[str]:
        return self.dataset.ids

    def state(self) -> dict:
        """The session as the page needs it: frames, classes with their colours, progress."""
        done = self.labelled()
        palette = label_palette(len(self.registry.class_names))
        first_open = next((i for i, f in enumerate(self.frame_ids) if f not in done), 0)
        return {
            "folder": str(self.folder),
            "frames": self.frame_ids,
            "labelled": sorted(done),
            "start": first_open,
            "class": {"name": self.class_name, "id": self.class_id},
            "classes": [
                {"name": n, "id": i + 1, "rgb": [int(v) for v in palette[i + 1]]}
                for i, n in enumerate(self.registry.class_names)
            ],
        }

    def regions(self, frame_id: str) -> np.ndarray:
        """``(H, W)`` superpixel ids of a frame at the working width."""
        return self._view(frame_id)[1]

    def rgb_png(self, frame_id: str) -> bytes:
        """The frame's colour image at the working width, PNG."""
        rgb = self._view(frame_id)[0]
        return cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))[1].tobytes()

    def regions_png(self, frame_id: str) -> bytes:
        """The superpixel ids as a lossless RGB PNG (id = R + 256 G + 65536 B)."""
        ids = self.regions(frame_id).astype(np.uint32)
        rgb = np.stack([ids & 255, (ids >> 8) & 255, (ids >> 16) & 255], axis=-1).astype(np.uint8)
        return cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))[1].tobytes()

    def label_png(self, frame_id: str) -> bytes:
        """The frame's current label map at the working width (class ids, 0 unlabelled)."""
        return class_id_png(self._working_label(frame_id))

    # -- saving ----------------------------------------------------------------------------
    def save(self, frame_id: str, edits: dict) -> int:
        """Give each edited region its class (``{region id: class id}``, 0 clears it) in the
        frame's label PNG and record the frame as labelled for the session's class; returns
        the pixels changed."""
        if frame_id not in self.frame_ids:
            raise ParameterError(f"unknown frame '{frame_id}'")
        regions = self.regions(frame_id)
        n_regions, n_classes = int(regions.max()) + 1, len(self.registry.class_names)
        if not isinstance(edits, dict):
            raise ParameterError("edits must map region ids to class ids")
        parsed = {}
        for region, cid in edits.items():
            if not str(region).isdigit() or int(region) >= n_regions:
                raise ParameterError(f"frame '{frame_id}': no region {region!r:.20}")
            if isinstance(cid, bool) or not isinstance(cid, int) or not 0 <= cid <= n_classes:
                raise ParameterError(f"region {region}: class id 0..{n_classes} expected")
            parsed[int(region)] = cid
        label = self._full_label(frame_id)
        full_regions = cv2.resize(
            regions, label.shape[::-1], interpolation=cv2.INTER_NEAREST
        )  # each pixel of the colour image in the region its working-width pixel is in
        lookup = np.full(n_regions, -1, np.int64)
        for region, cid in parsed.items():
            lookup[region] = cid
        new = lookup[full_regions]
        edited = new >= 0
        changed = int(np.count_nonzero(label[edited] != new[edited]))
        label[edited] = new[edited]
        path = self._label_path(frame_id)
        path.parent.mkdir(exist_ok=True)
        png = class_id_png(label)
        write_with(path, lambda tmp: tmp.write_bytes(png))
        done = self._progress()
        done[self.class_name] = sorted(set(done.get(self.class_name, [])) | {frame_id})
        write_json(path.parent / PROGRESS_FILE, done)
        return changed

    def labelled(self) -> set[str]:
        """The frames saved for the session's class."""
        return set(self._progress().get(self.class_name, []))

    # -- files -----------------------------------------------------------------------------
    def _view(self, frame_id: str) -> tuple[np.ndarray, np.ndarray]:
        """The frame's colour image and superpixel ids at the working width, read and computed
        once per frame (the page asks for both)."""
        if frame_id not in self._views:
            if frame_id not in self.frame_ids:
                raise ParameterError(f"unknown frame '{frame_id}'")
            frame = self.dataset.frame(frame_id)
            sp = frame_superpixels(self.registry, frame)
            self._views[frame_id] = (frame.rgb, sp.labels.astype(np.int32))
        return self._views[frame_id]

    def _label_path(self, frame_id: str) -> Path:
        return self.folder / "label" / f"{frame_id}.png"

    @cached_property
    def _colour_paths(self) -> dict[str, Path]:
        return {p.stem: p for p in self.dataset.colour_dir.iterdir()}

    def _full_label(self, frame_id: str) -> np.ndarray:
        """The label map at the colour image's size: the stored one, or all unlabelled."""
        path = self._label_path(frame_id)
        if path.is_file():
            return read_label(path, 255)
        from PIL import Image

        with Image.open(self._colour_paths[frame_id]) as im:
            width, height = im.size
        return np.zeros((height, width), np.uint8)

    def _working_label(self, frame_id: str) -> np.ndarray:
        shape = self.regions(frame_id).shape
        label = self._full_label(frame_id)
        return cv2.resize(label, shape[::-1], interpolation=cv2.INTER_NEAREST)

    def _progress(self) -> dict:
        path = self.folder / "label" / PROGRESS_FILE
        if not path.is_file():
            return {}
        data = read_json(path, "labelling progress file", DatasetError)
        valid = isinstance(data, dict) and all(
            isinstance(v, list) and all(isinstance(f, str) for f in v) for v in data.values()
        )
        if not valid:
            raise DatasetError(f"{path}: expected {{class name: [frame ids]}}")
        return data
