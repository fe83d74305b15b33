"""The scenario of a run: which categories are laid first as background, which are the
objects a policy orders, and the reward a learning step earns."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

from rlseg_core.combine.canvas import DEFAULT_OVERLAP, check_overlap_rule
from rlseg_core.errors import ParameterError, RlsegError

REWARDS = ("total", "improvement")

#: The presence threshold of every run unless it says otherwise: 0, every component is laid,
#: chosen by 2-fold validation over the 795 train frames
#: (``benchmarks/studies/combination_validation.py``; its row in ``docs/measured_choices.md``).
DEFAULT_PRESENCE_THRESHOLD = 0.0


@dataclass
class Scenario:
    """The background categories (laid first, in order) and the action set of an experiment.

    ``reward`` is what a step earns while learning: ``"improvement"`` (default), the change of the
    map's frequency-weighted Jaccard, or ``"total"``, the score itself as in the paper's MDP.
    The improvement is the default by validation (``docs/measured_choices.md``).
    ``overlap`` is the rule for a mask's overlap with laid regions
    (:data:`~rlseg_core.combine.canvas.OVERLAP_RULES`; the paper's segment-size ratio by default).
    ``presence_threshold`` in ``[0, 1)``: a mask's connected components whose presence
    ``P(B | CC)`` is below it are not laid (0: every component is).
    """

    background: list[str]
    actions: list[str]
    reward: str = "improvement"
    overlap: str = DEFAULT_OVERLAP
    presence_threshold: float = DEFAULT_PRESENCE_THRESHOLD
    names: list[str] = field(init=False)

    def __post_init__(self):
        check_overlap_rule(self.overlap)
        self.presence_threshold = check_presence_threshold(self.presence_threshold)
        if self.reward not in REWARDS:
            raise ParameterError(
                f"unknown reward '{self.reward}'; expected one of {', '.join(REWARDS)}"
            )
        overlap = set(self.background) & set(self.actions)
        if overlap:
            raise ParameterError(f"categories {sorted(overlap)} are both background and actions")
        if len(set(self.actions)) != len(self.actions):
            raise ParameterError("the action set lists a category twice")
        self.names = self.background + self.actions

    @property
    def k(self) -> int:
        """Number of actions."""
        return len(self.actions)

    def check(self, obs) -> None:
        """Refuse an observation without a mask for every category of the scenario."""
        missing = [n for n in self.names if n not in obs.masks]
        if missing:
            raise RlsegError(
                f"frame {obs.features.frame_id}: no segmentation for {', '.join(missing)}"
            )


def is_presence_threshold(value) -> bool:
    """Whether ``value`` is a number in ``[0, 1)`` (a presence threshold)."""
    return not isinstance(value, bool) and isinstance(value, (int, float)) and 0 <= value < 1


def check_presence_threshold(value) -> float:
    """``value`` as a float, refusing anything but a number in ``[0, 1)``."""
    if not is_presence_threshold(value):
        raise ParameterError(f"presence threshold must be a number in [0, 1), got {value!r}")
    return float(value)


def scenario_for(
    registry,
    names: Sequence[str],
    overlap: str = DEFAULT_OVERLAP,
    presence_threshold: float = DEFAULT_PRESENCE_THRESHOLD,
) -> Scenario:
    """The scenario laying ``names``: the registry's background categories among them first (in
    the registry's order), the others as actions (in the given order), overlaps resolved by
    ``overlap``, components below ``presence_threshold`` not laid."""
    background = [b for b in registry.background if b in names]
    return Scenario(
        background,
        [n for n in names if n not in background],
        overlap=overlap,
        presence_threshold=presence_threshold,
    )
