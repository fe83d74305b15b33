"""Built-in combination policies: lspi, fixed, random, oracle, optimal, max-confidence."""

from __future__ import annotations

import math

import numpy as np

from rlseg_core.combine.lspi import SETTINGS, LSPIParams, greedy, lspi
from rlseg_core.combine.mdp import Episode, Observation, block_size
from rlseg_core.combine.policy import Policy, allowed_actions
from rlseg_core.config.parameters import (
    MAX_MAGNITUDE,
    checked_parameters,
    choice,
    flag,
    integer,
    number,
    without_retired,
)
from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.plugin.spec import hookimpl


def _gt_present(obs: Observation, name: str) -> bool:
    return bool(obs.features.label_hist[:, obs.class_ids[name]].sum() > 0)


class FixedPolicy(Policy):
    """A fixed order: the scenario's action order (the registry lists each scene's objects by
    frequency, the paper's fixed order), or, with ``by_frequency``, the objects sorted by how
    many of the policy-training frames contain them."""

    name = "fixed"

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {"by_frequency": (False, flag())}

    def __init__(self, scenario, seed: int = 0, **params):
        super().__init__(scenario, seed)
        self.params = checked_parameters("fixed policy", params, self.PARAMETERS)
        self.ranking = list(range(scenario.k))

    def fit(self, observations):
        if self.params["by_frequency"] and observations:
            counts = [sum(_gt_present(o, a) for o in observations) for a in self.scenario.actions]
            self.ranking = sorted(range(self.scenario.k), key=lambda i: (-counts[i], i))
        return self

    def order(self, obs, allowed=None):
        keep = set(allowed_actions(self.scenario, allowed))
        return [i for i in self.ranking if i in keep]

    def state(self):
        return {"ranking": self.ranking}

    def load_state(self, state):
        ranking = state.get("ranking", self.ranking)
        if (
            not isinstance(ranking, list)
            or sorted(ranking) != list(range(self.scenario.k))
            or any(isinstance(i, bool) for i in ranking)
        ):
            raise ModelError(
                f"state 'ranking' must be a permutation of 0..{self.scenario.k - 1}, got "
                f"{ranking!r:.80}"
            )
        self.ranking = [int(i) for i in ranking]


class RandomPolicy(Policy):
    """A uniformly random order, seeded per frame."""

    name = "random"

    def order(self, obs, allowed=None):
        return [int(i) for i in self.rng(obs).permutation(allowed_actions(self.scenario, allowed))]


class OraclePolicy(FixedPolicy):
    """The objects present in the ground truth first (in the fixed order), then the others."""

    name = "oracle"
    needs_ground_truth = True

    def order(self, obs, allowed=None):
        base = super().order(obs, allowed)
        present = [i for i in base if _gt_present(obs, self.scenario.actions[i])]
        return present + [i for i in base if i not in present]


class MaxConfidencePolicy(Policy):
    """The most confident first: objects by decreasing presence probability ``P(B | O)``,
    as if every segmenter had been run (the calibration-dependent strategy the paper argues
    against)."""

    name = "max-confidence"

    def order(self, obs, allowed=None):
        idx = allowed_actions(self.scenario, allowed)
        return sorted(idx, key=lambda i: (-obs.present[self.scenario.actions[i]], i))


