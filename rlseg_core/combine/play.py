"""Playing a policy on one frame: lay the background, then the objects in the policy's order,
and return the label map after each step."""

from __future__ import annotations

import numpy as np

from rlseg_core.combine.mdp import Episode, Observation, observe
from rlseg_core.combine.policy import Policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.errors import RlsegError


def play_policy(
    obs: Observation,
    policy: Policy,
    scenario: Scenario,
    allowed=None,
    steps: int | None = None,
    on_step=None,
) -> tuple[Episode, list[str]]:
    """Lay the background and the policy's first ``steps`` objects; returns the episode and the
    objects in the order laid. ``on_step(episode)`` is called after each object."""
    labelled = obs.features.label_hist is not None
    if policy.needs_ground_truth and not labelled:
        raise RlsegError(
            f"policy '{policy.name}' needs ground-truth labels, "
            f"which frame {obs.features.frame_id} does not have"
        )
    order = policy.order(obs, allowed)
    if steps is not None:
        order = order[:steps]
    episode = Episode(obs, scenario)
    for a in order:
        episode.step(a, scored=labelled)
        if on_step is not None:
            on_step(episode)
    return episode, [scenario.actions[a] for a in order]


def segment_observation(
    obs: Observation, policy: Policy, scenario: Scenario, allowed=None, steps: int | None = None
) -> tuple[np.ndarray, list[str], list[np.ndarray]]:
    """Label map (H, W) after laying the background and the policy's first ``steps`` objects.

    Returns the map, the objects in the order laid, and the map after each step.
    """
    maps: list[np.ndarray] = []

    def keep_map(episode: Episode) -> None:
        maps.append(episode.canvas.pixels())

    episode, order = play_policy(obs, policy, scenario, allowed, steps, on_step=keep_map)
    return episode.canvas.pixels(), order, maps


def segment_features(
    features, models: dict, policy: Policy, scenario: Scenario, allowed=None, steps=None
):
    """:func:`segment_observation` of a frame's features under ``models``."""
    obs = observe(features, {n: models[n] for n in scenario.names})
    return segment_observation(obs, policy, scenario, allowed, steps)
