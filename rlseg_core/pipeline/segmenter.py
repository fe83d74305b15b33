"""The inference entry point: one object that turns numpy RGB-D arrays into a label map.

``Segmenter.load(models, labels=..., scene=..., policy=...)`` reads the trained categories
once; ``segment(rgb, depth, intrinsics=None)`` then runs superpixels, features, the binary
segmenters and the combination policy on any frame. Frames of another size are processed at
the models' working width and the label map is returned at the input's size.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import cv2
import numpy as np

from rlseg_core.config.parameters import checked_parameters
from rlseg_core.config.registry import Registry
from rlseg_core.errors import FrameError, ParameterError
from rlseg_core.io.camera import Calibration, fitted_intrinsics
from rlseg_core.io.frame import (
    Intrinsics,
    RGBDFrame,
    depth_to_metres,
    float_depth_to_metres,
    rgb_dtype_hint,
    to_working_width,
)
from rlseg_core.pipeline.options import CHECKED_OPTIONS, RunOptions
from rlseg_core.pipeline.run import Run, prepare_run

#: What :meth:`Segmenter.segment`'s ``steps`` and ``fill`` accept (None: the run's).
_SEGMENT_OPTIONS = {name: CHECKED_OPTIONS[name] for name in ("steps", "fill")}


@dataclass
class Segmentation:
    """What :meth:`Segmenter.segment` returns.

    Attributes
    ----------
    label : (H, W) uint8
        Class ids at the input's size (0 = nothing laid, unless filled).
    order : list of str
        The background categories, then the objects in the order laid.
    steps : list of (H, W) uint8
        The map after each laid object (at the input's size).
    class_names : list of str
        ``class_names[k - 1]`` names class id ``k``.
    probabilities : dict of str to (H, W) float32
        Each category's unary object probability per pixel (at the input's size).
    """

    label: np.ndarray
    order: list[str]
    steps: list[np.ndarray]
    class_names: list[str]
    probabilities: dict[str, np.ndarray] = field(repr=False)

    def save(self, path: str | Path, rgb: np.ndarray) -> tuple[Path, Path, Path]:
        """Write the label map as ``rlseg segment`` does: ``path`` (a palette PNG of class
        ids), ``*_overlay.png`` (the map over ``rgb``, the frame segmented, with a legend) and
        ``*_legend.json`` (each id's class name and colour), each atomically. A file there
        that is not an earlier label map is never overwritten. Returns the three paths."""
        from rlseg_core.io.label_images import check_overwritable, label_files, write_label_png

        rgb = np.asarray(rgb)
        if rgb.shape != (*self.label.shape, 3) or rgb.dtype != np.uint8:
            raise FrameError(
                f"rgb must be the segmented frame's {self.label.shape[0]}x{self.label.shape[1]}"
                f"x3 uint8 image, got {rgb.dtype} {rgb.shape}"
            )
        path = Path(path)
        check_overwritable([path])
        write_label_png(path, self.label, rgb, self.class_names)
        return label_files(path)


class Segmenter:
    """Trained category segmenters and a combination policy, ready for frame after frame.

    Use :meth:`load` to build one, or pass a :class:`~rlseg_core.pipeline.run.Run`. A run
    laying every trained category (no labels and no scene, or ``labels="all"``) fills its maps
    by default (see :meth:`segment`). With ``flip_average``, each frame is also segmented as
    its left-right mirror and every unary averaged with the mirror's (twice the feature work).
    """

    def __init__(self, run: Run):
        policy = run.policy
        if policy.needs_ground_truth:
            raise ParameterError(
                f"policy '{policy.name}' needs each frame's ground-truth labels, which the frames "
                "a Segmenter segments do not carry; play it on a labelled dataset instead: "
                f"rlseg evaluate DATA --policy {policy.name} (or rlseg segment DATA -o DIR)"
            )
        self.run = run

    @classmethod
    def load(
        cls,
        models: str | Path | None = None,
        registry: Registry | str | Path | None = None,
        **options,
    ) -> Segmenter:
        """Load the categories of a label subset, of a scene, or every trained one, and a
        policy by name or from a policy file.

        Parameters
        ----------
        models : path-like, optional
            Models folder (one subfolder per category, from ``rlseg train``); default: the
            NYUv2 pack installed with rlseg.
        registry : Registry or path, optional
            Default: ``$RLSEG_REGISTRY`` or the built-in registry.
        **options
            The other fields of :class:`~rlseg_core.pipeline.options.RunOptions`: ``labels``
            (e.g. ``"wall,floor,chair"``) or ``scene``, ``policy`` or ``policy_file``,
            ``overlap``, ``presence_threshold``, ``fill``, ``flip_average``, ``steps``.
        """
        try:
            chosen = RunOptions(models=models, **options)
        except TypeError:
            known = [f.name for f in fields(RunOptions) if f.name != "models"]
            unknown = sorted(set(options) - set(known))
            raise ParameterError(
                f"Segmenter.load: unknown option '{unknown[0]}'; known: models, registry, "
                + ", ".join(known),
                parameter=unknown[0],
            ) from None
        return cls(prepare_run(chosen, registry))

    @property
    def registry(self) -> Registry:
        """The registry of the run's label space."""
        return self.run.registry

    @property
    def complete(self) -> bool:
        """Whether it lays every trained category (its maps are then filled by default)."""
        return self.run.complete

    def segment(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        intrinsics: Intrinsics | Calibration | dict | np.ndarray | None = None,
        depth_scale: float = 1000.0,
        steps: int | None = None,
        fill: bool | None = None,
        source: str = "<arrays>",
    ) -> Segmentation:
        """Segment one frame.

        Parameters
        ----------
        rgb : (H, W, 3) uint8
            Colour image, RGB order.
        depth : (H, W) array
            Float metres (NaN or 0 = missing), or integers in ``depth_scale`` units per metre.
        depth_scale : float
            Units per metre of integer depth (1000: millimetres).
        intrinsics : Intrinsics, Calibration, dict or (3, 3) array, optional
            The colour camera's: an :class:`Intrinsics` in pixels of this frame, a
            :class:`~rlseg_core.io.camera.Calibration` (e.g. from
            :func:`~rlseg_core.io.camera.read_calibration`), a dict with ``fx, fy, cx, cy``
            (and optionally ``width``, ``height``: the image size they are for, scaled to the
            frame) or a 3x3 camera matrix. Default: NYUv2's colour camera scaled to the input
            width, with a warning for a frame that is not 4:3.
        steps : int, optional
            Lay only the first ``steps`` objects.
        fill : bool, optional
            Give the pixels no laid mask covers the most probable laid category (a complete
            map), instead of 0. Default: when the segmenter lays every trained category (loaded
            without ``labels`` and ``scene``, or with ``labels="all"``), not for a subset.
        source : str
            Names the frame (e.g. its depth file) in the warnings of feature extraction (too
            little valid depth, no floor or wall to find gravity).
        """
        rgb = np.asarray(rgb)
        if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
            raise FrameError(
                f"rgb must be an HxWx3 uint8 array, got {rgb.dtype} {rgb.shape}"
                + rgb_dtype_hint(rgb)
            )
        if not rgb.size:
            raise FrameError(f"rgb holds no pixels (shape {rgb.shape})")
        depth = _metres(np.asarray(depth), depth_scale)
        if depth.shape != rgb.shape[:2]:
            raise FrameError(f"depth is {depth.shape} but rgb is {rgb.shape[:2]}; they must match")
        checked = checked_parameters("segment", {"steps": steps, "fill": fill}, _SEGMENT_OPTIONS)
        steps, fill = checked["steps"], checked["fill"]
        h, w = depth.shape
        rgb, depth, k, scale = to_working_width(rgb, depth, fitted_intrinsics(intrinsics, w, h))
        frame = RGBDFrame(rgb, depth, k, source=source)
        run = self.run
        features = run.extractor.extract(frame)
        mirror = run.extractor.extract(frame.mirrored()) if run.options.flip_average else None
        obs = run.observe(features, mirror)
        maps: list[np.ndarray] = []
        episode, order = run.play(obs, steps, fill, lambda e: maps.append(e.canvas.pixels()))
        label = episode.canvas.pixels()
        back = (
            (lambda a: a)
            if scale == 1.0
            else (lambda a: cv2.resize(a, (w, h), interpolation=cv2.INTER_NEAREST))
        )
        probabilities = {
            n: back(p.astype(np.float32)[features.regions]) for n, p in obs.probs.items()
        }
        return Segmentation(
            back(label),
            run.played.background + order,
            [back(m) for m in maps],
            list(run.registry.class_names),
            probabilities,
        )


def _metres(depth: np.ndarray, depth_scale: float) -> np.ndarray:
    """Depth as float32 metres with NaN for missing values."""
    if depth.ndim != 2:
        raise FrameError(f"depth must be an HxW array, got shape {depth.shape}")
    if np.issubdtype(depth.dtype, np.integer):
        return depth_to_metres(depth, depth_scale, "depth")
    if not np.issubdtype(depth.dtype, np.floating):
        raise FrameError(
            f"depth must be float metres or an integer array with depth_scale, got {depth.dtype}"
        )
    return float_depth_to_metres(depth, "depth")