class OptimalPolicy(Policy):
    """The best order per image, by search over every permutation (needs the ground truth).

    ``objective="sum"`` maximises the sum of the map's scores over the steps (the area under
    the reward curve), ``"final"`` the score after the last action. Refuses more than
    ``max_actions`` actions (``K!`` orders) unless ``force``.
    """

    name = "optimal"
    needs_ground_truth = True

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "objective": ("sum", choice(("sum", "final"))),
        "max_actions": (7, integer(1)),
        "force": (False, flag()),
    }

    def __init__(self, scenario, seed: int = 0, **params):
        super().__init__(scenario, seed)
        self.params = checked_parameters("optimal policy", params, self.PARAMETERS)
        max_actions = self.params["max_actions"]
        if scenario.k > max_actions and not self.params["force"]:
            raise ParameterError(
                f"optimal policy: {scenario.k} actions means {math.factorial(scenario.k)} orders "
                f"per image; refusing more than {max_actions} actions (choose fewer with --labels, "
                f"or construct OptimalPolicy(..., force=True) from Python)"
            )

    def order(self, obs, allowed=None):
        idx = allowed_actions(self.scenario, allowed)
        final_only = self.params["objective"] == "final"
        best: list = [-np.inf, []]

        def search(episode: Episode, gained: float, remaining: list[int]):
            if not remaining:
                score = episode.value if final_only else gained
                if score > best[0] + 1e-12:
                    best[0], best[1] = score, list(episode.taken)
                return
            for a in remaining:
                child = episode.fork()
                child.step(a)
                search(child, gained + child.value, [r for r in remaining if r != a])

        search(Episode(obs, self.scenario), 0.0, idx)
        return best[1]


class LSPIPolicy(Policy):
    """The policy learned by least-squares policy iteration over the block state features.

    Parameters are the fields of :class:`rlseg_core.combine.lspi.LSPIParams`, plus
    ``test_epsilon``: the chance of a random action at test time (the paper uses 0.005; 0 is
    greedy).
    """

    name = "lspi"
    needs_fitting = True

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        **SETTINGS,
        "test_epsilon": (0.0, number(0, 1)),
    }

    #: Parameters of earlier versions, measured no better and removed, with the value that
    #: behaves as this version does (see :func:`~rlseg_core.config.parameters.without_retired`).
    RETIRED = {"keep_best": False, "select_bias": False, "bias": False}

    def __init__(self, scenario, seed: int = 0, **params):
        super().__init__(scenario, seed)
        params = without_retired("lspi policy", params, self.RETIRED)
        self.params = checked_parameters("lspi policy", params, self.PARAMETERS)
        self.weights = np.zeros(scenario.k * block_size(scenario.k))
        self.history: list[dict] = []

    def fit(self, observations):
        if not observations:
            raise RlsegError("lspi policy: no training frames")
        settings = LSPIParams(**{k: self.params[k] for k in SETTINGS})
        result = lspi(observations, self.scenario, np.random.default_rng(self.seed), settings)
        self.weights, self.history, self.converged = (
            result.weights,
            result.history,
            result.converged,
        )
        return self

    def order(self, obs, allowed=None):
        idx = allowed_actions(self.scenario, allowed)
        rng = self.rng(obs)
        taken: list[int] = []
        while len(taken) < len(idx):
            left = [i for i in idx if i not in taken]
            if rng.random() < self.params["test_epsilon"]:
                taken.append(int(rng.choice(left)))
            else:
                taken.append(greedy(self.weights, obs, self.scenario, taken, idx))
        return taken

    def state(self):
        return {"weights": self.weights.tolist(), "history": self.history}

    def load_state(self, state):
        raw = state.get("weights")
        if not isinstance(raw, list) or not all(
            isinstance(v, (int, float)) and not isinstance(v, bool) for v in raw
        ):
            raise ModelError(f"state 'weights' must be a flat list of {self.weights.size} numbers")
        weights = np.asarray(raw, np.float64)
        if weights.shape != self.weights.shape:
            raise ModelError(
                f"state 'weights' has {weights.size} numbers, expected {self.weights.size} for "
                f"{self.scenario.k} actions"
            )
        if not (np.abs(weights) <= MAX_MAGNITUDE).all():
            raise ModelError(f"state 'weights' must be numbers within +-{MAX_MAGNITUDE:g}")
        history = state.get("history", [])
        self.weights, self.history = weights, history if isinstance(history, list) else []


@hookimpl
def rlseg_register_policies(register):
    for cls in (
        LSPIPolicy,
        FixedPolicy,
        RandomPolicy,
        OraclePolicy,
        OptimalPolicy,
        MaxConfidencePolicy,
    ):
        register(cls.name, cls)
