"""From trained models to label maps: scenarios of a run, policies, and segmenting frames."""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from .errors import RlsegError
from .mdp import Episode, Observation, Scenario, observe
from .policy import Policy, load_policy
from .trainer import load_segmenter


def run_scenario(registry, labels: str | Sequence[str] | None = None, scene: str | None = None, trained: Sequence[str] = ()) -> Scenario:
    """The background and actions of a run: a label subset (``"all"``: every trained category in
    registry order), a scene's objects, or every trained category."""
    if isinstance(labels, str) and labels.strip() == "all":
        names = [n for n in registry.categories if n in set(trained)]
    elif labels is not None:
        names = registry.select(labels)
    elif scene is not None:
        names = registry.background + registry.scene_objects(scene)
    else:
        names = list(trained)
        if not names:
            raise RlsegError("no categories to segment: give --labels or --scene, or train some models")
    background = [b for b in registry.background if b in names]
    return Scenario(background, [n for n in names if n not in background])


def trained_categories(models_dir: str | Path) -> list[str]:
    """Names of the category folders under ``models_dir`` that hold a manifest."""
    folder = Path(models_dir)
    if not folder.is_dir():
        raise RlsegError(f"{folder}: models folder not found")
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith(".") and (p / "manifest.json").is_file())


def load_models(registry, models_dir, names: Sequence[str], extractor) -> dict:
    """Trained segmenters of ``names`` (each refused if missing or of another feature config)."""
    return {n: load_segmenter(registry, models_dir, n, extractor) for n in names}


def choose_policy(registry, scenario: Scenario, policy: str | None = None, policy_file: str | Path | None = None) -> tuple[Policy, list[int] | None, Scenario]:
    """The policy to run, the allowed actions (indices) and the scenario it plays.

    A policy file fixes its own action set; the run's actions must be among them, and only
    those are played. A policy given by name must not need training.
    """
    if policy_file is not None:
        learned, _ = load_policy(policy_file, registry.host)
        unknown = [a for a in scenario.actions if a not in learned.scenario.actions]
        if unknown:
            raise RlsegError(f"{policy_file}: policy was learned for actions {learned.scenario.actions}; it cannot order {unknown}")
        allowed = [learned.scenario.actions.index(a) for a in scenario.actions]
        return learned, allowed, Scenario(scenario.background, learned.scenario.actions, learned.scenario.reward)
    name = policy or registry.config.defaults["policy"]
    cls = registry.host.get("combiners", name)
    if name == "lspi":
        raise RlsegError("policy 'lspi' must be learned first: pass --policy-file (from `rlseg train-policy`) or choose --policy fixed|random|max-confidence")
    return cls(scenario, seed=registry.config.defaults["seed"]), None, scenario


def play_policy(obs: Observation, policy: Policy, scenario: Scenario, allowed=None, steps: int | None = None,
                on_step=None) -> tuple[Episode, list[str]]:
    """Lay the background and the policy's first ``steps`` objects; returns the episode and the
    objects in the order laid. ``on_step(episode)`` is called after each object."""
    if obs.features.label_hist is None and policy.name in ("oracle", "optimal"):
        raise RlsegError(f"policy '{policy.name}' needs ground-truth labels, which frame {obs.features.frame_id} does not have")
    order = policy.order(obs, allowed)
    if steps is not None:
        order = order[:steps]
    episode = Episode(obs, scenario)
    for a in order:
        episode.step(a, scored=obs.features.label_hist is not None)
        if on_step is not None:
            on_step(episode)
    return episode, [scenario.actions[a] for a in order]


def segment_observation(obs: Observation, policy: Policy, scenario: Scenario, allowed=None, steps: int | None = None) -> tuple[np.ndarray, list[str], list[np.ndarray]]:
    """Label map (H, W) after laying the background and the policy's first ``steps`` objects.

    Returns the map, the objects in the order laid, and the map after each step.
    """
    maps: list[np.ndarray] = []
    episode, order = play_policy(obs, policy, scenario, allowed, steps, on_step=lambda ep: maps.append(ep.canvas.pixels()))
    return episode.canvas.pixels(), order, maps


def segment_features(features, models: dict, policy: Policy, scenario: Scenario, allowed=None, steps=None):
    """:func:`segment_observation` of a frame's features under ``models``."""
    obs = observe(features, {n: models[n] for n in scenario.names})
    return segment_observation(obs, policy, scenario, allowed, steps)
