"""On-disk cache of :class:`~rlseg_core.regions.features.FrameFeatures`, keyed by content and
config.

Layout: ``CACHE_DIR/<config_hash>/<content_hash>.npz`` plus ``config.json`` describing the
configuration. The key is the frame's :attr:`~rlseg_core.io.frame.RGBDFrame.content_hash` (rgb,
depth, labels, intrinsics), so other pixels under a known frame id never get its features and
a renamed file reuses them. Files are plain ``.npz`` arrays read with ``allow_pickle=False``
and written atomically.
"""

from __future__ import annotations

import warnings
from dataclasses import fields, replace
from pathlib import Path

import numpy as np

from rlseg_core.errors import CacheError
from rlseg_core.io.atomic import write_json, write_with
from rlseg_core.io.bounded import load_npz
from rlseg_core.io.dataset import Dataset
from rlseg_core.io.frame import RGBDFrame
from rlseg_core.io.shared_path import check_reachable
from rlseg_core.parallel import parallel_map
from rlseg_core.regions.features import FeatureExtractor, FrameFeatures

_META = ("frame_id", "config_hash", "scene", "content_key")
_ARRAYS = [f.name for f in fields(FrameFeatures) if f.name not in _META]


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

    def path(self, key: str) -> Path:
        """File of the entry with content key ``key`` (a frame's
        :attr:`~rlseg_core.io.frame.RGBDFrame.content_hash`)."""
        if not isinstance(key, str) or not key or any(c in key for c in "/\\\0"):
            shown = type(key).__name__ if not isinstance(key, str) else repr(key)
            raise CacheError(
                f"{self.folder}: a feature-cache key is a frame's content key, a plain file name "
                f"(RGBDFrame.content_hash), got {shown:.60}; FeatureCache.get(frame) reads or "
                "computes a frame's entry"
            )
        return self.folder / f"{key}.npz"

    def has(self, key: str) -> bool:
        return self.path(key).is_file()

    def get(self, frame: RGBDFrame) -> FrameFeatures:
        """Cached features of ``frame``, computed and stored when missing or unreadable."""
        key = frame.content_hash
        if self.has(key):
            try:
                return self.load(key, frame.frame_id, frame.scene)
            except CacheError as exc:
                _warn_recomputed(exc)
        features = self.extractor.extract(frame)
        self.save(features)
        return features

    def verified(self, key: str) -> bool:
        """Whether the entry ``key`` is cached and reads back whole; an unreadable one is
        warned of (it is recomputed)."""
        if not self.has(key):
            return False
        try:
            self.load(key, region_map=True)
        except CacheError as exc:
            _warn_recomputed(exc)
            return False
        return True

    def save(self, features: FrameFeatures) -> None:
        arrays = {k: getattr(features, k) for k in _ARRAYS if getattr(features, k) is not None}
        arrays["meta"] = np.array(
            [features.frame_id, features.config_hash, features.scene or "", features.content_key]
        )
        write_with(self.path(features.content_key), lambda tmp: np.savez_compressed(tmp, **arrays))

    def load(
        self,
        key: str,
        frame_id: str | None = None,
        scene: str | None = None,
        region_map: bool = True,
    ) -> FrameFeatures:
        """Read the entry of content key ``key`` (named ``frame_id`` with ``scene`` in the result,
        as the caller's dataset knows them); a corrupt or foreign file is an error naming it.
        Without ``region_map`` the pixel region map is not read (an empty array stands for it:
        training needs only the per-region arrays, and the maps are a third of a frame's size)."""
        path = self.path(key)
        wanted = [k for k in _ARRAYS if region_map or k != "regions"]
        if not path.exists():
            raise CacheError(f"{path}: not in the feature cache")
        try:
            data = load_npz(path, "feature-cache entry", CacheError, names=wanted + ["meta"])
        except CacheError as exc:
            raise _corrupt(path, str(exc).removeprefix(f"{path}: ")) from None
        if "meta" not in data or data["meta"].dtype.kind != "U":
            raise _corrupt(path, "no meta data")
        meta = [str(m) for m in data.pop("meta")]
        values = data
        if len(meta) != len(_META) or meta[3] != key:
            raise CacheError(
                f"{path}: feature-cache entry of another frame or an older format; delete it to "
                f"recompute"
            )
        if meta[1] != self.extractor.config_hash:
            raise CacheError(
                f"{path}: computed with feature config {meta[1]}, expected "
                f"{self.extractor.config_hash}"
            )
        if not region_map:
            values["regions"] = np.zeros((0, 0), np.int32)
        features = FrameFeatures(
            frame_id=meta[0],
            config_hash=meta[1],
            scene=meta[2] or None,
            content_key=meta[3],
            **values,
        )
        if frame_id is not None:
            features = replace(features, frame_id=frame_id, scene=scene)
        return features

    def keys(self, dataset: Dataset, jobs: int = 1, progress: bool = True) -> tuple[list[str], int]:
        """Content keys of every frame of ``dataset``, computing and storing missing entries;
        also returns how many were computed."""
        done = parallel_map(
            _ExtractInto(self, dataset),
            range(len(dataset)),
            jobs=jobs,
            desc="features",
            progress=progress,
        )
        return [key for key, _ in done], sum(computed for _, computed in done)

    def fill(self, dataset: Dataset, jobs: int = 1, progress: bool = True) -> int:
        """Compute the features of every frame of ``dataset`` not yet cached; returns how many."""
        return self.keys(dataset, jobs=jobs, progress=progress)[1]

    def load_all(
        self, dataset: Dataset, jobs: int = 1, progress: bool = True, region_maps: bool = True
    ) -> list[FrameFeatures]:
        """Features of every frame of ``dataset`` (computing missing ones first), with or without
        their pixel region maps (see :meth:`load`)."""
        keys, _ = self.keys(dataset, jobs=jobs, progress=progress)
        return [
            self.load(key, r.frame_id, r.scene, region_maps)
            for key, r in zip(keys, dataset.records, strict=True)
        ]


def _corrupt(path: Path, reason: str) -> CacheError:
    """The error of an unreadable cache entry (``reason`` says why)."""
    error = CacheError(f"{path}: corrupt feature-cache entry ({reason}); delete it to recompute")
    error.reason = f"{path}: corrupt feature-cache entry ({reason})"
    return error


def _warn_recomputed(exc: CacheError) -> None:
    """Warn that an unreadable entry is computed anew."""
    warnings.warn(f"{getattr(exc, 'reason', exc)}; recomputed", RuntimeWarning, stacklevel=3)


class _ExtractInto:
    """Picklable job: make sure frame ``i`` of a dataset is cached; returns its key and whether
    it was computed."""

    def __init__(self, cache: FeatureCache, dataset: Dataset):
        self.cache, self.dataset = cache, dataset

    def __call__(self, i: int) -> tuple[str, bool]:
        check_reachable(self.cache.folder, "feature cache", writable=True)
        frame = self.dataset[i]
        key = frame.content_hash
        if self.cache.verified(key):
            return key, False
        self.cache.save(self.cache.extractor.extract(frame))
        return key, True
