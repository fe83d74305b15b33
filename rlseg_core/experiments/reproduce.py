"""The paper's experiments end to end, as resumable steps writing plots, tables and a report.

Steps, each recorded under ``OUT/steps/<name>.json`` and skipped when already done with the
same inputs: ``features`` (cache every frame), ``models`` (train every needed category on
the train split, reusing up-to-date model folders), ``scene-<s>`` (k-fold cross-validation
of every policy on the scene's test frames), ``control-I``/``control-II`` (the living-room
control sets), ``optimal`` (every order of the most frequent living-room objects), then
the figures, ``jaccard.md``/``.csv``, ``results.json`` and ``report.md``.
"""

from __future__ import annotations

import functools
import hashlib
import json
import logging
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rlseg_core.combine.canvas import DEFAULT_OVERLAP
from rlseg_core.combine.policy import evaluate, make_policy
from rlseg_core.combine.scenario import DEFAULT_PRESENCE_THRESHOLD, Scenario, scenario_for
from rlseg_core.errors import ParameterError, RlsegError
from rlseg_core.experiments.paper import CONTROL_OBJECTS, CONTROL_PAIRS
from rlseg_core.experiments.report import write_report
from rlseg_core.io.atomic import foreign_entries, write_json
from rlseg_core.io.dataset import Dataset, shown_path
from rlseg_core.metrics import (
    class_iou,
    class_jaccard_counts,
    region_confusion,
    summed_confusion,
)
from rlseg_core.pipeline.run import feature_cache, observe_frames
from rlseg_core.segmenter.loading import load_models, make_segmenter
from rlseg_core.segmenter.pack import installed_pack_path
from rlseg_core.training.categories import train_categories, trainable_categories
from rlseg_core.training.cross_fit import (
    CROSS_FIT_FOLDS,
    cross_fitted_observations,
    kfold_frames,
    observing_all,
)
from rlseg_core.training.scenes import cross_validate
from rlseg_core.version import __version__

log = logging.getLogger(__name__)


#: The folders a run makes in its output folder before its first step is recorded.
RUN_FOLDERS = ("cache", "models", "fold-models", "steps")


def check_output_folder(out: Path) -> None:
    """Refuse an output folder holding anything but an earlier run (which is resumed), so that
    a report never lands in, or overwrites the files of, a folder of other things."""
    other = foreign_entries(out, lambda e: e.name in RUN_FOLDERS, "the report is written")
    if other and not (out / "steps").is_dir():
        raise RlsegError(
            f"{out}: holds {other[0]!r} and no earlier run (steps/); give a new or empty "
            "folder, or an earlier run's to resume it"
        )


@dataclass
class ReproduceConfig:
    """What to run. The defaults are the paper's protocol, except ``overlap``, the combination's
    rule for overlapping masks: :data:`~rlseg_core.combine.canvas.DEFAULT_OVERLAP`, chosen by
    validation on the train frames (``"size_ratio"`` is the paper's), and ``policy_frames``,
    what the policies learn from. The paper's is ``"scene"``, the other folds of the scene's
    test frames (train frames have no scene type), a few dozen frames in most scenes; the
    default, ``"cross-fitted"``, is every train frame as observed by models trained on the other
    ``cross_fit_folds`` folds of the train frames, the choice of validation on the train frames
    (``docs/measured_choices.md``); ``"train"`` is every train frame as observed by the models
    trained on them."""

    scenes: list[str] | None = None
    folds: int = 3
    policies: list[str] = field(
        default_factory=lambda: ["lspi", "fixed", "random", "oracle", "max-confidence"]
    )
    control_sets: bool = True
    optimal_objects: int = 5
    qualitative_frames: int = 4
    jobs: int = 1
    overlap: str = DEFAULT_OVERLAP
    presence_threshold: float = DEFAULT_PRESENCE_THRESHOLD
    policy_frames: str = "cross-fitted"
    cross_fit_folds: int = CROSS_FIT_FOLDS


#: Where a reproduction's policies can learn from (see :class:`ReproduceConfig`).
POLICY_FRAMES = ("cross-fitted", "scene", "train")


