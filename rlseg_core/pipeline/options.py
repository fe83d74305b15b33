"""The choices of one segmentation run, checked once before any work starts."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rlseg_core.combine.canvas import DEFAULT_OVERLAP, OVERLAP_RULES
from rlseg_core.combine.scenario import DEFAULT_PRESENCE_THRESHOLD, check_presence_threshold
from rlseg_core.config.parameters import checked_parameters, choice, flag, integer, optional
from rlseg_core.errors import ParameterError


@dataclass(frozen=True)
class RunOptions:
    """What a run lays and how; every field is checked when the options are made.

    Attributes
    ----------
    models : path-like, optional
        Models folder (one subfolder per category, from ``rlseg train``); default: the NYUv2
        pack installed with rlseg.
    labels : str or list of str, optional
        Categories to lay, e.g. ``"wall,floor,chair"``, or ``"all"`` (every trained one);
        excludes ``scene``.
    scene : str, optional
        Lay the background and this scene's objects.
    policy : str, optional
        A registered policy by name (default: the models folder's learned policy of ``scene``,
        else ``fixed``).
    policy_file : path-like, optional
        A policy learned by ``rlseg train-policy``; excludes ``policy``.
    overlap : {"probability", "margin", "posterior", "size_ratio"}
        Who gets a region two laid masks cover (:mod:`rlseg_core.combine.canvas`).
    presence_threshold : float
        In ``[0, 1)``: components of a mask whose presence ``P(B | CC)`` is below it are not
        laid.
    fill : bool, optional
        Give the pixels no laid mask covers the most probable laid category. Default (None):
        when every trained category is laid (no ``labels`` and no ``scene``, or ``"all"``).
    flip_average : bool
        Average each category's unary with the left-right mirror's (twice the feature work).
    steps : int, optional
        Lay only the first ``steps`` objects.
    """

    models: str | Path | None = None
    labels: str | Sequence[str] | None = None
    scene: str | None = None
    policy: str | None = None
    policy_file: str | Path | None = None
    overlap: str = DEFAULT_OVERLAP
    presence_threshold: float = DEFAULT_PRESENCE_THRESHOLD
    fill: bool | None = None
    flip_average: bool = False
    steps: int | None = None

    def __post_init__(self):
        if self.labels is not None and self.scene is not None:
            raise ParameterError("give labels or a scene, not both", parameter="labels")
        if self.policy is not None and self.policy_file is not None:
            raise ParameterError("give a policy or a policy file, not both", parameter="policy")
        for name in ("scene", "policy"):
            value = getattr(self, name)
            if value is not None and not isinstance(value, str):
                raise ParameterError(
                    f"run option '{name}' must be a name, got {type(value).__name__}",
                    parameter=name,
                )
        try:
            check_presence_threshold(self.presence_threshold)
        except ParameterError as error:
            raise ParameterError(f"run option {error}", parameter="presence_threshold") from None
        given = {name: getattr(self, name) for name in CHECKED_OPTIONS}
        for name, value in checked_parameters("run options", given, CHECKED_OPTIONS).items():
            object.__setattr__(self, name, value)


#: The fields checked by a rule of :mod:`rlseg_core.config.parameters` (default, rule).
CHECKED_OPTIONS = {
    "overlap": (DEFAULT_OVERLAP, choice(OVERLAP_RULES)),
    "fill": (None, optional(flag())),
    "flip_average": (False, flag()),
    "steps": (None, optional(integer(0))),
}
