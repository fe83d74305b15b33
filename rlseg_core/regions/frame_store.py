"""Training frames packed into memory-mapped arrays that every training job shares.

Training sends the training frames to every category job. As a list of
:class:`~rlseg_core.regions.features.FrameFeatures` they would be copied into each worker
(hundreds of MB each on NYUv2). A :class:`FrameStore` instead writes them once, into the
feature cache's folder, as one ``.npy`` file per array (the frames' rows stacked) plus an
index; what a job receives is the folder's path, and each worker maps the files read-only, so
the operating system shares their pages between the workers of a machine. On a cluster the
cache must lie on a path every worker can read; a worker that cannot read it says so.

Rows that several categories compute alike from each frame (the unary's input rows: the
features and their context) can be stored too, computed once here instead of once per category
job; the frames carry them as :attr:`StoredFrame.design_rows`.
"""

from __future__ import annotations

import json
import mmap
import os
import shutil
import socket
import tempfile
from collections.abc import Callable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rlseg_core.errors import CacheError
from rlseg_core.io.shared_path import check_reachable
from rlseg_core.regions.features import FrameFeatures

#: Arrays with one row per region, and with one row per region-graph edge.
REGION_ARRAYS = ("kinds", "X", "pixel_count", "lab_mean", "xyz_mean", "label_hist")
EDGE_ARRAYS = ("edges", "boundary")
_INDEX = "index.json"


@dataclass
class StoredFrame(FrameFeatures):
    """The features of a frame of a :class:`FrameStore`, with the stored rows computed from them.

    Attributes
    ----------
    design_rows : {str: (R, D) float32}
        Read-only rows by the name their computation gives them (e.g.
        :func:`~rlseg_core.regions.context.design_key`).
    """

    design_rows: Mapping[str, np.ndarray] = field(default_factory=dict)


class FrameStore(Sequence):
    """A read-only sequence of labelled training frames (without their pixel region maps),
    backed by memory-mapped files.

    Parameters
    ----------
    folder : path-like
        A folder written by :meth:`temporary`.
    """

    def __init__(self, folder: str | Path):
        self.folder = check_reachable(folder, "training-frame store (in the feature cache)")
        try:
            index = json.loads((self.folder / _INDEX).read_text())
            self._meta = index["frames"]
            self._region_offsets = np.asarray(index["region_offsets"], np.int64)
            self._edge_offsets = np.asarray(index["edge_offsets"], np.int64)
            self._design_keys = [str(k) for k in index["design_rows"]]
        except (OSError, ValueError, KeyError, TypeError) as exc:
            raise CacheError(
                f"{self.folder}: unreadable training-frame store index ({type(exc).__name__}: "
                f"{exc})"
            ) from None
        self._arrays: dict[str, np.ndarray] = {}

    @classmethod
    @contextmanager
    def temporary(
        cls,
        frames: Sequence[FrameFeatures],
        parent: str | Path,
        design_rows: Mapping[str, Callable[[FrameFeatures], np.ndarray]] | None = None,
        progress: bool = False,
    ) -> Iterator[FrameStore]:
        """Store labelled ``frames`` in a new folder under ``parent`` for the duration of the
        ``with`` block (removed afterwards).

        ``design_rows`` maps names to functions giving a frame's ``(R, D)`` rows: each is
        computed once per frame (with a progress bar, with ``progress``) and stored as float32.
        """
        if not frames or any(f.label_hist is None for f in frames):
            raise CacheError("a training-frame store needs labelled frames")
        remove_abandoned(parent)
        folder = Path(tempfile.mkdtemp(prefix=_own_prefix(), dir=parent))
        try:
            for name in REGION_ARRAYS + EDGE_ARRAYS:
                np.save(folder / f"{name}.npy", np.concatenate([getattr(f, name) for f in frames]))
            np.save(folder / "up.npy", np.stack([f.up for f in frames]))
            offsets = np.cumsum([0] + [f.n_regions for f in frames])
            for key, rows_of in (design_rows or {}).items():
                _store_rows(folder, key, frames, offsets, rows_of, progress)
            index = {
                "frames": [[f.frame_id, f.config_hash, f.scene, f.content_key] for f in frames],
                "region_offsets": offsets.tolist(),
                "edge_offsets": np.cumsum([0] + [len(f.edges) for f in frames]).tolist(),
                "design_rows": sorted(design_rows or {}),
            }
            (folder / _INDEX).write_text(json.dumps(index))
            yield cls(folder)
        finally:
            shutil.rmtree(folder, ignore_errors=True)

    def _array(self, name: str) -> np.ndarray:
        if name not in self._arrays:
            path = self.folder / f"{name}.npy"
            try:
                self._arrays[name] = np.load(path, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError) as exc:
                raise CacheError(f"{path}: unreadable training-frame store array ({exc})") from None
        return self._arrays[name]

    def __len__(self) -> int:
        return len(self._meta)

    def __getitem__(self, i):
        if isinstance(i, slice):
            return [self[k] for k in range(*i.indices(len(self)))]
        frame_id, config_hash, scene, content_key = self._meta[i]
        r0, r1 = self._region_offsets[i], self._region_offsets[i + 1]
        e0, e1 = self._edge_offsets[i], self._edge_offsets[i + 1]
        rows = {n: self._array(n)[r0:r1] for n in REGION_ARRAYS}
        links = {n: self._array(n)[e0:e1] for n in EDGE_ARRAYS}
        return StoredFrame(
            design_rows={k: self._array(f"rows-{k}")[r0:r1] for k in self._design_keys},
            frame_id=frame_id,
            config_hash=config_hash,
            scene=scene,
            content_key=content_key,
            regions=np.zeros((0, 0), np.int32),
            up=np.asarray(self._array("up")[i]),
            **rows,
            **links,
        )

    def __getstate__(self) -> dict:
        """What a job receives: the folder, never the arrays."""
        return {"folder": str(self.folder)}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["folder"])