class Reproduction:
    """One run of the experiments into ``out``.

    Parameters
    ----------
    registry : Registry
    dataset : Dataset
        The NYUv2 set (train split for the segmenters, scene-typed test frames for policies).
    out : path-like
        Output folder; ``steps/`` inside it makes the run resumable.
    config : ReproduceConfig
    cache_dir, models_dir : path-like, optional
        Feature cache and models (default ``OUT/cache`` and ``OUT/models``).
    fold_models_dir : path-like, optional
        The cross-fitted models of policy frames ``"cross-fitted"`` (default
        ``OUT/fold-models``, one folder per fold; up-to-date ones are reused).
    """

    def __init__(
        self,
        registry,
        dataset: Dataset,
        out,
        config: ReproduceConfig | None = None,
        cache_dir=None,
        models_dir=None,
        fold_models_dir=None,
    ):
        self.registry, self.dataset, self.out = registry, dataset, Path(out)
        self.config = config or ReproduceConfig()
        if self.config.policy_frames not in POLICY_FRAMES:
            raise ParameterError(
                f"unknown policy_frames '{self.config.policy_frames}'; expected "
                + ", ".join(POLICY_FRAMES)
            )
        if self.config.cross_fit_folds < 2:
            raise ParameterError(
                f"cross_fit_folds must be at least 2, got {self.config.cross_fit_folds}"
            )
        check_output_folder(self.out)
        self.scenes = self.config.scenes or list(registry.config.scenes)
        for scene in self.scenes:
            registry.scene_objects(scene)
        self.cache = feature_cache(registry, cache_dir or self.out / "cache")
        self.models_dir = Path(models_dir or self.out / "models")
        self.fold_models_dir = Path(fold_models_dir or self.out / "fold-models")
        self.steps_dir = self.out / "steps"
        self._features: dict[str, object] = {}
        self._observations: dict[str, object] = {}
        self._train_observations: list | None = None
        self.ran: list[str] = []
        self.skipped: list[str] = []
        self.command = (
            f"rlseg reproduce {shown_path(dataset.source)} --out {self.out} --jobs "
            f"{self.config.jobs}"
        )

    # -- step bookkeeping ---------------------------------------------------------------------
    def _key(self, name: str, inputs) -> str:
        text = json.dumps(
            {"step": name, "inputs": inputs, "features": self.cache.extractor.config_hash},
            sort_keys=True,
            default=str,
        )
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def step(self, name: str, inputs, compute) -> dict:
        """Run ``compute()`` unless a record of step ``name`` with the same inputs exists."""
        path = self.steps_dir / f"{name}.json"
        key = self._key(name, inputs)
        if path.is_file():
            record = json.loads(path.read_text())
            if record.get("key") == key:
                self.skipped.append(name)
                return record["result"]
        t = time.perf_counter()
        result = compute()
        write_json(path, {"key": key, "seconds": time.perf_counter() - t, "result": result})
        self.ran.append(name)
        return result

    # -- data -------------------------------------------------------------------------------
    def features(self, split: str) -> list:
        if split not in self._features:
            self._features[split] = self.cache.load_all(
                self.dataset.subset(split), jobs=self.config.jobs
            )
        return self._features[split]

    def scene_categories(self, scene: str) -> list[str]:
        """The categories of a scene's experiments (the living room's include the control
        objects)."""
        names = self.registry.choose(scene=scene)
        if scene == "living_room" and self.config.control_sets:
            names += CONTROL_OBJECTS
        return list(dict.fromkeys(names))

    def needed_categories(self) -> list[str]:
        """Every category some experiment of the run lays."""
        names = list(self.registry.background)
        for scene in self.scenes:
            names += self.registry.scene_objects(scene)
        if self.config.control_sets and "living_room" in self.scenes:
            names += CONTROL_OBJECTS
        return list(dict.fromkeys(names))

    def observations(self, scene: str):
        """What every model of the scene's experiments says about each of its test frames
        (memoised)."""
        if scene not in self._observations:
            frames = [f for f in self.features("test") if f.scene == scene]
            if not frames:
                raise RlsegError(f"{self.dataset.source}: no test frames of scene '{scene}'")
            names = [n for n in self.scene_categories(scene) if n in self.trained]
            models = load_models(self.registry, self.models_dir, names, self.cache.extractor)
            self._observations[scene] = observe_frames(frames, models, jobs=self.config.jobs)
        return self._observations[scene]

    def train_observations(self) -> list:
        """Every train frame under every trained category's model: cross-fitted or in-sample,
        as ``policy_frames`` says (memoised)."""
        if self._train_observations is None:
            names = [n for n in self.needed_categories() if n in self.trained]
            frames = self.features("train")
            if self.config.policy_frames == "cross-fitted":
                splits = kfold_frames(
                    frames, self.config.cross_fit_folds, self.registry.config.defaults["seed"]
                )
                self._train_observations = cross_fitted_observations(
                    self.registry,
                    self.cache,
                    splits,
                    names,
                    self.fold_models_dir,
                    jobs=self.config.jobs,
                )
            else:
                models = load_models(self.registry, self.models_dir, names, self.cache.extractor)
                self._train_observations = observe_frames(frames, models, jobs=self.config.jobs)
        return self._train_observations

    def learn_from(self, scenario: Scenario, keep=None) -> list | None:
        """The observations the policies of ``scenario`` learn from: the train frames that
        every laid category observed and ``keep(obs)`` accepts; None when they learn from the
        scene's folds."""
        if self.config.policy_frames == "scene":
            return None
        chosen = [
            o
            for o in observing_all(self.train_observations(), scenario.names)
            if keep is None or keep(o)
        ]
        if not chosen:
            raise RlsegError(
                f"{self.dataset.source}: no train frame to learn policies of "
                f"{', '.join(scenario.actions)} from (policy frames "
                f"'{self.config.policy_frames}'); try --policy-frames scene"
            )
        return chosen

    # -- steps ------------------------------------------------------------------------------
    def run(self) -> dict:
        """Run (or resume) every step and write the figures, tables and report."""
        start = time.perf_counter()
        ids = self.dataset.ids
        self.step(
            "features",
            {"frames": ids},
            lambda: {"computed": self.cache.fill(self.dataset, jobs=self.config.jobs)},
        )
        names = self.needed_categories()
        train_ids = self.dataset.subset("train").ids
        models = self.step(
            "models",
            {
                "categories": names,
                "train": train_ids,
                "params": {
                    n: make_segmenter(self.registry, n, self.cache.extractor.feature_names).params
                    for n in names
                },
            },
            lambda: self._train(names),
        )
        self.trained = models["trained"]
        results = {
            "scenes": {},
            "control": {},
            "optimal": None,
            "untrainable": models["untrainable"],
        }
        for scene in self.scenes:
            scenario = self._scenario(self.registry.scene_objects(scene))
            results["scenes"][scene] = self.step(
                f"scene-{scene}",
                self._inputs(scenario),
                functools.partial(self._cross_validate, scene, scenario),
            )
        if self.config.control_sets and "living_room" in self.scenes:
            for tag, pair in CONTROL_PAIRS.items():
                scenario = self._scenario(CONTROL_OBJECTS)
                results["control"][tag] = self.step(
                    f"control-{tag}",
                    {**self._inputs(scenario), "pair": pair},
                    functools.partial(self._control, scenario, pair),
                )
            results["optimal"] = self.step(
                "optimal",
                {"k": self.config.optimal_objects, **self._inputs(self._scenario(CONTROL_OBJECTS))},
                self._optimal,
            )
        results["seconds_this_run"] = time.perf_counter() - start
        results["steps_run"], results["steps_skipped"] = self.ran, self.skipped
        write_report(self, results)
        return results

    def _inputs(self, scenario: Scenario) -> dict:
        params = {
            name: make_policy(self.registry, name, scenario).params for name in self.config.policies
        }
        return {
            "background": scenario.background,
            "actions": scenario.actions,
            "reward": scenario.reward,
            "overlap": scenario.overlap,
            "presence_threshold": scenario.presence_threshold,
            "folds": self.config.folds,
            "policy_frames": self.config.policy_frames,
            "cross_fit_folds": self.config.cross_fit_folds,
            "policies": params,
            "seed": self.registry.config.defaults["seed"],
            "models": self.trained,
            "version": __version__,
        }

    def _scenario(self, objects: Sequence[str]) -> Scenario:
        return scenario_for(
            self.registry,
            [n for n in self.registry.background + list(objects) if n in self.trained],
            self.config.overlap,
            self.config.presence_threshold,
        )

    def _train(self, names: list[str]) -> dict:
        train = self.features("train")
        trainable, untrainable = trainable_categories(
            self.registry, train, names, self.cache.extractor.feature_names
        )
        rows = train_categories(
            self.registry,
            self.cache,
            train,
            trainable,
            self.models_dir,
            jobs=self.config.jobs,
            reuse=True,
            read_only=self.models_dir.resolve() == installed_pack_path().resolve(),
        )
        return {"trained": trainable, "untrainable": untrainable, "metrics": rows}

    def _policies_on(self, scenario: Scenario, scored, keep=None) -> dict:
        """Every policy of the run scored on ``scored`` (in folds), learning from the train
        frames ``keep`` accepts or from the other folds (see ``policy_frames``)."""
        return cross_validate(
            self.registry,
            scenario,
            scored,
            self.config.policies,
            folds=self.config.folds,
            learn_from=self.learn_from(scenario, keep),
        )

    def _cross_validate(self, scene: str, scenario: Scenario) -> dict:
        obs = self.observations(scene)
        cv = self._policies_on(scenario, obs)
        n_classes = len(self.registry.class_names)
        ids = [self.registry.category(n).class_id for n in scenario.names]
        out = {
            "frames": len(obs),
            "folds": cv["folds"],
            "background": scenario.background,
            "actions": scenario.actions,
            "policies": {},
        }
        qualitative = cv["folds"][0][: self.config.qualitative_frames]
        for name in self.config.policies:
            res = cv[name]
            conf = summed_confusion(res["finals"], n_classes)
            if name == "lspi":  # per frame, for the intervals of the report's table
                counts = class_jaccard_counts(
                    [
                        region_confusion(ep.obs.features.label_hist, ep.canvas.label, n_classes)
                        for ep in res["finals"]
                    ],
                    ids,
                )
                out["jaccard_counts"] = {
                    self.registry.class_names[c - 1]: counts[k].tolist() for k, c in enumerate(ids)
                }
            out["policies"][name] = {
                "curve": res["curve"],
                "per_fold": res["per_fold"],
                "jaccard": {
                    self.registry.class_names[c - 1]: v for c, v in class_iou(conf, ids).items()
                },
                "weights": res["weights"][:1],
                "qualitative": {
                    ep.obs.features.frame_id: ep.canvas.label.tolist()
                    for ep in res["finals"]
                    if ep.obs.features.frame_id in qualitative
                },
            }
        return out

    def _control(self, scenario: Scenario, pair) -> dict:
        obs = self.observations("living_room")
        a, b = (self.registry.category(n).class_id for n in pair)

        def without_both(o) -> bool:
            return not (
                o.features.label_hist[:, a].sum() > 0 and o.features.label_hist[:, b].sum() > 0
            )

        chosen = [o for o in obs if without_both(o)]
        cv = self._policies_on(scenario, chosen, without_both)
        return {
            "pair": list(pair),
            "frames": len(chosen),
            "of": len(obs),
            "actions": scenario.actions,
            "rule": "living-room test frames (and, unless policy_frames is 'scene', train frames) "
            "that do not contain both objects of the pair",
            "policies": {
                name: {"curve": cv[name]["curve"], "per_fold": cv[name]["per_fold"]}
                for name in self.config.policies
            },
        }

    def _optimal(self) -> dict:
        obs_all = self.observations("living_room")
        counts = {
            n: sum(
                o.features.label_hist[:, self.registry.category(n).class_id].sum() > 0
                for o in obs_all
            )
            for n in CONTROL_OBJECTS
            if n in self.trained
        }
        top = sorted(counts, key=lambda n: (-counts[n], CONTROL_OBJECTS.index(n)))[
            : self.config.optimal_objects
        ]
        scenario = self._scenario(top)
        cv = self._policies_on(scenario, obs_all)
        optimal_curve, _ = evaluate(make_policy(self.registry, "optimal", scenario), obs_all)
        return {
            "objects": top,
            "frames_with_object": {n: int(counts[n]) for n in top},
            "orders_per_image": int(np.prod(range(1, len(top) + 1))),
            "policies": {
                **{name: {"curve": cv[name]["curve"]} for name in self.config.policies},
                "optimal": {"curve": optimal_curve.mean(axis=0).tolist()},
            },
        }
