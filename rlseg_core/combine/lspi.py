"""Least-squares policy iteration (Lagoudakis & Parr, 2003) over combination episodes.

Each iteration draws fresh samples ``(s, a, r, s')`` by playing every training image with an
epsilon-greedy version of the current policy (epsilon decaying over iterations), then solves
LSTDQ for the weights of ``Q(s, a) = w . psi(s, a)``::

    C = ridge * I + sum psi(s, a) (psi(s, a) - gamma psi(s', pi(s')))^T,   b = sum psi(s, a) r,   w
    = C^-1 b

and stops after ``iterations`` or when the weights change by less than ``tol`` (relative).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from rlseg_core.combine.mdp import (
    Episode,
    Observation,
    Scenario,
    block_features,
    block_size,
)
from rlseg_core.config.parameters import dataclass_table, integer, number


@dataclass
class LSPIResult:
    """Learned weights and the per-iteration history (weight change, mean episode return,
    epsilon)."""

    weights: np.ndarray
    history: list[dict] = field(default_factory=list)
    converged: bool = False


def q_values(
    weights: np.ndarray,
    obs: Observation,
    scenario: Scenario,
    taken: Sequence[int],
    allowed: Sequence[int],
) -> np.ndarray:
    """``Q(s, a)`` of each allowed, untaken action (``-inf`` elsewhere)."""
    q = np.full(scenario.k, -np.inf)
    for a in allowed:
        if a not in taken:
            q[a] = weights @ block_features(obs, scenario, taken, a)
    return q


def greedy(weights, obs, scenario, taken, allowed) -> int:
    """The action of largest Q (lowest index on ties)."""
    return int(np.argmax(q_values(weights, obs, scenario, taken, allowed)))


def collect_samples(
    observations: Sequence[Observation],
    scenario: Scenario,
    w: np.ndarray,
    eps: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[float]]:
    """Play every observation epsilon-greedily under ``w``: the transitions' ``psi(s, a)``, rewards
    and ``psi(s', pi(s'))`` (zero after the last action), and each episode's return."""
    k = scenario.k
    everything = list(range(k))
    dim = k * block_size(k)
    phis, rewards, nexts, returns = [], [], [], []
    for obs in observations:
        episode = Episode(obs, scenario)
        total = 0.0
        while episode.available:
            taken = list(episode.taken)
            a = (
                int(rng.choice(episode.available))
                if rng.random() < eps
                else greedy(w, obs, scenario, taken, everything)
            )
            phis.append(block_features(obs, scenario, taken, a))
            r = episode.step(a)
            total += r
            rewards.append(r)
            if episode.available:
                best = greedy(w, obs, scenario, episode.taken, everything)
                nexts.append(block_features(obs, scenario, episode.taken, best))
            else:
                nexts.append(np.zeros(dim))
        returns.append(total)
    if not phis:
        return np.zeros((0, dim)), np.zeros(0), np.zeros((0, dim)), returns
    return np.asarray(phis), np.asarray(rewards, np.float64), np.asarray(nexts), returns


def lstdq(
    phi: np.ndarray, reward: np.ndarray, nxt: np.ndarray, gamma: float, ridge: float
) -> np.ndarray:
    """LSTDQ: the weights ``w`` of the projected Bellman fixed point
    ``Phi^T (r + gamma Phi' w - Phi w) = ridge w`` over the samples.

    The products run on one BLAS thread, so the weights do not depend on how many threads the
    process (a local job or a cluster worker) gives BLAS: multi-threaded sums round differently.
    """
    with _blas_controller().limit(limits=1, user_api="blas"):
        A = ridge * np.eye(phi.shape[1]) + phi.T @ (phi - gamma * nxt)
        return np.linalg.solve(A, phi.T @ reward)


@lru_cache(maxsize=1)
def _blas_controller():
    """The process's thread-pool controller (inspecting the loaded libraries once)."""
    from threadpoolctl import ThreadpoolController

    return ThreadpoolController()


@dataclass(frozen=True)
class LSPIParams:
    """Settings of :func:`lspi`.

    Attributes
    ----------
    gamma : float
        Discount. With the ``improvement`` reward and ``gamma = 1`` the return is the final
        score; smaller values favour early gains, i.e. a larger area under the reward curve.
    iterations : int
        At most this many policy iterations.
    epsilon, epsilon_decay : float
        Exploration at iteration ``i`` is ``epsilon * epsilon_decay**i``.
    ridge : float
        Ridge added to the LSTDQ matrix.
    tol : float
        Stop when the weights change by less than this (relative).
    """

    gamma: float = 0.5
    iterations: int = 10
    epsilon: float = 0.5
    epsilon_decay: float = 0.6
    ridge: float = 1e-3
    tol: float = 1e-3


#: What each :class:`LSPIParams` setting accepts.
SETTING_RULES = {
    "gamma": number(0, 1),
    "iterations": integer(1),
    "epsilon": number(0, 1),
    "epsilon_decay": number(0, 1),
    "ridge": number(0),
    "tol": number(0),
}

#: Every :class:`LSPIParams` setting with its default and what it accepts.
SETTINGS = dataclass_table(LSPIParams, SETTING_RULES)


def lspi(
    observations: Sequence[Observation],
    scenario: Scenario,
    rng: np.random.Generator,
    params: LSPIParams = LSPIParams(),
) -> LSPIResult:
    """Learn ``Q`` weights for ``scenario`` from labelled observations (the reward needs their
    ground truth), drawing exploration from ``rng``."""
    gamma = params.gamma
    iterations, epsilon, epsilon_decay = params.iterations, params.epsilon, params.epsilon_decay
    ridge, tol = params.ridge, params.tol
    w = np.zeros(scenario.k * block_size(scenario.k))
    result = LSPIResult(w)
    for it in range(iterations):
        eps = epsilon * epsilon_decay**it
        phi, reward, nxt, returns = collect_samples(observations, scenario, w, eps, rng)
        w_new = lstdq(phi, reward, nxt, gamma, ridge)
        change = float(np.linalg.norm(w_new - w) / max(np.linalg.norm(w_new), 1e-12))
        w = w_new
        record = {
            "iteration": it,
            "epsilon": eps,
            "weight_change": change,
            "mean_return": float(np.mean(returns)) if returns else 0.0,
        }
        result.history.append(record)
        if change < tol:
            result.converged = True
            break
    result.weights = w
    return result
