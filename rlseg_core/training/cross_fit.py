"""Cross-fitted observations: every train frame segmented by models that never saw it.

Policies learn best from masks like the ones they meet at run time. Models trained on all train
frames segment those frames far better than unseen ones, so the train frames are split into
seeded folds, each fold's categories are trained on the other folds (one models folder per
fold, reused when current) and each fold's frames are observed by its own models.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.combine.mdp import Observation
from rlseg_core.errors import ParameterError
from rlseg_core.pipeline.run import observe_frames
from rlseg_core.regions.features import FrameFeatures
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.categories import train_categories, trainable_categories

#: Folds of the train frames the cross-fitted observations use by default (chosen by
#: validation on the train frames, see docs/measured_choices.md).
CROSS_FIT_FOLDS = 2


def kfold_frames(
    frames: Sequence[FrameFeatures], folds: int, seed: int = 0
) -> list[tuple[list[FrameFeatures], list[FrameFeatures]]]:
    """``[(fit, held_out)]`` of a seeded partition of ``frames`` into ``folds`` parts, both lists
    in the order of ``frames``."""
    if folds < 2 or len(frames) < folds:
        raise ParameterError(f"cannot make {folds} folds of {len(frames)} frames")
    order = np.random.default_rng(seed).permutation(len(frames))
    parts = [set(order[k::folds].tolist()) for k in range(folds)]
    return [
        (
            [f for i, f in enumerate(frames) if i not in part],
            [f for i, f in enumerate(frames) if i in part],
        )
        for part in parts
    ]


def cross_fitted_observations(
    registry,
    cache,
    splits: Sequence[tuple[Sequence[FrameFeatures], Sequence[FrameFeatures]]],
    names: Sequence[str],
    root: str | Path,
    *,
    jobs: int = 1,
    progress: bool = True,
    read_only: bool = False,
    mirrors: dict[str, FrameFeatures] | None = None,
) -> list[Observation]:
    """Observations of every held-out frame of ``splits`` (``[(fit, held_out)]``, e.g.
    :func:`kfold_frames`) under the models of ``names`` trained on its fitting frames.

    Split ``k``'s models live in ``root/fold<k>`` (up-to-date ones are reused; with
    ``read_only`` a model that would be trained is an error; with ``mirrors``, the features
    of each frame's left-right mirror by the frame's content key, flip-averaged, see
    :func:`~rlseg_core.combine.mdp.observe`). A category that a split's
    fitting frames cannot train (see :func:`trainable_categories`) is missing from that split's
    observations. Observations come split by split.
    """
    observations = []
    for k, (fit, held_out) in enumerate(splits):
        folder = Path(root) / f"fold{k}"
        trainable, _ = trainable_categories(registry, fit, names, cache.extractor.feature_names)
        train_categories(
            registry,
            cache,
            fit,
            trainable,
            folder,
            jobs=jobs,
            progress=progress,
            reuse=True,
            read_only=read_only,
        )
        models = load_models(registry, folder, trainable, cache.extractor)
        paired = None if mirrors is None else [mirrors[f.content_key] for f in held_out]
        observations += observe_frames(
            held_out, models, jobs=jobs, progress=progress, mirrors=paired
        )
    return observations


def observing_all(observations: Sequence[Observation], names: Sequence[str]) -> list[Observation]:
    """The observations in which every category of ``names`` was observed (a cross-fitted
    frame misses the categories its fold could not train)."""
    return [o for o in observations if all(n in o.masks for n in names)]
