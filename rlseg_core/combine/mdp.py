"""The MDP of sequential combination: observations, episodes, rewards and state features.

An episode is one image. The state holds the presence probabilities ``P(B_i | O)`` of the
``K`` actions (objects) and the set ``O`` of actions taken; an action adds one object's mask
(no repeats). ``P(B_i | O)`` is the presence classifier's ``P(B_i | CC)`` maximised over the
mask's components once ``i`` has been taken, and its prior ``P(B_i^prior)`` before.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from rlseg_core.combine.canvas import Canvas
from rlseg_core.combine.scenario import Scenario
from rlseg_core.errors import RlsegError
from rlseg_core.metrics import frequency_weighted_jaccard
from rlseg_core.regions.features import FrameFeatures
from rlseg_core.regions.reductions import components
from rlseg_core.segmenter.crf import shift_probability
from rlseg_core.segmenter.loading import segment_frame


@dataclass
class Observation:
    """What the binary segmenters say about one frame, per category name."""

    features: FrameFeatures
    masks: dict[str, np.ndarray]
    probs: dict[str, np.ndarray]
    prior: dict[str, float]
    present: dict[str, float]
    class_ids: dict[str, int]
    shifts: dict[str, float] | None = None
    """Per category, the model's learned shift of its decision threshold (its
    ``decision_shift``, in logits), by which the ``"margin"`` overlap rule shifts ``probs``;
    None: no shift."""
    posteriors: dict[str, np.ndarray] | None = None
    """Per category, the ``(R,)`` share of each region's pixels the model expects to be the
    category (its ``posterior`` of ``probs``), which the ``"posterior"`` overlap rule compares;
    None, or a category missing: its ``probs``."""
    component_presence: dict[str, np.ndarray] | None = None
    """Per category, the ``(R,)`` presence ``P(B | CC)`` of the mask's component each region
    lies in (0 outside the mask), which a scenario's ``presence_threshold`` compares; None, or
    a category missing: every component is laid."""

    def scores(self, name: str, overlap: str) -> np.ndarray:
        """The ``(R,)`` scores of category ``name`` that the ``overlap`` rule compares."""
        if overlap == "margin" and self.shifts is not None:
            return shift_probability(self.probs[name], self.shifts[name])
        if overlap == "posterior" and self.posteriors and name in self.posteriors:
            return self.posteriors[name]
        return self.probs[name]

    def laid_mask(self, name: str, presence_threshold: float = 0.0) -> np.ndarray:
        """The ``(R,)`` mask of category ``name`` without its components whose presence
        ``P(B | CC)`` is below ``presence_threshold``."""
        mask = self.masks[name]
        if presence_threshold <= 0 or name not in (self.component_presence or {}):
            return mask
        return mask & (self.component_presence[name] >= presence_threshold)


def observe(
    features: FrameFeatures, models: dict, mirror: FrameFeatures | None = None
) -> Observation:
    """Run every model (unary, CRF, presence) on one frame's features; with ``mirror``, the
    features of the frame's left-right mirror, each unary is averaged with the mirror's (flip
    averaging)."""
    masks, probs, prior, present, ids, shifts, posteriors = {}, {}, {}, {}, {}, {}, {}
    component_presence = {}
    for name, model in models.items():
        mask, prob = segment_frame(name, model, features, mirror)
        p = model.presence(features, mask, prob)
        masks[name], probs[name], prior[name], present[name] = mask, prob, p["prior"], p["present"]
        component_presence[name] = region_presence(features, mask, p["components"])
        ids[name] = model.category.class_id
        shifts[name] = float(getattr(model, "decision_shift", 0.0))
        if hasattr(model, "posterior"):
            posteriors[name] = model.posterior(prob)
    return Observation(
        features, masks, probs, prior, present, ids, shifts, posteriors, component_presence
    )


def region_presence(features: FrameFeatures, mask: np.ndarray, per_component) -> np.ndarray:
    """``(R,)`` presence of the component of ``mask`` each region lies in (0 outside it), from
    the presence of each component (in :func:`components`' numbering)."""
    comp = components(features, mask)
    per = np.asarray(per_component, np.float64)
    if per.size != comp.max() + 1:
        raise RlsegError(
            f"frame {features.frame_id}: {per.size} component presences for "
            f"{comp.max() + 1} components"
        )
    out = np.zeros(comp.size, np.float64)
    inside = comp >= 0
    out[inside] = per[comp[inside]]
    return out


def binary_entropy(p: np.ndarray) -> np.ndarray:
    """Entropy in bits of Bernoulli(p)."""
    p = np.clip(p, 1e-9, 1 - 1e-9)
    return -(p * np.log2(p) + (1 - p) * np.log2(1 - p))


def belief(obs: Observation, scenario: Scenario, taken: Sequence[int]) -> np.ndarray:
    """``P(B_i | O)`` of each action: the observed presence if taken, else the prior."""
    p = np.array([obs.prior[a] for a in scenario.actions], np.float64)
    for i in taken:
        p[i] = obs.present[scenario.actions[i]]
    return p


def block_size(k: int) -> int:
    """Length of one action block: ``1 + 2K``."""
    return 1 + 2 * k


def block_features(
    obs: Observation, scenario: Scenario, taken: Sequence[int], action: int
) -> np.ndarray:
    """The paper's block featurisation ``psi(s, a)`` of size ``K (1 + 2K)``.

    Block ``a`` holds ``[P(B_a prior), P(B_1|O)..P(B_K|O), U(B_1|O)..U(B_K|O)]`` (``U`` the
    binary entropy); every other block is zero.
    """
    k = scenario.k
    p = belief(obs, scenario, taken)
    size = block_size(k)
    psi = np.zeros(k * size)
    start = action * size
    psi[start] = obs.prior[scenario.actions[action]]
    psi[start + 1 : start + 1 + k] = p
    psi[start + 1 + k : start + 1 + 2 * k] = binary_entropy(p)
    return psi


class Episode:
    """One image played step by step: lays the background, then one action at a time."""

    def __init__(self, obs: Observation, scenario: Scenario):
        scenario.check(obs)
        self.obs, self.scenario = obs, scenario
        self.canvas = Canvas(obs.features, scenario.overlap)
        for name in scenario.background:
            self._lay(name)
        self.class_ids = [obs.class_ids[n] for n in scenario.background]
        self.taken: list[int] = []
        self.value = self._score() if obs.features.label_hist is not None else 0.0

    def _lay(self, name: str) -> None:
        """Lay category ``name``'s mask (its components at least the scenario's presence
        threshold) under the scenario's overlap rule."""
        self.canvas.add(
            self.obs.class_ids[name],
            self.obs.laid_mask(name, self.scenario.presence_threshold),
            self.obs.scores(name, self.scenario.overlap),
        )

    def _score(self) -> float:
        return frequency_weighted_jaccard(self.obs.features, self.canvas.label, self.class_ids)

    def fork(self) -> Episode:
        """An independent copy of the episode in its current state."""
        twin = Episode.__new__(Episode)
        twin.obs, twin.scenario, twin.canvas = self.obs, self.scenario, self.canvas.fork()
        twin.class_ids, twin.taken, twin.value = list(self.class_ids), list(self.taken), self.value
        return twin

    @property
    def laid_names(self) -> list[str]:
        """The categories laid so far, in the order laid (the background first)."""
        return self.scenario.background + [self.scenario.actions[a] for a in self.taken]

    @property
    def available(self) -> list[int]:
        return [i for i in range(self.scenario.k) if i not in self.taken]

    def step(self, action: int, scored: bool = True) -> float:
        """Take ``action``; return the reward (the map's score, or its improvement)."""
        if action in self.taken:
            raise RlsegError(f"action {self.scenario.actions[action]!r} was already taken")
        name = self.scenario.actions[action]
        self._lay(name)
        self.class_ids.append(self.obs.class_ids[name])
        self.taken.append(action)
        if not scored:
            return 0.0
        previous, self.value = self.value, self._score()
        return self.value if self.scenario.reward == "total" else self.value - previous

    def fill_leftovers(self) -> None:
        """Label the regions no laid mask covers with the most probable laid category, for a
        complete map (as a 40-class evaluation wants); re-scores the episode if labelled."""
        names = self.laid_names
        self.canvas.fill(
            [self.obs.class_ids[n] for n in names],
            [self.obs.scores(n, self.scenario.overlap) for n in names],
        )
        if self.obs.features.label_hist is not None:
            self.value = self._score()