_PREFIX = ".train-frames-"


def _own_prefix() -> str:
    """The name prefix of this process's stores: the host and process that write it."""
    return f"{_PREFIX}{socket.gethostname()}-{os.getpid()}-"


def remove_abandoned(parent: str | Path) -> list[Path]:
    """Remove the stores under ``parent`` left by processes of this host that are no longer
    running (a killed training run); returns the folders removed. Stores of running processes
    and of other hosts sharing the cache are left alone."""
    host = socket.gethostname()
    removed = []
    for folder in Path(parent).glob(f"{_PREFIX}{host}-*-*"):
        pid = folder.name.removeprefix(f"{_PREFIX}{host}-").split("-", 1)[0]
        if pid.isdigit() and not _running(int(pid)):
            shutil.rmtree(folder, ignore_errors=True)
            removed.append(folder)
    return removed


def _running(pid: int) -> bool:
    """Whether process ``pid`` runs on this host."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def _store_rows(folder: Path, key: str, frames, offsets: np.ndarray, rows_of, progress) -> None:
    """Write the rows ``key``, ``rows_of(frame)`` of every frame, stacked, as one float32
    ``.npy`` file in ``folder``, frame by frame (never held whole, nor mapped: the writing
    process keeps none of it resident)."""
    from tqdm.auto import tqdm  # imported when first needed, as in rlseg_core.parallel

    width = None
    with open(folder / f"rows-{key}.npy", "wb") as out:
        for f, r0, r1 in tqdm(
            zip(frames, offsets[:-1], offsets[1:], strict=True),
            total=len(frames),
            desc="shared rows",
            disable=not progress,
        ):
            rows = np.asarray(rows_of(f))
            if width is None and rows.ndim == 2:
                width = rows.shape[1]
                header = {
                    "descr": "<f4",
                    "fortran_order": False,
                    "shape": (int(offsets[-1]), width),
                }
                np.lib.format.write_array_header_1_0(out, header)
            if rows.shape != (r1 - r0, width):
                columns = "D" if width is None else width
                raise CacheError(
                    f"rows '{key}' of frame {f.frame_id}: shape {rows.shape}, expected "
                    f"({r1 - r0}, {columns}): one row per region, as many columns in every frame"
                )
            out.write(np.ascontiguousarray(rows, "<f4").tobytes())


def release_pages(frames: Sequence[FrameFeatures]) -> int:
    """Let the operating system drop the resident pages of the memory-mapped arrays behind
    ``frames`` (a :class:`FrameStore`'s): they stay in the page cache and are read back on the
    next access. A job calls this once it has copied the rows it needs, so that its resident set
    holds its own arrays, not the whole store. Frames held in memory are left alone. Returns the
    number of mappings released (0 where the platform cannot)."""
    if not hasattr(mmap, "MADV_DONTNEED"):
        return 0
    maps = {}
    for f in frames:
        arrays = [getattr(f, name) for name in REGION_ARRAYS + EDGE_ARRAYS]
        for base in arrays + list(getattr(f, "design_rows", {}).values()):
            while isinstance(base, np.ndarray):
                base = base.base
            if isinstance(base, mmap.mmap):
                maps[id(base)] = base
    for m in maps.values():
        m.madvise(mmap.MADV_DONTNEED)
    return len(maps)
