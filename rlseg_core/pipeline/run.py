"""A run resolved once: the categories of the user's choice, their loaded models, the policy
that orders them, and the one place where features become observations and a policy lays them.

Without a models folder the installed pack is used; without a policy, or with the name of the
policy the models folder learned for the scene (``policies/<scene>.json``, e.g. ``lspi``), that
learned policy, or else the ``fixed`` order, which for a label subset lays the objects found in
the most training frames first (when the models folder is a pack that records it) and otherwise
in the order given.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

from rlseg_core.combine.mdp import Episode, Observation, observe
from rlseg_core.combine.play import play_policy
from rlseg_core.combine.policy import Policy, choose_policy, load_policy, play_learned
from rlseg_core.combine.scenario import Scenario, scenario_for
from rlseg_core.config.registry import Registry, asks_for_every
from rlseg_core.io.dataset import Dataset
from rlseg_core.parallel import parallel_map
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.pipeline.options import RunOptions
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.regions.features import FeatureExtractor, FrameFeatures, with_mirrors
from rlseg_core.segmenter.label_space import registry_with_label_space
from rlseg_core.segmenter.loading import load_models, trained_categories
from rlseg_core.segmenter.pack import models_folder, read_pack, scene_policy_file


@dataclass
class Run:
    """The resolved choices of one run (made by :func:`prepare_run`).

    Attributes
    ----------
    registry : Registry
    extractor : FeatureExtractor
        The features the models were trained on.
    options : RunOptions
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
        ``"all"``): its map is then filled by default, while a subset's or a scene's leaves
        the regions no mask covers unlabelled ("none of these").
    """

    registry: Registry
    extractor: FeatureExtractor
    options: RunOptions
    models_dir: Path
    scenario: Scenario
    models: dict
    policy: Policy
    allowed: list[int] | None
    played: Scenario
    complete: bool

    def fill(self, fill: bool | None = None) -> bool:
        """Whether to fill the regions no mask covers: ``fill``, else the options', else
        whether the run is :attr:`complete`."""
        fill = self.options.fill if fill is None else fill
        return self.complete if fill is None else bool(fill)

    def scored_class_ids(self) -> list[int]:
        """The classes its map is scored on: every class of the label space for a complete run
        (a class without a model scores 0, as in a 40-class table), else the chosen
        categories' classes."""
        if self.complete:
            return list(range(1, len(self.registry.class_names) + 1))
        return [self.registry.category(name).class_id for name in self.scenario.names]

    def cache(self, folder: str | Path | None = None) -> FeatureCache:
        """The feature cache in ``folder`` (default: the registry's ``cache_dir``)."""
        return FeatureCache(folder or _cache_dir(self.registry), self.extractor)

    def features(
        self, dataset: Dataset, cache: FeatureCache, jobs: int = 1
    ) -> tuple[list[FrameFeatures], list[FrameFeatures] | None]:
        """The features of ``dataset``'s frames (computed where ``cache`` lacks them) and, for a
        flip-averaged run, of their left-right mirrors (else None)."""
        features = cache.load_all(dataset, jobs=jobs)
        mirrors = (
            cache.load_all(dataset.mirrored(), jobs=jobs) if self.options.flip_average else None
        )
        return features, mirrors

    def observe(self, features: FrameFeatures, mirror: FrameFeatures | None = None) -> Observation:
        """Every model of the played scenario on one frame (and its mirror)."""
        return observe(features, self.models, mirror)

    def observe_all(
        self,
        frames: Sequence[FrameFeatures],
        mirrors: Sequence[FrameFeatures] | None = None,
        jobs: int = 1,
    ) -> list[Observation]:
        """:meth:`observe` on every frame, in parallel through joblib."""
        return observe_frames(frames, self.models, jobs=jobs, mirrors=mirrors)

    def play(
        self,
        obs: Observation,
        steps: int | None = None,
        fill: bool | None = None,
        on_step=None,
    ) -> tuple[Episode, list[str]]:
        """Lay the background and the policy's objects on one observation: the episode and
        the objects in the order laid. ``steps`` and ``fill`` (None: the options') as in
        :class:`RunOptions`; ``on_step(episode)`` is called after each object."""
        steps = self.options.steps if steps is None else steps
        return play_policy(
            obs, self.policy, self.played, self.allowed, steps, on_step, self.fill(fill)
        )


