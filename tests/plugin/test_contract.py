"""The plugin contract suite on every built-in plugin and on the out-of-tree example plugin."""

import importlib
import shutil
import sys
from pathlib import Path

import numpy as np
import pytest
from helpers import write_official_mat

from rlseg_core.config.registry import Registry
from rlseg_core.testing import (
    ContractError,
    Frames,
    check_feature_block,
    check_plugin,
    check_policy,
)

EXAMPLE = Path(__file__).resolve().parents[2] / "examples" / "shape_plugin"


@pytest.fixture(scope="module")
def frames(registry):
    return Frames.sample(registry)


@pytest.fixture(scope="module")
def shape_plugin():
    sys.path.insert(0, str(EXAMPLE))
    try:
        yield importlib.import_module("rlseg_shape")
    finally:
        sys.path.remove(str(EXAMPLE))


@pytest.mark.parametrize(
    "module, expected",
    [
        (
            "rlseg_plugins.superpixelizers",
            {"superpixelizers 'variegated'", "superpixelizers 'slic'"},
        ),
        ("rlseg_plugins.feature_blocks", {"feature_blocks 'colour'", "feature_blocks 'geometry'"}),
        ("rlseg_plugins.policies", {"policies 'lspi'", "policies 'optimal'", "policies 'random'"}),
        ("rlseg_plugins.categories", {"segmenters 'boosted_crf'", "categories 'chair'"}),
    ],
)
def test_builtin_plugins_keep_their_contracts(module, expected, frames):
    checked = check_plugin(importlib.import_module(module), frames)
    assert expected <= set(checked)


def test_builtin_dataset_readers_keep_their_contracts(tmp_path, frames, sample_path):
    write_official_mat(tmp_path / "nyu.mat", (48, 64))
    camera = tmp_path / "camera"
    for sub in ("rgb", "depth"):
        (camera / sub).mkdir(parents=True)
    shutil.copy(sample_path / "intrinsics.json", camera)
    shutil.copy(sample_path / "rgb" / "0060.jpg", camera / "rgb")
    shutil.copy(sample_path / "depth" / "0060.png", camera / "depth")
    plugin = importlib.import_module("rlseg_plugins.datasets")
    paths = {"nyuv2-mat": tmp_path / "nyu.mat", "rgbd-folder": camera}
    checked = check_plugin(plugin, frames, dataset_paths=paths)
    assert set(checked) == {
        "datasets 'nyuv2-folder'",
        "datasets 'nyuv2-mat'",
        "datasets 'rgbd-folder'",
    }


def test_out_of_tree_example_plugin_keeps_its_contracts(shape_plugin, frames):
    assert set(check_plugin(shape_plugin, frames)) == {
        "feature_blocks 'shape'",
        "policies 'largest-first'",
    }


def test_example_policy_lays_the_largest_mask_first(shape_plugin, registry):
    registry = Registry(extra_plugins=[shape_plugin])
    from rlseg_core.combine.policy import make_policy
    from rlseg_core.combine.scenario import Scenario
    from rlseg_core.testing import _observations

    frames = Frames.sample(registry)
    scenario = Scenario(["wall"], ["bed", "pillow", "chair"])
    policy = make_policy(registry, "largest-first", scenario)
    for obs in _observations(frames, scenario):
        areas = [obs.features.pixel_count[obs.masks[a]].sum() for a in scenario.actions]
        laid = [areas[i] for i in policy.order(obs)]
        assert laid == sorted(laid, reverse=True)


def test_a_broken_feature_block_is_named_with_the_rule(frames):
    class WrongShape:
        names = ["a", "b"]
        config = {"name": "wrong"}

        def compute(self, context):
            return np.zeros((context.n, 3))

    with pytest.raises(ContractError, match=r"feature block 'wrong': compute\(\) must return"):
        check_feature_block(WrongShape, frames, "wrong")


def test_a_policy_that_orders_twice_differently_is_caught(frames, registry):
    from rlseg_core import Policy, hookimpl

    class Restless(Policy):
        name = "restless"
        calls = 0

        def order(self, obs, allowed=None):
            Restless.calls += 1
            idx = list(range(self.scenario.k)) if allowed is None else list(allowed)
            return idx if Restless.calls % 2 else idx[::-1]

    class Plugin:
        @hookimpl
        def rlseg_register_policies(self, register):
            register("restless", Restless)

    frames.registry = Registry(extra_plugins=[Plugin()])
    with pytest.raises(ContractError, match="policy 'restless': the same frame must give the same"):
        check_policy(Restless, frames, "restless")
    frames.registry = registry


def test_the_geometric_surface_example_keeps_its_contracts(frames):
    folder = EXAMPLE.parent / "geometric_surface"
    sys.path.insert(0, str(folder))
    try:
        plugin = importlib.import_module("rlseg_geometric_surface")
    finally:
        sys.path.remove(str(folder))
    assert set(check_plugin(plugin, frames)) == {"segmenters 'geometric_surface'"}
    names = frames.extractor.feature_names
    model = plugin.GeometricSurfaceSegmenter(Registry().category("floor"), names)
    assert model.params["feature_blocks"] == ["geometry", "surface_shape", "perspective", "colour"]
