"""Per-region features of a frame: the region context, the extractor and its schema hash."""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from rlseg_core.errors import ParameterError, RlsegError
from rlseg_core.geometry.gravity import Geometry, compute_geometry
from rlseg_core.io.frame import RGBDFrame
from rlseg_core.regions.colour import to_hsv, to_lab
from rlseg_core.regions.precision import quantised
from rlseg_core.regions.reductions import neighbour_mean, summing_matrix
from rlseg_core.regions.superpixels import Superpixels

#: Bump when the meaning of stored features changes without a config change.
FEATURE_FORMAT_VERSION = 2


class RegionContext:
    """A frame with its geometry and superpixels, and vectorised per-region reductions.

    Feature blocks read what they need from here; shared images (Lab, HSV) are computed once.
    """

    def __init__(self, frame: RGBDFrame, geometry: Geometry, superpixels: Superpixels):
        self.frame, self.geometry, self.superpixels = frame, geometry, superpixels
        self.labels = superpixels.labels.ravel()
        self.n = superpixels.n_regions
        self._grids: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._summing: dict[tuple[int, bool], tuple] = {}

    @property
    def count(self) -> np.ndarray:
        """Pixels per region."""
        return self._summing_matrix(1, False)[1]

    @cached_property
    def lab(self) -> np.ndarray:
        return to_lab(self.frame.rgb)

    @cached_property
    def hsv(self) -> np.ndarray:
        return to_hsv(self.frame.rgb)

    @cached_property
    def valid(self) -> np.ndarray:
        """Flat mask of pixels with geometry."""
        return self.geometry.valid.ravel()

    @property
    def valid_count(self) -> np.ndarray:
        """Pixels with geometry per region."""
        return self._summing_matrix(1, True)[1]

    def _grid(self, stride: int) -> tuple[np.ndarray, np.ndarray]:
        """Region labels and validity on every ``stride``-th pixel (both flat)."""
        if stride == 1:
            return self.labels, self.valid
        if stride not in self._grids:
            labels = self.superpixels.labels[::stride, ::stride].ravel()
            self._grids[stride] = (labels, self.geometry.valid[::stride, ::stride].ravel())
        return self._grids[stride]

    def _sample(self, values: np.ndarray, stride: int) -> np.ndarray:
        """``values`` on the ``stride`` grid; accepts full-resolution or already sampled images."""
        h, w = self.superpixels.labels.shape
        if values.shape[:2] == (h, w):
            return values[::stride, ::stride]
        if values.shape[:2] == (-(-h // stride), -(-w // stride)):
            return values
        raise RlsegError(
            f"image of shape {values.shape[:2]} fits neither the frame {h}x{w} nor its "
            f"stride-{stride} grid"
        )

    def mean(self, values: np.ndarray, valid_only: bool = False, stride: int = 1) -> np.ndarray:
        """Per-region mean of an (H, W) or (H, W, C) image; ``(R,)`` or ``(R, C)``.

        With ``valid_only`` only pixels with geometry count (regions without any give 0);
        ``stride`` samples every ``stride``-th row and column (``values`` may be given sampled
        already); regions the sample misses give 0.
        """
        summing, count = self._summing_matrix(stride, valid_only)
        flat = self._sample(values, stride).reshape(summing.shape[1], -1)
        out = (summing @ flat.astype(np.float64)) / np.maximum(count, 1)[:, None]
        return out[:, 0] if values.ndim == 2 else out

    def extreme(self, values: np.ndarray, largest: bool = False) -> np.ndarray:
        """Per-region minimum (maximum, with ``largest``) of an (H, W) image over all its
        pixels; ``(R,)``, +inf (-inf) for a region without pixels."""
        summing, count = self._summing_matrix(1, False)
        ordered = values.ravel()[summing.indices]
        reduce = np.maximum if largest else np.minimum
        if not len(ordered):
            return np.full(self.n, -np.inf if largest else np.inf)
        out = reduce.reduceat(ordered, np.minimum(summing.indptr[:-1], len(ordered) - 1))
        return np.where(count > 0, out, -np.inf if largest else np.inf)

    def _summing_matrix(self, stride: int, valid_only: bool):
        """The :func:`~rlseg_core.regions.reductions.summing_matrix` of the ``stride`` grid's
        pixels by region (only pixels with geometry, with ``valid_only``) and its row counts."""
        key = (stride, valid_only)
        if key not in self._summing:
            labels, valid = self._grid(stride)
            groups = np.where(valid, labels, -1) if valid_only else labels
            summing = summing_matrix(groups, self.n)
            self._summing[key] = (summing, np.diff(summing.indptr).astype(np.float64))
        return self._summing[key]

    def histogram(self, bins: np.ndarray, n_bins: int, stride: int = 1) -> np.ndarray:
        """Per-region normalised histogram of an integer (H, W) bin map; ``(R, n_bins)``."""
        labels, _ = self._grid(stride)
        codes = labels.astype(np.int64) * n_bins + self._sample(bins, stride).ravel()
        hist = np.bincount(codes, minlength=self.n * n_bins).reshape(self.n, n_bins)
        return hist / np.maximum(hist.sum(axis=1), 1)[:, None]

    def neighbour_mean(self, values: np.ndarray) -> np.ndarray:
        """Boundary-length-weighted mean of a per-region value over each region's neighbours."""
        return neighbour_mean(self.superpixels.edges, self.superpixels.boundary, values)


@dataclass
class FrameFeatures:
    """Everything the segmenters need of one frame, as stored in the feature cache.

    Attributes
    ----------
    frame_id, config_hash : str
    content_key : str
        :attr:`~rlseg_core.io.frame.RGBDFrame.content_hash` of the frame the features describe.
    regions : (H, W) int32 region map; kinds : (R,) uint8
    edges : (E, 2) int32; boundary : (E,) int32
    X : (R, D) float32 features (columns named by the extractor's schema)
    pixel_count : (R,) int32
    lab_mean, xyz_mean : (R, 3) float32 mean Lab colour and 3D position (for the CRF)
    up : (3,) float64 up direction
    label_hist : (R, C + 1) int32 ground-truth class histogram per region, or None
    scene : str or None
    """

    frame_id: str
    config_hash: str
    regions: np.ndarray
    kinds: np.ndarray
    edges: np.ndarray
    boundary: np.ndarray
    X: np.ndarray
    pixel_count: np.ndarray
    lab_mean: np.ndarray
    xyz_mean: np.ndarray
    up: np.ndarray
    label_hist: np.ndarray | None = None
    scene: str | None = None
    content_key: str = ""

    @property
    def n_regions(self) -> int:
        return int(self.kinds.size)

    def region_fraction(self, class_id: int) -> np.ndarray:
        """Fraction of each region's *labelled* pixels that belong to ``class_id``."""
        if self.label_hist is None:
            raise RlsegError(f"frame {self.frame_id} has no labels")
        labelled = self.label_hist[:, 1:].sum(axis=1)
        return self.label_hist[:, class_id] / np.maximum(labelled, 1)

    def majority_class(self) -> np.ndarray:
        """Majority labelled class of each region (0 where a region has no labelled pixel)."""
        if self.label_hist is None:
            raise RlsegError(f"frame {self.frame_id} has no labels")
        hist = self.label_hist.copy()
        hist[:, 0] = 0
        out = hist.argmax(axis=1)
        out[hist.sum(axis=1) == 0] = 0
        return out


class FeatureExtractor:
    """Superpixelizer plus feature blocks, with a schema and a hash of their configuration.

    Parameters
    ----------
    superpixelizer : object
        A registered superpixelizer instance (``segment`` and ``config``).
    blocks : list of (name, block)
        Registered feature-block instances (``names``, ``config``, ``compute``).
    n_classes : int
        Number of dataset classes (for the per-region label histograms).
    seed : int
        Seed of the superpixelizer's random draws (RANSAC); features are deterministic given it.
    """

    def __init__(self, superpixelizer, blocks, n_classes: int, seed: int = 0):
        self.superpixelizer, self.blocks, self.n_classes, self.seed = (
            superpixelizer,
            list(blocks),
            int(n_classes),
            int(seed),
        )

    @property
    def feature_names(self) -> list[str]:
        """Column names of ``X``, ``"block.feature"``."""
        return [f"{name}.{f}" for name, block in self.blocks for f in block.names]

    @property
    def config(self) -> dict:
        """Everything that determines the stored features."""
        return {
            "format": FEATURE_FORMAT_VERSION,
            "superpixelizer": self.superpixelizer.config,
            "blocks": [{"name": name, **block.config} for name, block in self.blocks],
            "seed": self.seed,
            "n_classes": self.n_classes,
            "names": self.feature_names,
        }

    @property
    def config_hash(self) -> str:
        """Short stable hash of :attr:`config`: the feature cache's key (the features and the
        label histograms, whose width is the label space's size)."""
        return _short_hash(self.config)

    @property
    def feature_hash(self) -> str:
        """Short stable hash of :attr:`config` without the label space's size: the key of the
        models trained on these features, so that a class added to the label space leaves
        every model of the other classes usable."""
        return _short_hash({k: v for k, v in self.config.items() if k != "n_classes"})

    def superpixels(self, frame: RGBDFrame) -> tuple[Geometry, Superpixels]:
        """Geometry and superpixels of ``frame``."""
        geometry = compute_geometry(frame)
        rng = np.random.default_rng([self.seed, stable_int(frame.content_hash)])
        return geometry, self.superpixelizer.segment(frame, geometry, rng)

    def extract(self, frame: RGBDFrame) -> FrameFeatures:
        """Compute the :class:`FrameFeatures` of ``frame``."""
        frame.check_label_space(self.n_classes)
        geometry, sp = self.superpixels(frame)
        ctx = RegionContext(frame, geometry, sp)
        columns = []
        for name, block in self.blocks:
            values = np.asarray(block.compute(ctx), dtype=np.float32)
            if values.shape != (sp.n_regions, len(block.names)):
                raise RlsegError(
                    f"feature block '{name}' returned shape {values.shape}, expected "
                    f"({sp.n_regions}, {len(block.names)})"
                )
            columns.append(values)
        X = quantised(
            np.nan_to_num(np.concatenate(columns, axis=1), nan=0.0, posinf=0.0, neginf=0.0)
        )
        label_hist = None
        if frame.label is not None:
            codes = ctx.labels.astype(np.int64) * (self.n_classes + 1) + frame.label.ravel()
            label_hist = (
                np.bincount(codes, minlength=sp.n_regions * (self.n_classes + 1))
                .reshape(sp.n_regions, -1)
                .astype(np.int32)
            )
        return FrameFeatures(
            frame_id=frame.frame_id,
            config_hash=self.config_hash,
            regions=sp.labels.astype(np.int32),
            kinds=sp.kinds,
            edges=sp.edges,
            boundary=sp.boundary,
            X=X,
            pixel_count=ctx.count.astype(np.int32),
            lab_mean=quantised(ctx.mean(ctx.lab)),
            xyz_mean=quantised(ctx.mean(geometry.points, valid_only=True)),
            up=quantised(geometry.up).astype(np.float64),
            label_hist=label_hist,
            scene=frame.scene,
            content_key=frame.content_hash,
        )


def with_mirrors(
    frames: Sequence[FrameFeatures], mirrors: Sequence[FrameFeatures] | None
) -> list[tuple[FrameFeatures, FrameFeatures | None]]:
    """Each of ``frames`` paired with its left-right mirror's features in ``mirrors`` (in the
    same order), or with None when there are no mirrors."""
    if mirrors is not None and len(mirrors) != len(frames):
        raise ParameterError(f"{len(mirrors)} mirrors for {len(frames)} frames")
    return list(zip(frames, mirrors or [None] * len(frames), strict=True))


def stable_int(text: str) -> int:
    """A process-independent integer from a string (Python's ``hash`` is salted)."""
    return int.from_bytes(hashlib.sha256(text.encode()).digest()[:8], "little")


def _short_hash(config: dict) -> str:
    """The first 16 hex digits of the SHA-256 of ``config`` as sorted JSON."""
    return hashlib.sha256(json.dumps(config, sort_keys=True).encode()).hexdigest()[:16]
