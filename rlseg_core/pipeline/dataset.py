"""A run over a dataset: label maps written for every frame, and the combined maps scored
against the frames' labels."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np
from tqdm.auto import tqdm

from rlseg_core.errors import RlsegError
from rlseg_core.io.dataset import Dataset
from rlseg_core.io.label_images import check_overwritable, write_label_png
from rlseg_core.metrics import (
    bootstrap_jaccard,
    class_jaccard_counts,
    percentile_interval,
    region_confusion,
    scores,
)
from rlseg_core.pipeline.run import Run
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.segmenter.pack import read_pack


@dataclass(frozen=True)
class Scores:
    """The field's metrics of a run's combined maps (percent; None where no labelled pixel of
    the scored classes makes them defined).

    Attributes
    ----------
    frames : int
        Frames scored.
    class_ids : list of int
        The classes scored (:meth:`~rlseg_core.pipeline.run.Run.scored_class_ids`).
    confusion : (C + 1, C + 1) int64
        Pixel confusion, rows ground truth, columns prediction, index 0 unlabelled.
    pixel_accuracy, mean_accuracy, mean_iou, fw_iou : float or None
    per_class_iou : dict of str to float or None
        Each scored class's Jaccard, by name.
    mean_iou_interval : tuple of float, optional
        The 90% percentile interval of ``mean_iou`` over the frames drawn again with
        replacement (:func:`~rlseg_core.metrics.bootstrap_jaccard`).
    in_sample_frames : list of str
        Frames scored that the models or the policy learned from (their scores are not held
        out).
    """

    frames: int
    class_ids: list[int]
    confusion: np.ndarray = field(repr=False)
    pixel_accuracy: float | None
    mean_accuracy: float | None
    mean_iou: float | None
    fw_iou: float | None
    per_class_iou: dict[str, float | None]
    in_sample_frames: list[str]
    mean_iou_interval: tuple[float, float] | None = None

    @classmethod
    def of(cls, run: Run, confusions: list[np.ndarray], in_sample: list[str]) -> Scores:
        """The scores of ``run``'s maps of frames whose confusion matrices are ``confusions``."""
        ids = run.scored_class_ids()
        n = len(run.registry.class_names)
        confusion = sum(confusions, np.zeros((n + 1, n + 1), np.int64))
        measured = scores(confusion, ids)
        names = run.registry.class_names
        per_class = {names[c - 1]: v for c, v in measured.pop("per_class_iou").items()}
        return cls(
            len(confusions),
            ids,
            confusion,
            **measured,
            per_class_iou=per_class,
            in_sample_frames=in_sample,
            mean_iou_interval=_mean_iou_interval(confusions, confusion, ids),
        )

    def as_dict(self) -> dict:
        """The scores as JSON-ready values (without the confusion matrix)."""
        return {
            "frames": self.frames,
            "pixel_accuracy": self.pixel_accuracy,
            "mean_accuracy": self.mean_accuracy,
            "mean_iou": self.mean_iou,
            "fw_iou": self.fw_iou,
            "mean_iou_interval": None
            if self.mean_iou_interval is None
            else list(self.mean_iou_interval),
            "per_class_iou": dict(self.per_class_iou),
            "in_sample_frames": list(self.in_sample_frames),
        }


def _mean_iou_interval(confusions: list[np.ndarray], total: np.ndarray, ids: list[int]):
    """The 90% bootstrap interval of the mean IoU over the classes labelled in the frames
    (``total``: their confusions summed)."""
    if not confusions:
        return None
    counts = class_jaccard_counts(confusions, ids)
    labelled = total[ids, :].sum(axis=1) > 0
    if not labelled.any():
        return None
    draws = bootstrap_jaccard(counts[labelled])
    low, high = percentile_interval(np.nanmean(draws, axis=1)).tolist()
    return float(low), float(high)


