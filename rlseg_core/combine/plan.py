"""What a segmentation run lays and how: the categories of the user's choice, their loaded
models and the policy that orders them, resolved once for the API and the command line.

Without a models folder the installed pack is used; without a policy, or with the name of the
policy the models folder learned for the scene (``policies/<scene>.json``, e.g. ``lspi``), that
learned policy, or else the ``fixed`` order, which
for a label subset lays the objects found in the most training frames first (when the models
folder is a pack that records it) and otherwise in the order given.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rlseg_core.combine.canvas import DEFAULT_OVERLAP
from rlseg_core.combine.policy import Policy, choose_policy, load_policy, play_learned
from rlseg_core.combine.scenario import DEFAULT_PRESENCE_THRESHOLD, Scenario, scenario_for
from rlseg_core.config.registry import asks_for_every
from rlseg_core.errors import ParameterError
from rlseg_core.io.pack import models_folder, read_pack, scene_policy_file
from rlseg_core.segmenter.training import load_models, trained_categories


@dataclass
class RunPlan:
    """Resolved choices of one run.

    Attributes
    ----------
    models_dir : Path
    scenario : Scenario
        The background and the objects chosen.
    models : dict of str to segmenter
        The models of the scenario the policy plays (a learned policy's whole action set,
        whose masks its state holds, also of the actions the run may not lay).
    policy : Policy
    allowed : list of int or None
        Indices of the played actions a learned policy may take (None: all).
    played : Scenario
        The scenario the policy plays (a policy file's own action set).
    complete : bool
        Whether the run lays every trained category (no label subset or scene, or the labels
        ``"all"``): its map is then complete by default, the regions no mask covers filled
        (:meth:`~rlseg_core.combine.mdp.Episode.fill_leftovers`), while a subset's or a
        scene's leaves them unlabelled ("none of these").
    """

    models_dir: Path
    scenario: Scenario
    models: dict
    policy: Policy
    allowed: list[int] | None
    played: Scenario
    complete: bool

    def scored_class_ids(self, registry) -> list[int]:
        """The classes its map is scored on: every class of the label space for a run laying
        every trained category (a class without a model scores 0, as in a 40-class table),
        else the chosen categories' classes."""
        if self.complete:
            return list(range(1, len(registry.class_names) + 1))
        return [registry.category(name).class_id for name in self.scenario.names]


def plan_run(
    registry,
    extractor,
    models: str | Path | None = None,
    labels: str | Sequence[str] | None = None,
    scene: str | None = None,
    policy: str | None = None,
    policy_file: str | Path | None = None,
    overlap: str = DEFAULT_OVERLAP,
    presence_threshold: float = DEFAULT_PRESENCE_THRESHOLD,
    flip_average: bool = False,
) -> RunPlan:
    """Resolve the categories, models and policy of a run (see the module docstring); masks'
    overlaps are resolved by ``overlap`` (:data:`~rlseg_core.combine.canvas.OVERLAP_RULES`),
    and their components whose presence ``P(B | CC)`` is below ``presence_threshold`` are not
    laid. A learned policy whose file records masks flip-averaged otherwise than the run's
    (``flip_average``) is used with a warning."""
    if labels is not None and scene is not None:
        raise ParameterError("give labels or a scene, not both")
    if policy is not None and policy_file is not None:
        raise ParameterError("give a policy or a policy file, not both")
    folder = models_folder(models)
    names = registry.choose(labels, scene, trained=trained_categories(folder, required=True))
    pack = read_pack(folder)
    if scene is None and pack is not None:
        frames = pack.class_frames
        background = set(registry.background)
        objects = sorted((n for n in names if n not in background), key=lambda n: -frames.get(n, 0))
        names = [n for n in names if n in background] + objects
    scenario = scenario_for(registry, names, overlap, presence_threshold)
    stored = _scene_policy(registry, folder, scene, policy) if policy_file is None else None
    if stored is not None:
        chosen, allowed, played = play_learned(stored[0], scenario, stored[1])
    else:
        if policy is None and policy_file is None:
            policy = "fixed"
        chosen, allowed, played = choose_policy(registry, scenario, policy, policy_file)
    learned = chosen.learned_flip_averaged
    if learned is not None and learned != bool(flip_average):
        warnings.warn(
            f"policy '{chosen.name}' learned from {'flip-averaged' if learned else 'plain'} "
            f"masks, but this run segments {'flip-averaged' if flip_average else 'plain'} ones "
            "(--flip-average, flip_average=)",
            stacklevel=2,
        )
    # a learned policy's state holds the masks of all its actions, also those it may not lay
    loaded = load_models(registry, folder, played.names, extractor)
    complete = scene is None and (labels is None or asks_for_every(labels))
    return RunPlan(folder, scenario, loaded, chosen, allowed, played, complete)


def _scene_policy(registry, folder: Path, scene: str | None, policy: str | None):
    """``(policy, file)`` of the policy the models folder learned for ``scene`` when the run
    asks for no policy or for that file's learned policy by name, else None (the file is read
    once)."""
    learned = scene_policy_file(folder, scene)
    if learned is None or (
        policy is not None and not registry.host.get("policies", policy).needs_fitting
    ):
        return None
    stored, data = load_policy(learned, registry)
    return (stored, learned) if policy is None or data["policy"] == policy else None


def chosen_fill(fill: bool | None, complete: bool) -> bool:
    """Whether to fill the regions no mask covers: ``fill``, or by default (None) when the run
    lays every trained category (``complete``, see :class:`RunPlan`)."""
    return complete if fill is None else bool(fill)