def feature_cache(registry: Registry, folder: str | Path | None = None) -> FeatureCache:
    """The cache of the registry's features in ``folder`` (default: its ``cache_dir``)."""
    return FeatureCache(folder or _cache_dir(registry), make_extractor(registry))


def _cache_dir(registry: Registry) -> str:
    return registry.config.defaults["cache_dir"]


def prepare_run(
    options: RunOptions | None = None, registry: Registry | str | Path | None = None
) -> Run:
    """Resolve the categories, models and policy of a run (see the module docstring).

    Parameters
    ----------
    options : RunOptions, optional
        Default: every trained category of the installed pack, its default policy.
    registry : Registry or path, optional
        Default: ``$RLSEG_REGISTRY`` or the built-in registry.
    """
    options = options or RunOptions()
    if not isinstance(registry, Registry):
        registry = Registry(registry)
    folder = models_folder(options.models)
    trained = trained_categories(folder, required=True)
    registry = registry_with_label_space(registry, folder)
    extractor = make_extractor(registry)
    names = registry.choose(options.labels, options.scene, trained=trained)
    pack = read_pack(folder)
    if options.scene is None and pack is not None:
        frames = pack.class_frames
        background = set(registry.background)
        objects = sorted((n for n in names if n not in background), key=lambda n: -frames.get(n, 0))
        names = [n for n in names if n in background] + objects
    scenario = scenario_for(registry, names, options.overlap, options.presence_threshold)
    stored = None if options.policy_file is not None else _scene_policy(registry, folder, options)
    if stored is not None:
        chosen, allowed, played = play_learned(stored[0], scenario, stored[1])
    else:
        policy = options.policy
        if policy is None and options.policy_file is None:
            policy = "fixed"
        chosen, allowed, played = choose_policy(registry, scenario, policy, options.policy_file)
    _warn_flip_mismatch(chosen, options.flip_average)
    # a learned policy's state holds the masks of all its actions, also those it may not lay
    loaded = load_models(registry, folder, played.names, extractor)
    complete = options.scene is None and (options.labels is None or asks_for_every(options.labels))
    return Run(
        registry, extractor, options, folder, scenario, loaded, chosen, allowed, played, complete
    )


def _warn_flip_mismatch(policy: Policy, flip_average: bool) -> None:
    """Warn when a learned policy's file records masks flip-averaged otherwise than the run's."""
    learned = policy.learned_flip_averaged
    if learned is not None and learned != flip_average:
        warnings.warn(
            f"policy '{policy.name}' learned from {'flip-averaged' if learned else 'plain'} "
            f"masks, but this run segments {'flip-averaged' if flip_average else 'plain'} ones "
            "(--flip-average, flip_average=)",
            stacklevel=3,
        )


def _scene_policy(registry, folder: Path, options: RunOptions):
    """``(policy, file)`` of the policy the models folder learned for the options' scene when
    they ask for no policy or for that file's learned policy by name, else None (the file is
    read once)."""
    policy = options.policy
    learned = scene_policy_file(folder, options.scene)
    if learned is None or (
        policy is not None and not registry.host.get("policies", policy).needs_fitting
    ):
        return None
    stored, data = load_policy(learned, registry)
    return (stored, learned) if policy is None or data["policy"] == policy else None


class _Observe:
    """Picklable job: the observation of a frame (and its mirror, or None) under the models."""

    def __init__(self, models):
        self.models = models

    def __call__(self, pair: tuple[FrameFeatures, FrameFeatures | None]) -> Observation:
        return observe(pair[0], self.models, pair[1])


def observe_frames(
    frames: Sequence[FrameFeatures],
    models: dict,
    jobs: int = 1,
    progress: bool = True,
    mirrors: Sequence[FrameFeatures] | None = None,
) -> list[Observation]:
    """Run every model on every frame (in parallel through joblib); with ``mirrors`` (the
    features of each frame's left-right mirror, in the same order), flip-averaged (see
    :func:`~rlseg_core.combine.mdp.observe`)."""
    pairs = with_mirrors(frames, mirrors)
    return parallel_map(_Observe(models), pairs, jobs=jobs, desc="segmenting", progress=progress)
