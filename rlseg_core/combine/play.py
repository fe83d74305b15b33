"""Playing a policy on one frame: lay the background, then the objects in the policy's order."""

from __future__ import annotations

from rlseg_core.combine.mdp import Episode, Observation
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
    fill: bool = False,
) -> tuple[Episode, list[str]]:
    """Lay the background and the policy's first ``steps`` objects; returns the episode and the
    objects in the order laid. ``on_step(episode)`` is called after each object. With ``fill``,
    regions left without a label then take the most probable laid category
    (:meth:`~rlseg_core.combine.mdp.Episode.fill_leftovers`)."""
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
    if fill:
        episode.fill_leftovers()
    return episode, [scenario.actions[a] for a in order]
