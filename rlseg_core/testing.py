"""Contract checks a plugin author runs on their plugin, like scikit-learn's ``check_estimator``.

:func:`check_plugin` loads a plugin beside the installed ones and checks everything it
registers against the contracts of :mod:`rlseg_core.plugin.protocols`, on real frames of the
bundled NYUv2 sample (or frames you pass): shapes, types, determinism, JSON-serialisable
configuration, and that what is saved loads back to the same outputs. The built-in plugins are
held to the same checks by rlseg's own tests::

    from rlseg_core.testing import check_plugin
    import my_rlseg_plugin

    check_plugin(my_rlseg_plugin)  # raises ContractError naming the first broken rule

Each ``check_*`` function can also be called on one class.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np

from rlseg_core.combine.mdp import Observation
from rlseg_core.combine.policy import load_policy, make_policy, save_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.config.registry import Category, Registry
from rlseg_core.errors import ModelError, PluginError
from rlseg_core.io.dataset import open_dataset, sample_dataset_path
from rlseg_core.io.frame import RGBDFrame
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.features import FrameFeatures, RegionContext
from rlseg_core.regions.frame_store import FrameStore
from rlseg_core.regions.superpixels import Superpixels
from rlseg_core.segmenter.examples import cooccurrence

#: Frames of the bundled sample the checks use (two train frames, a bedroom, a living room).
SAMPLE_FRAMES = ("0003", "0218", "0060", "0154")


class ContractError(PluginError, AssertionError):
    """A registered object breaks its contract; the message names it and the rule."""


def _require(ok: bool, what: str, rule: str) -> None:
    if not ok:
        raise ContractError(f"{what}: {rule}")


@dataclass
class Frames:
    """Real frames, their regions and features, computed once for all checks.

    Parameters
    ----------
    registry : Registry
        Supplies the default superpixelizer and feature blocks.
    frames : list of RGBDFrame
        Labelled frames (default: :data:`SAMPLE_FRAMES` of the bundled sample).
    """

    registry: Registry
    frames: list[RGBDFrame]

    @classmethod
    def sample(cls, registry: Registry) -> Frames:
        dataset = open_dataset(sample_dataset_path(), registry.host)
        return cls(registry, [dataset.frame(f) for f in SAMPLE_FRAMES])

    @cached_property
    def extractor(self):
        return make_extractor(self.registry)

    @cached_property
    def features(self) -> list[FrameFeatures]:
        return [self.extractor.extract(f) for f in self.frames]

    def context(self, k: int = 0) -> RegionContext:
        """The region context feature blocks see for frame ``k``."""
        frame = self.frames[k]
        geometry, sp = self.extractor.superpixels(frame)
        return RegionContext(frame, geometry, sp)


def _json_config(obj, what: str) -> dict:
    config = obj.config
    _require(isinstance(config, dict), what, f"config must be a dict, got {type(config).__name__}")
    try:
        json.dumps(config, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ContractError(f"{what}: config must be JSON-serialisable ({exc})") from None
    return config


def check_superpixelizer(cls: type, frames: Frames, name: str = "superpixelizer") -> None:
    """``cls()`` partitions real frames into contiguous, adjacency-consistent regions,
    deterministically given the generator."""
    what = f"superpixelizer '{name}'"
    sp_maker = cls()
    _json_config(sp_maker, what)
    frame = frames.frames[0]
    geometry, _ = frames.extractor.superpixels(frame)
    first = sp_maker.segment(frame, geometry, np.random.default_rng(0))
    again = sp_maker.segment(frame, geometry, np.random.default_rng(0))
    _require(isinstance(first, Superpixels), what, "segment() must return Superpixels")
    _require(first.labels.shape == frame.shape, what, "labels must have the frame's shape")
    ids = np.unique(first.labels)
    _require(
        ids[0] == 0 and ids[-1] == first.n_regions - 1 and ids.size == first.n_regions,
        what,
        "region ids must be 0..R-1, every id used",
    )
    _require(first.kinds.shape == (first.n_regions,), what, "kinds must have one entry a region")
    _require(np.array_equal(first.labels, again.labels), what, "same generator, same regions")
    expected = Superpixels.from_labels(first.labels)
    _require(np.array_equal(first.edges, expected.edges), what, "edges must be the adjacency")


def check_feature_block(cls: type, frames: Frames, name: str = "block") -> None:
    """``cls()`` gives ``(R, len(names))`` finite, deterministic features on real frames."""
    what = f"feature block '{name}'"
    block = cls()
    _json_config(block, what)
    names = list(block.names)
    _require(
        len(names) > 0 and all(isinstance(n, str) and n for n in names),
        what,
        "names must be non-empty strings",
    )
    _require(len(set(names)) == len(names), what, "names must be unique")
    for k in range(2):
        values = np.asarray(block.compute(frames.context(k)))
        again = np.asarray(block.compute(frames.context(k)))
        n_regions = frames.context(k).n
        _require(
            values.shape == (n_regions, len(names)),
            what,
            f"compute() must return ({n_regions}, {len(names)}), got {values.shape}",
        )
        _require(bool(np.isfinite(values).all()), what, "features must be finite")
        _require(np.array_equal(values, again), what, "the same frame must give the same features")


def check_dataset_reader(cls: type, path: str | Path, name: str = "dataset") -> None:
    """``cls`` recognises ``path`` (and not an empty folder), lists unique frame ids, and loads
    consistent frames by index and by id."""
    what = f"dataset reader '{name}'"
    path = Path(path)
    _require(bool(cls.can_open(path)), what, f"can_open({path}) must be true")
    with tempfile.TemporaryDirectory() as empty:
        _require(not cls.can_open(Path(empty)), what, "can_open() of an empty folder must be false")
    dataset = cls(path)
    _require(len(dataset) > 0, what, "must list at least one frame")
    _require(len(set(dataset.ids)) == len(dataset.ids), what, "frame ids must be unique")
    frame = dataset[0]
    _require(isinstance(frame, RGBDFrame), what, "frames must be RGBDFrame")
    by_id = dataset.frame(dataset.ids[0])
    _require(np.array_equal(frame.rgb, by_id.rgb), what, "frame by index and by id must agree")
    for split in ("train", "test"):
        part = dataset.subset(split)
        _require(all(r.split == split for r in part.records), what, f"subset('{split}') is wrong")


def check_segmenter(
    cls: type, frames: Frames, name: str = "segmenter", params: dict | None = None
) -> None:
    """``cls`` fits on real frames' features, segments with a mask and probabilities per region,
    reports presence, and loads back from its folder to the same outputs."""
    what = f"segmenter '{name}'"
    registry, features = frames.registry, frames.features
    category = Category("wall", registry.config.class_id("wall"), name)
    model = cls(category, frames.extractor.feature_names, **(params or {}))
    _require(isinstance(model.params, dict), what, "params must be a dict")
    json.dumps(model.params, allow_nan=False)
    cooc = cooccurrence(features[:3], len(registry.class_names))
    model.fit(features[:3], cooc)
    held = features[3]
    mask, prob = model.segment(held)
    _require(mask.shape == (held.n_regions,) and mask.dtype == bool, what, "mask: (R,) bool")
    _require(prob.shape == (held.n_regions,), what, "prob: one probability a region")
    _require(bool(((prob >= 0) & (prob <= 1)).all()), what, "probabilities must lie in [0, 1]")
    presence = model.presence(held, mask, prob)
    _require({"prior", "present", "components"} <= set(presence), what, "presence() misses keys")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "wall"
        config = frames.extractor.feature_hash
        model.save(folder, config, "fingerprint")
        loaded = cls.load(folder, category, frames.extractor.feature_names, config)
        mask2, prob2 = loaded.segment(held)
        _require(np.array_equal(mask, mask2), what, "a loaded model must give the same mask")
        _require(np.allclose(prob, prob2), what, "a loaded model must give the same probabilities")
        try:
            cls.load(folder, category, frames.extractor.feature_names, "another-config")
        except ModelError:
            pass
        else:
            raise ContractError(f"{what}: load() must refuse a model of another feature config")
    if hasattr(model, "input_rows"):
        again = cls(category, frames.extractor.feature_names, **(params or {}))
        _check_input_rows(again, features[:3], cooc, held, mask, what)


def _check_input_rows(model, fit_frames, cooc, held, mask: np.ndarray, what: str) -> None:
    """``model.input_rows`` names ``(R, D)`` rows of a frame, and ``model`` fitted on frames that
    carry them (a training-frame store's) segments ``held`` as the model fitted without
    (``mask``)."""
    key, rows_of = model.input_rows
    _require(isinstance(key, str) and bool(key), what, "input_rows: (name, rows), a str name")
    rows = np.asarray(rows_of(held))
    _require(rows.ndim == 2 and rows.shape[0] == held.n_regions, what, "input_rows: (R, D) rows")
    with tempfile.TemporaryDirectory() as tmp:
        with FrameStore.temporary(fit_frames, tmp, {key: rows_of}) as store:
            model.fit(store, cooc)
    _require(
        np.array_equal(model.segment(held)[0], mask),
        what,
        "fitted on frames carrying its stored input rows, it must give the same mask",
    )


def _observations(frames: Frames, scenario: Scenario) -> list[Observation]:
    """Observations with masks from the ground truth, so policies are checked without models."""
    out = []
    for f in frames.features:
        masks, probs, prior, present, ids = {}, {}, {}, {}, {}
        for n in scenario.names:
            cid = frames.registry.category(n).class_id
            frac = f.region_fraction(cid)
            masks[n], probs[n] = frac > 0.5, frac
            prior[n], present[n], ids[n] = float(frac.mean()), float(frac.max()), cid
        out.append(Observation(f, masks, probs, prior, present, ids))
    return out


def check_policy(cls: type, frames: Frames, name: str = "policy") -> None:
    """``cls`` orders the allowed actions as a permutation, the same way twice, and survives a
    policy file round trip."""
    what = f"policy '{name}'"
    registry = frames.registry
    scenario = Scenario(["wall", "floor"], ["bed", "pillow", "chair", "table"])
    observations = _observations(frames, scenario)
    policy = make_policy(registry, name, scenario)
    for flag in ("needs_fitting", "needs_ground_truth"):
        _require(isinstance(getattr(policy, flag, None), bool), what, f"{flag} must be a bool")
    _require(isinstance(policy.params, dict), what, "params must be a dict")
    policy.fit(observations)
    for obs in observations:
        order = policy.order(obs)
        _require(sorted(order) == list(range(scenario.k)), what, "order() must be a permutation")
        _require(order == policy.order(obs), what, "the same frame must give the same order")
        part = policy.order(obs, [3, 1])
        _require(sorted(part) == [1, 3], what, "order(obs, allowed) must order only allowed")
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "policy.json"
        save_policy(path, policy)
        loaded, _ = load_policy(path, registry)
        same = all(loaded.order(o) == policy.order(o) for o in observations)
        _require(same, what, "a policy loaded from its file must give the same orders")


def check_plugin(
    plugin: Any,
    frames: Frames | None = None,
    dataset_paths: dict[str, str | Path] | None = None,
    segmenter_params: dict | None = None,
) -> list[str]:
    """Load ``plugin`` (a module or object with hook implementations) beside the installed
    plugins and check everything it registers.

    Parameters
    ----------
    plugin : module or object
        Already installed plugins are checked under their entry-point name.
    frames : Frames, optional
        Real frames to check on (default: four frames of the bundled NYUv2 sample).
    dataset_paths : dict of str to path-like, optional
        Per registered dataset reader, a dataset it must open (default: the bundled sample).
    segmenter_params : dict, optional
        Parameters for segmenters during the check (e.g. fewer boosting rounds).

    Returns
    -------
    list of str
        What was checked, e.g. ``["policy 'lspi'", ...]``.

    Raises
    ------
    ContractError
        At the first broken rule.
    """
    registry = Registry(extra_plugins=[plugin])
    frames = frames or Frames.sample(registry)
    frames.registry = registry
    plugin_name = _plugin_name(registry, plugin)
    checked = []
    checks = {
        "datasets": lambda n, c: check_dataset_reader(c, _dataset_path(n, c, dataset_paths), n),
        "superpixelizers": lambda n, c: check_superpixelizer(c, frames, n),
        "feature_blocks": lambda n, c: check_feature_block(c, frames, n),
        "segmenters": lambda n, c: check_segmenter(c, frames, n, segmenter_params),
        "policies": lambda n, c: check_policy(c, frames, n),
    }
    for table, check in checks.items():
        for provided in registry.host.tables[table].values():
            if provided.plugin == plugin_name:
                check(provided.name, provided.obj)
                checked.append(f"{table} '{provided.name}'")
    for category in registry.categories.values():
        if category.plugin == plugin_name:
            _require(
                category.segmenter in registry.host.tables["segmenters"],
                f"category '{category.name}'",
                "its segmenter must be registered",
            )
            checked.append(f"categories '{category.name}'")
    return checked


def _dataset_path(name: str, cls: type, paths: dict | None) -> Path:
    """The dataset to check reader ``name`` on: the one given, else the bundled sample."""
    if paths and name in paths:
        return Path(paths[name])
    if cls.can_open(sample_dataset_path()):
        return sample_dataset_path()
    raise ContractError(
        f"dataset reader '{name}' cannot open the bundled sample; "
        f"pass dataset_paths={{'{name}': PATH}}"
    )


def _plugin_name(registry: Registry, plugin: Any) -> str:
    """The name ``plugin`` is registered under (its entry-point name when installed)."""
    for name, obj in registry.host.pm.list_name_plugin():
        if obj is plugin:
            return name
    raise ContractError(f"{plugin!r} is not registered")
