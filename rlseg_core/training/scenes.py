"""Scene experiments: policy cross-validation over a scene's observations."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from rlseg_core.combine.mdp import Observation
from rlseg_core.combine.policy import evaluate, make_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.errors import ParameterError


def folds_of(n: int, folds: int, seed: int) -> list[np.ndarray]:
    """A seeded split of ``range(n)`` into ``folds`` nearly equal parts."""
    if folds < 2 or n < folds:
        raise ParameterError(f"cannot make {folds} folds of {n} frames")
    return np.array_split(np.random.default_rng(seed).permutation(n), folds)


def cross_validate(
    registry,
    scenario: Scenario,
    observations: Sequence[Observation],
    policies: Sequence[str],
    folds: int = 3,
    params: dict | None = None,
    learn_from: Sequence[Observation] | None = None,
) -> dict:
    """K-fold cross-validation of each policy: train on the other folds, score the held-out one.

    With ``learn_from``, each policy is fitted once on those observations instead (frames of
    another split), and every fold is scored by that one policy.

    Returns ``{policy: {"curve": mean score after 0 (background only) ..K actions,
    "per_fold": [...], "finals": [Episode per frame, in fold order], "frames": [...]}}`` plus
    ``"folds"``.
    """
    params = params or {}
    parts = folds_of(len(observations), folds, registry.config.defaults["seed"])
    out: dict = {"folds": [[observations[i].features.frame_id for i in part] for part in parts]}
    for name in policies:
        curves, per_fold, finals, weights = [], [], [], []
        learned = None
        if learn_from is not None:
            learned = make_policy(registry, name, scenario, params.get(name)).fit(learn_from)
        for k, part in enumerate(parts):
            policy = learned
            if policy is None:
                policy = make_policy(registry, name, scenario, params.get(name)).fit(
                    [observations[i] for j, p in enumerate(parts) if j != k for i in p]
                )
            test = [observations[i] for i in part]
            c, episodes = evaluate(policy, test)
            curves.append(c)
            per_fold.append(c.mean(axis=0).tolist())
            finals += episodes
            if policy.weights is not None and (learned is None or k == 0):
                weights.append(policy.weights.tolist())
        all_curves = np.concatenate(curves)
        out[name] = {
            "curve": all_curves.mean(axis=0).tolist(),
            "per_fold": per_fold,
            "finals": finals,
            "weights": weights,
        }
    return out
