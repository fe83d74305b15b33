"""Datasets: lazily loaded sequences of :class:`~rlseg_core.io.frame.RGBDFrame` with split and
scene."""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from rlseg_core.errors import DatasetError, MissingDatasetError, RlsegError
from rlseg_core.io.frame import RGBDFrame


def sample_dataset_path() -> Path:
    """The NYUv2 sample bundled with rlseg (40 real frames)."""
    return Path(str(resources.files("rlseg_core").joinpath("sample_data/nyuv2")))


def nyu_frame_id(index: int) -> str:
    """The frame id (``NNNN``) of NYUv2's 1-based frame ``index``."""
    return f"{int(index):04d}"


@dataclass(frozen=True)
class FrameRecord:
    """Index entry of one frame: its id, split (``train``/``test``/None) and scene (or None)."""

    frame_id: str
    split: str | None
    scene: str | None


class Dataset:
    """Base class of dataset readers (registered by plugins through ``rlseg_register_datasets``).

    Subclasses set ``self.records`` (a list of :class:`FrameRecord`), ``self.class_names`` and
    ``self.source``, and implement :meth:`can_open` and :meth:`_load`; ``layout`` says in a few
    words what :meth:`can_open` looks for, for the error of a path no reader opens.
    """

    layout: str = ""
    records: list[FrameRecord]
    class_names: list[str]
    source: str

    @classmethod
    def can_open(cls, path: Path) -> bool:
        """Whether ``path`` looks like this dataset's layout."""
        raise NotImplementedError

    def _load(self, record: FrameRecord) -> RGBDFrame:
        raise NotImplementedError

    def _load_label(self, record: FrameRecord) -> np.ndarray | None:
        """The label map of ``record`` alone; readers that can skip rgb and depth override this."""
        return self._load(record).label

    def label_of(self, record: FrameRecord) -> np.ndarray | None:
        """The label map of ``record``'s frame (None: the frame is unlabelled), read without its
        colour and depth where the reader can."""
        return self._load_label(record)

    def problems(self, record: FrameRecord) -> list[str]:
        """What is wrong with ``record``'s files without decoding them (missing, mis-sized); readers
        with files per frame override this."""
        return []

    def __len__(self) -> int:
        return len(self.records)

    def __getitem__(self, i: int) -> RGBDFrame:
        return self._load(self.records[i])

    def __iter__(self) -> Iterator[RGBDFrame]:
        for record in self.records:
            yield self._load(record)

    @property
    def ids(self) -> list[str]:
        """Frame ids, in order."""
        return [r.frame_id for r in self.records]

    def input_rgb(self, i: int) -> np.ndarray:
        """The colour image of frame ``i`` at the size it was read at (a reader that resizes
        frames to the working width returns the original here)."""
        return self[i].rgb

    def frame(self, frame_id: str) -> RGBDFrame:
        """Load the frame with id ``frame_id``."""
        for record in self.records:
            if record.frame_id == frame_id:
                return self._load(record)
        raise DatasetError(f"{self.source}: no frame with id '{frame_id}'")

    def mirrored(self) -> Dataset:
        """A view of the same frames flipped left-right (:meth:`RGBDFrame.mirrored`)."""
        return MirroredDataset(self)

    def subset(
        self,
        split: str | None = None,
        scenes: Sequence[str] | str | None = None,
        ids: Sequence[str] | None = None,
    ) -> Dataset:
        """A view restricted to a split (``train``, ``test`` or ``all``/None), scenes and/or ids."""
        if split not in (None, "all", "train", "test"):
            raise DatasetError(f"unknown split '{split}'; expected train, test or all")
        records = self.records
        if split not in (None, "all"):
            records = [r for r in records if r.split == split]
        if scenes is not None:
            wanted = {scenes} if isinstance(scenes, str) else set(scenes)
            records = [r for r in records if r.scene in wanted]
        if ids is not None:
            wanted_ids = set(ids)
            records = [r for r in records if r.frame_id in wanted_ids]
        view = copy.copy(self)
        view.records = records
        return view

    def info(self, class_names: Sequence[str] | None = None) -> dict:
        """Frame counts per split and scene, and labelled pixel counts per class: the classes
        the dataset names, else ``class_names`` (a registry's label space); a label beyond
        them counts as ``class k``."""
        names = list(self.class_names or class_names or ())
        per_split: dict[str, int] = {}
        per_scene: dict[str, int] = {}
        for r in self.records:
            per_split[r.split or "none"] = per_split.get(r.split or "none", 0) + 1
            if r.scene:
                per_scene[r.scene] = per_scene.get(r.scene, 0) + 1
        pixels = np.zeros(len(names) + 1, dtype=np.int64)
        labelled, problems = 0, []
        for record in self.records:
            found = self.problems(record)
            problems += [f"frame {record.frame_id}: {p}" for p in found]
            if found:
                continue
            try:
                label = self._load_label(record)
            except RlsegError as exc:
                problems.append(f"frame {record.frame_id}: {exc}")
                continue
            if label is not None:
                counts = np.bincount(label.ravel(), minlength=pixels.size)
                pixels = np.pad(pixels, (0, counts.size - pixels.size)) + counts
                labelled += 1
        return {
            "source": self.source,
            "frames": len(self.records),
            "labelled_frames": labelled,
            "splits": dict(sorted(per_split.items())),
            "scenes": dict(sorted(per_scene.items(), key=lambda kv: (-kv[1], kv[0]))),
            "class_pixels": {
                "unlabelled": int(pixels[0]),
                **{
                    names[k - 1] if k <= len(names) else f"class {k}": int(pixels[k])
                    for k in range(1, pixels.size)
                    if k <= len(names) or pixels[k]
                },
            },
            "problems": problems,
        }


class MirroredDataset(Dataset):
    """The frames of ``base`` flipped left-right, under the same records."""

    layout = "the left-right mirror of another dataset"

    def __init__(self, base: Dataset):
        self.base, self.records = base, base.records
        self.class_names, self.source = base.class_names, f"{base.source} (mirrored)"

    def _load(self, record: FrameRecord) -> RGBDFrame:
        return self.base._load(record).mirrored()

    def problems(self, record: FrameRecord) -> list[str]:
        return self.base.problems(record)


def open_dataset(path: str | Path, host, **options) -> Dataset:
    """Open ``path`` with the first registered dataset reader that recognises it.

    Parameters
    ----------
    path : path-like
        A dataset folder or file.
    host : rlseg_core.plugin.manager.PluginHost
        Loaded plugins (provides the dataset readers).
    **options
        Passed to the reader (e.g. ``class_mapping`` for the official ``.mat``).
    """
    path = Path(path)
    if not path.exists():
        raise MissingDatasetError(f"{path}: no such file or folder")
    for provided in host.tables["datasets"].values():
        if provided.obj.can_open(path):
            return provided.obj(path, **options)
    readers = sorted(host.tables["datasets"].items())
    known = "; ".join(f"{name}: {p.obj.layout}" if p.obj.layout else name for name, p in readers)
    raise DatasetError(
        f"{path}: not a dataset layout any installed reader recognises (readers: {known or 'none'})"
    )


def shown_path(path: str) -> str:
    """``path`` as a report shows it: relative to the working folder when inside it, the bundled
    sample by name, otherwise as given."""
    p = Path(path)
    if p.resolve() == sample_dataset_path().resolve():
        return "<bundled NYUv2 sample>"
    try:
        return str(p.resolve().relative_to(Path.cwd().resolve()))
    except ValueError:
        return str(path)
