"""Scene experiments: observations of a scene's frames, policy cross-validation, Jaccard tables."""

from __future__ import annotations

from typing import Sequence

import numpy as np

from .errors import RlsegError
from .features import FrameFeatures
from .mdp import Observation, Scenario, observe
from .parallel import parallel_map
from .policy import evaluate


class _Observe:
    """Picklable job: observations of a list of frames under the given models."""

    def __init__(self, models):
        self.models = models

    def __call__(self, features: FrameFeatures) -> Observation:
        return observe(features, self.models)


def observe_frames(frames: Sequence[FrameFeatures], models: dict, jobs: int = 1, progress: bool = True) -> list[Observation]:
    """Run every model on every frame (in parallel through joblib)."""
    return parallel_map(_Observe(models), list(frames), jobs=jobs, desc="segmenting", progress=progress)


def make_policy(registry, name: str, scenario: Scenario, params: dict | None = None):
    """An instance of the registered policy ``name`` for ``scenario``."""
    cls = registry.host.get("combiners", name)
    try:
        return cls(scenario, seed=registry.config.defaults["seed"], **(params or {}))
    except TypeError as exc:
        raise RlsegError(f"policy '{name}': bad parameters {params}: {exc}") from None


def folds_of(n: int, folds: int, seed: int) -> list[np.ndarray]:
    """A seeded split of ``range(n)`` into ``folds`` nearly equal parts."""
    if folds < 2 or n < folds:
        raise RlsegError(f"cannot make {folds} folds of {n} frames")
    return np.array_split(np.random.default_rng(seed).permutation(n), folds)


def cross_validate(registry, scenario: Scenario, observations: Sequence[Observation], policies: Sequence[str],
                   folds: int = 3, params: dict | None = None) -> dict:
    """K-fold cross-validation of each policy: train on the other folds, score the held-out one.

    Returns ``{policy: {"curve": mean score after 0 (background only) ..K actions, "per_fold": [...],
    "finals": [Episode per frame, in fold order], "frames": [...]}}`` plus ``"folds"``.
    """
    params = params or {}
    parts = folds_of(len(observations), folds, registry.config.defaults["seed"])
    out: dict = {"folds": [[observations[i].features.frame_id for i in part] for part in parts]}
    for name in policies:
        curves, per_fold, finals, weights = [], [], [], []
        for k, part in enumerate(parts):
            train = [observations[i] for j, p in enumerate(parts) if j != k for i in p]
            test = [observations[i] for i in part]
            policy = make_policy(registry, name, scenario, params.get(name)).fit(train)
            c, episodes = evaluate(policy, test)
            curves.append(c)
            per_fold.append(c.mean(axis=0).tolist())
            finals += episodes
            if hasattr(policy, "weights"):
                weights.append(policy.weights.tolist())
        all_curves = np.concatenate(curves)
        out[name] = {"curve": all_curves.mean(axis=0).tolist(), "per_fold": per_fold, "finals": finals, "weights": weights}
    return out


def confusion(episodes, n_classes: int) -> np.ndarray:
    """``(C + 1, C + 1)`` pixel confusion (rows ground truth, columns prediction) of final maps."""
    conf = np.zeros((n_classes + 1, n_classes + 1), np.int64)
    for ep in episodes:
        hist = ep.obs.features.label_hist
        np.add.at(conf.T, ep.canvas.label, hist)
    return conf


def jaccard_per_class(conf: np.ndarray, class_ids: Sequence[int]) -> dict[int, float]:
    """Jaccard (IoU) of each class from a confusion matrix; unlabelled ground truth (row 0) ignored."""
    out = {}
    for c in class_ids:
        inter = conf[c, c]
        union = conf[c, :].sum() + conf[1:, c].sum() - inter
        out[c] = float(inter / union) if union > 0 else float("nan")
    return out