def evaluate(
    run: Run, dataset: Dataset, cache: FeatureCache | None = None, jobs: int = 1
) -> Scores:
    """Score ``run``'s combined map of every frame of ``dataset`` against its labels.

    Parameters
    ----------
    run : Run
        From :func:`~rlseg_core.pipeline.run.prepare_run`.
    dataset : Dataset
        Labelled frames (a frame without labels is refused).
    cache : FeatureCache, optional
        Where the frames' features are kept (default: :meth:`Run.cache`).
    jobs : int
        Parallel workers (joblib) for features and models.
    """
    cache = cache or run.cache()
    features, mirrors = run.features(dataset, cache, jobs)
    unlabelled = [f.frame_id for f in features if f.label_hist is None]
    if unlabelled:
        raise RlsegError(f"frame {unlabelled[0]} has no labels to evaluate against")
    in_sample = warn_in_sample(run.models_dir, features, run.policy)
    n = len(run.registry.class_names)
    confusions = []
    for obs in run.observe_all(features, mirrors, jobs=jobs):
        episode, _ = run.play(obs)
        confusions.append(region_confusion(obs.features.label_hist, episode.canvas.label, n))
    return Scores.of(run, confusions, in_sample)


def segment_dataset(
    run: Run,
    dataset: Dataset,
    output: str | Path,
    cache: FeatureCache | None = None,
    jobs: int = 1,
) -> Scores | None:
    """Write ``run``'s label map of every frame of ``dataset`` into ``output``
    (``<frame id>.png`` with its overlay and legend, at the size of the frame's colour image)
    and say each frame's order; returns the scores of the labelled frames (None without any).

    Nothing is written when a file there that is not an earlier label map would be
    overwritten.
    """
    outputs = [Path(output) / f"{frame_id}.png" for frame_id in dataset.ids]
    check_overwritable(outputs)
    cache = cache or run.cache()
    features, mirrors = run.features(dataset, cache, jobs)
    labelled = [f for f in features if f.label_hist is not None]
    in_sample = warn_in_sample(run.models_dir, labelled, run.policy)
    n = len(run.registry.class_names)
    confusions = []
    mirrors = mirrors or [None] * len(features)
    for k, f in enumerate(tqdm(features, desc="segmenting", disable=len(features) < 2)):
        episode, order = run.play(run.observe(f, mirrors[k]))
        rgb = dataset.input_rgb(k)
        label = episode.canvas.pixels()
        if label.shape != rgb.shape[:2]:
            size = (rgb.shape[1], rgb.shape[0])
            label = cv2.resize(label, size, interpolation=cv2.INTER_NEAREST)
        write_label_png(outputs[k], label, rgb, run.registry.class_names)
        tqdm.write(f"{outputs[k]}: {' > '.join(run.played.background + order)}")
        if f.label_hist is not None:
            confusions.append(region_confusion(f.label_hist, episode.canvas.label, n))
    return Scores.of(run, confusions, in_sample) if labelled else None


def warn_in_sample(models_dir, frames, policy=None) -> list[str]:
    """Warn when frames about to be scored are among the training frames of the pack in
    ``models_dir`` (its ``train_frame_keys``) or the frames ``policy`` learned from (its
    file's ``frame_keys``): their scores are not held out. Returns the ids of those frames."""
    pack = read_pack(models_dir)
    learned = policy.learned_from if policy is not None else frozenset()
    found = {
        f"the models of {models_dir} were trained on": (
            pack.trained_on(frames) if pack is not None else []
        ),
        "the policy learned from": [f.frame_id for f in frames if f.content_key in learned],
    }
    for what, seen in found.items():
        if seen:
            shown = ", ".join(seen[:5]) + (", ..." if len(seen) > 5 else "")
            warnings.warn(
                f"{len(seen)} of the {len(frames)} frames scored ({shown}) are among the frames "
                f"{what}: their scores are in-sample, not held out",
                RuntimeWarning,
                stacklevel=3,
            )
    in_sample = set().union(*found.values())
    return [f.frame_id for f in frames if f.frame_id in in_sample]
