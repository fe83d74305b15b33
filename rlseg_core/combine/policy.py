"""Combination policies: the base class, making and choosing one, evaluation over episodes,
and policy files.

A policy (a plugin registered through ``rlseg_register_policies``) decides the order in which
a scenario's object masks are laid on the map. Policy files are JSON: no code runs when one is
loaded, and one made for another action set is refused.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from rlseg_core.combine.mdp import Episode, Observation
from rlseg_core.combine.scenario import Scenario
from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.io.atomic import read_json, write_json
from rlseg_core.io.frame import content_keys
from rlseg_core.regions.features import stable_int

POLICY_FORMAT = "rlseg-policy/1"


class Policy:
    """Base class of combination policies.

    Parameters
    ----------
    scenario : Scenario
        Background and action set.
    seed : int
        Seed of any random choice (per frame, so results do not depend on evaluation order).

    Attributes
    ----------
    name : str
        The name the policy is registered under.
    needs_fitting : bool
        The policy must be fitted on labelled frames (:meth:`fit`) before it can order.
    needs_ground_truth : bool
        :meth:`order` reads the frame's ground truth (an oracle), so it cannot segment new frames.
    params : dict
        The constructor's keyword parameters; a policy file stores them and passes them back.
    weights : ndarray or None
        Linear ``Q`` weights of a policy that learns them (None for the others).
    learned_flip_averaged : bool or None
        Whether the masks a loaded policy learned from were flip-averaged, as its file records
        it (None: not recorded, or not loaded from a file).
    learned_from : frozenset of str
        The content keys of the frames a loaded policy learned from, as its file records them
        (``frame_keys``; empty when it does not).
    """

    name = "base"
    needs_fitting = False
    needs_ground_truth = False
    weights: np.ndarray | None = None
    learned_flip_averaged: bool | None = None
    learned_from: frozenset[str] = frozenset()

    def __init__(self, scenario: Scenario, seed: int = 0, **params):
        if params:
            raise ParameterError(
                f"policy '{self.name}' takes no parameter(s) {', '.join(sorted(params))}"
            )
        self.scenario, self.seed = scenario, int(seed)
        self.params: dict = {}

    def rng(self, obs: Observation) -> np.random.Generator:
        """The random generator of one frame (from the seed and the frame's content)."""
        return np.random.default_rng([self.seed, stable_int(obs.features.content_key)])

    def fit(self, observations: Sequence[Observation]) -> Policy:
        """Learn from labelled observations (most baselines need nothing)."""
        return self

    def order(self, obs: Observation, allowed: Sequence[int] | None = None) -> list[int]:
        """The order of the actions (indices into ``scenario.actions``) for one frame."""
        raise NotImplementedError

    def state(self) -> dict:
        """What a policy file stores besides the scenario (learned parameters)."""
        return {}

    def load_state(self, state: dict) -> None:
        """Restore :meth:`state`."""


def make_policy(
    registry, name: str, scenario: Scenario, params: dict | None = None, seed: int | None = None
) -> Policy:
    """An instance of the registered policy ``name`` for ``scenario``: the registry's
    ``defaults.policy_params[name]`` overridden by ``params`` (``seed`` default: the
    registry's)."""
    cls = registry.host.get("policies", name)
    seed = registry.config.defaults["seed"] if seed is None else seed
    given = params or {}
    params = {**registry.config.defaults["policy_params"].get(name, {}), **given}
    try:
        return cls(scenario, seed=seed, **params)
    except ParameterError as exc:
        if exc.parameter in given:
            raise
        raise registry.config.locate(exc, "defaults", "policy_params", name) from None
    except TypeError as exc:
        raise ParameterError(f"policy '{name}': bad parameters {params}: {exc}") from None


def choose_policy(
    registry, scenario: Scenario, policy: str | None = None, policy_file: str | Path | None = None
) -> tuple[Policy, list[int] | None, Scenario]:
    """The policy to run, the allowed actions (indices) and the scenario it plays.

    A policy file fixes its own action set; the run's actions must be among them, and only
    those are played. A policy given by name (default: the registry's) must not need fitting.
    """
    if policy_file is not None:
        return play_learned(load_policy(policy_file, registry)[0], scenario, policy_file)
    chosen = make_policy(registry, policy or registry.config.defaults["policy"], scenario)
    if chosen.needs_fitting:
        raise RlsegError(
            f"policy '{chosen.name}' must be learned first: give a learned policy file "
            "(--policy-file, or policy_file= in Python; `rlseg train-policy` learns one), a "
            "scene whose policy the models folder holds, or a policy that needs no fitting "
            "(fixed, random, max-confidence)"
        )
    return chosen, None, scenario


def play_learned(
    learned: Policy, scenario: Scenario, source: str | Path
) -> tuple[Policy, list[int], Scenario]:
    """A policy read from ``source`` made to order ``scenario``'s actions, which must be among
    its own: the policy, the allowed actions (indices) and the scenario it plays."""
    known = learned.scenario.actions
    unknown = [a for a in scenario.actions if a not in known]
    if unknown:
        raise RlsegError(
            f"{source}: policy was learned for actions {known}; it cannot order {unknown}"
        )
    allowed = [known.index(a) for a in scenario.actions]
    return learned, allowed, replace(scenario, actions=known, reward=learned.scenario.reward)


def allowed_actions(scenario: Scenario, allowed) -> list[int]:
    """The action indices a policy may order: ``allowed``, or all of the scenario's."""
    return list(range(scenario.k)) if allowed is None else list(allowed)


def evaluate(
    policy: Policy, observations: Sequence[Observation]
) -> tuple[np.ndarray, list[Episode]]:
    """Score curves ``(N, K + 1)`` of the policy (the background-only map's score, then the score
    after each action) and the final episodes."""
    curves, finals = [], []
    for obs in observations:
        episode = Episode(obs, policy.scenario)
        row = [episode.value]
        for a in policy.order(obs):
            episode.step(a)
            row.append(episode.value)
        curves.append(row)
        finals.append(episode)
    return np.asarray(curves, np.float64), finals


def save_policy(
    path: str | Path, policy: Policy, scene: str | None = None, extra: dict | None = None
) -> None:
    """Write a policy file (JSON, atomically)."""
    write_json(
        path,
        {
            "format": POLICY_FORMAT,
            "policy": policy.name,
            "scene": scene,
            "seed": policy.seed,
            "background": policy.scenario.background,
            "actions": policy.scenario.actions,
            "reward": policy.scenario.reward,
            "overlap": policy.scenario.overlap,
            "params": policy.params,
            "state": policy.state(),
            **(extra or {}),
        },
    )


def load_policy(
    path: str | Path, registry, actions: Sequence[str] | None = None
) -> tuple[Policy, dict]:
    """Read a policy file; with ``actions``, refuse a file made for a different action set."""
    path = Path(path)
    data = read_json(path, "policy file", ModelError)
    if not isinstance(data, dict) or data.get("format") != POLICY_FORMAT:
        raise ModelError(
            f"{path}: not a policy file (format "
            f"{data.get('format') if isinstance(data, dict) else None!r}, expected {POLICY_FORMAT})"
        )
    _check_policy_fields(path, data)
    if actions is not None and list(actions) != data["actions"]:
        raise ModelError(
            f"{path}: policy was learned for actions {data['actions']}, not {list(actions)}"
        )
    recorded = data.get("flip_average")
    if recorded is not None and not isinstance(recorded, bool):
        raise ModelError(f"{path}: key 'flip_average' must be true or false, got {recorded!r:.40}")
    keys = content_keys(data, "frame_keys", path)
    # an unknown policy is a plugin error, not a malformed file
    registry.host.get("policies", data["policy"])
    try:
        # files from before the overlap rule was recorded were learned with the paper's rule
        scenario = Scenario(
            data["background"],
            data["actions"],
            data.get("reward", "total"),
            data.get("overlap", "size_ratio"),
        )
        policy = make_policy(
            registry, data["policy"], scenario, data.get("params", {}), seed=data.get("seed", 0)
        )
        policy.load_state(data.get("state", {}))
    except (RlsegError, KeyError, TypeError, ValueError) as exc:
        raise ModelError(f"{path}: malformed policy file ({type(exc).__name__}: {exc})") from None
    policy.learned_flip_averaged, policy.learned_from = recorded, frozenset(keys)
    return policy, data


def _check_policy_fields(path: Path, data: dict) -> None:
    """Types of a policy file's fields; a wrong one is a :class:`ModelError` naming the key."""

    def names(key):
        value = data.get(key)
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise ModelError(f"{path}: key '{key}' must be a list of category names")

    names("background")
    names("actions")
    if not isinstance(data.get("policy"), str):
        raise ModelError(f"{path}: key 'policy' must be a policy name (string)")
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ModelError(f"{path}: key 'seed' must be a non-negative integer, got {seed!r:.40}")
    for key in ("params", "state"):
        if not isinstance(data.get(key, {}), dict):
            raise ModelError(f"{path}: key '{key}' must be an object")
