"""On-disk cache of :class:`~rlseg_core.features.FrameFeatures`, keyed by frame id and config hash.

Layout: ``CACHE_DIR/<config_hash>/<frame_id>.npz`` plus ``config.json`` describing the
configuration. Files are plain ``.npz`` arrays read with ``allow_pickle=False`` and written
atomically.
"""

from __future__ import annotations

import zipfile
from dataclasses import fields
from pathlib import Path

import numpy as np

from .atomic import write_json, write_with
from .dataset import Dataset
from .errors import RlsegError
from .features import FeatureExtractor, FrameFeatures
from .frame import RGBDFrame
from .parallel import parallel_map

_ARRAYS = [f.name for f in fields(FrameFeatures) if f.name not in ("frame_id", "config_hash", "scene")]


class FeatureCache:
    """Features of frames computed once and reused by every category.

    Parameters
    ----------
    root : path-like
        Cache folder.
    extractor : FeatureExtractor
        Computes missing entries; its :attr:`~FeatureExtractor.config_hash` names the subfolder.
    """

    def __init__(self, root: str | Path, extractor: FeatureExtractor):
        self.extractor = extractor
        self.folder = Path(root) / extractor.config_hash
        self.folder.mkdir(parents=True, exist_ok=True)
        config_file = self.folder / "config.json"
        if not config_file.exists():
            write_json(config_file, extractor.config)

    def path(self, frame_id: str) -> Path:
        return self.folder / f"{frame_id}.npz"

    def has(self, frame_id: str) -> bool:
        return self.path(frame_id).is_file()

    def get(self, frame: RGBDFrame) -> FrameFeatures:
        """Cached features of ``frame``, computed and stored when missing."""
        if self.has(frame.frame_id):
            return self.load(frame.frame_id)
        features = self.extractor.extract(frame)
        self.save(features)
        return features

    def save(self, features: FrameFeatures) -> None:
        arrays = {k: getattr(features, k) for k in _ARRAYS if getattr(features, k) is not None}
        arrays["meta"] = np.array([features.frame_id, features.config_hash, features.scene or ""])
        write_with(self.path(features.frame_id), lambda tmp: np.savez_compressed(tmp, **arrays))

    def load(self, frame_id: str) -> FrameFeatures:
        """Read a cached entry; a corrupt or foreign file is an error naming it."""
        path = self.path(frame_id)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = [str(m) for m in data["meta"]]
                values = {k: data[k] for k in _ARRAYS if k in data.files}
        except FileNotFoundError:
            raise RlsegError(f"{path}: not in the feature cache") from None
        except (ValueError, KeyError, OSError, zipfile.BadZipFile) as exc:
            raise RlsegError(f"{path}: corrupt feature-cache entry ({exc}); delete it to recompute") from None
        if meta[1] != self.extractor.config_hash:
            raise RlsegError(f"{path}: computed with feature config {meta[1]}, expected {self.extractor.config_hash}")
        return FrameFeatures(frame_id=meta[0], config_hash=meta[1], scene=meta[2] or None, **values)

    def fill(self, dataset: Dataset, jobs: int = 1, progress: bool = True) -> int:
        """Compute the features of every frame of ``dataset`` not yet cached; returns how many."""
        todo = [i for i, fid in enumerate(dataset.ids) if not self.has(fid)]
        parallel_map(_ExtractInto(self, dataset), todo, jobs=jobs, desc="features", progress=progress)
        return len(todo)

    def load_all(self, dataset: Dataset, jobs: int = 1, progress: bool = True) -> list[FrameFeatures]:
        """Features of every frame of ``dataset`` (computing missing ones first)."""
        self.fill(dataset, jobs=jobs, progress=progress)
        return [self.load(fid) for fid in dataset.ids]


class _ExtractInto:
    """Picklable job: extract frame ``i`` of a dataset into the cache."""

    def __init__(self, cache: FeatureCache, dataset: Dataset):
        self.cache, self.dataset = cache, dataset

    def __call__(self, i: int) -> str:
        frame = self.dataset[i]
        self.cache.save(self.cache.extractor.extract(frame))
        return frame.frame_id
