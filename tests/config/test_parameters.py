"""Checked plugin parameters: each rule's conversions and refusals, and errors that name the
registry key and line a bad value came from."""

import math
import re

import numpy as np
import pytest

from rlseg_core.config.parameters import (
    checked_parameters,
    choice,
    flag,
    grid,
    integer,
    names,
    number,
    optional,
)
from rlseg_core.config.registry import Registry, load_config
from rlseg_core.errors import ParameterError, RegistryError
from rlseg_core.segmenter.loading import make_segmenter
from tests.config.test_registry import MINIMAL, write

FEATURES = ["colour.hue0", "geometry.normal_up", "geometry.normal_fwd", "geometry.normal_lat"]


@pytest.mark.parametrize(
    "rule, value, stored",
    [
        (integer(1), 3, 3),
        (integer(1), np.int64(3), 3),
        (integer(0, never=(1,)), 0, 0),
        (number(0, low_open=True), 2, 2.0),
        (number(0, 1), np.float32(0.5), 0.5),
        (flag(), np.bool_(True), True),
        (choice(["a", "b"]), "b", "b"),
        (names(), ("x", "y"), ["x", "y"]),
        (grid(number(0)), (0, 1.5), [0.0, 1.5]),
        (optional(integer(1)), None, None),
    ],
)
def test_rules_store_plain_values(rule, value, stored):
    out = rule.convert(value)
    assert out == stored and type(out) is type(stored)


@pytest.mark.parametrize(
    "rule, value",
    [
        (integer(1), 0),
        (integer(1), 2.5),
        (integer(1), True),  # a bool is not a count
        (integer(1), "3"),
        (integer(0, 255), 256),
        (integer(0, never=(1,)), 1),
        (number(0, low_open=True), 0),
        (number(), math.nan),
        (number(), math.inf),
        (number(), False),
        (number(0, 1, high_open=True), 1),
        (flag(), "yes"),
        (flag(), 1),
        (choice(["a", "b"]), "c"),
        (names(), "xy"),  # a string would be read as its characters
        (names(), ["x", 2]),
        (grid(number(0)), []),
        (grid(number(0)), 1.0),
        (grid(number(0)), [1.0, -1.0]),
        (optional(integer(1)), 0),
    ],
)
def test_rules_refuse_values_out_of_type_or_range(rule, value):
    with pytest.raises(
        ParameterError, match=re.escape(f"parameter 'p' must be {rule.expected}, got")
    ):
        checked_parameters("here", {"p": value}, {"p": (None, rule)})


def test_checked_parameters_fill_defaults_in_order_and_name_unknown_ones():
    table = {"b": (2, integer(0)), "a": ("x", choice(["x", "y"]))}
    assert list(checked_parameters("here", {"a": "y"}, table).items()) == [("b", 2), ("a", "y")]
    with pytest.raises(ParameterError, match="here: unknown parameter 'c'; known: b, a") as info:
        checked_parameters("here", {"c": 1}, table)
    assert info.value.parameter == "c"


def test_a_bad_segmenter_parameter_names_the_registry_key_and_line(tmp_path):
    text = MINIMAL + "defaults:\n  segmenter_params: {classifier: hgb,\n    max_leaf_nodes: 1}\n"
    registry = Registry(write(tmp_path, text))
    with pytest.raises(
        ParameterError,
        match=r"registry\.yaml, key 'defaults\.segmenter_params\.max_leaf_nodes' \(line 13\): "
        r"category 'chair': parameter 'max_leaf_nodes' must be an integer >= 2, got 1",
    ):
        make_segmenter(registry, "chair", FEATURES)
    own = MINIMAL.replace(
        "chair: {class: chair, segmenter: boosted_crf}",
        "chair: {class: chair, segmenter: boosted_crf, params: {crf_grid: [0, -1]}}",
    )
    with pytest.raises(
        ParameterError,
        match=r"key 'categories\.chair\.params\.crf_grid' \(line 8\): category 'chair': "
        r"parameter 'crf_grid' must be a non-empty list, each a number >= 0",
    ):
        make_segmenter(Registry(write(tmp_path, own)), "chair", FEATURES)
    typo = MINIMAL + "defaults:\n  segmenter_params: {n_trees: 300}\n"
    with pytest.raises(
        ParameterError,
        match=r"segmenter_params\.n_trees' \(line 12\): category 'chair': unknown parameter",
    ):
        make_segmenter(Registry(write(tmp_path, typo)), "chair", FEATURES)
    assert make_segmenter(Registry(write(tmp_path, MINIMAL)), "chair", FEATURES).params["seed"] == 0


def test_policy_and_superpixelizer_parameters_are_checked_where_given(tmp_path):
    from rlseg_core.combine.policy import make_policy
    from rlseg_core.combine.scenario import scenario_for
    from rlseg_core.pipeline.features import make_extractor

    gamma = MINIMAL + "defaults:\n  policy_params: {lspi: {gamma: 2}}\n"
    registry = Registry(write(tmp_path, gamma))
    scenario = scenario_for(registry, ["wall", "floor", "ceiling", "chair"])
    with pytest.raises(
        ParameterError,
        match=r"policy_params\.lspi\.gamma' \(line 12\): lspi policy: parameter 'gamma' must be "
        "a number in \\[0, 1\\], got 2",
    ):
        make_policy(registry, "lspi", scenario)
    with pytest.raises(ParameterError, match="^lspi policy: parameter 'ridge' must be a number"):
        make_policy(registry, "lspi", scenario, {"gamma": 0.5, "ridge": "abc"})
    planes = MINIMAL + "defaults:\n  superpixelizer_params: {max_planes: -1}\n"
    with pytest.raises(
        ParameterError,
        match=r"superpixelizer_params\.max_planes' \(line 12\): superpixelizer 'variegated': "
        "parameter 'max_planes' must be an integer >= 0, got -1",
    ):
        make_extractor(Registry(write(tmp_path, planes)))
    slic = make_extractor(Registry(write(tmp_path, MINIMAL)), superpixelizer="slic")
    assert slic.superpixelizer.config["n_segments"] == 400


def test_a_key_given_twice_in_the_registry_is_refused(tmp_path):
    twice = MINIMAL + "defaults:\n  seed: 1\n  policy: fixed\n  seed: 2\n"
    with pytest.raises(
        RegistryError,
        match=r"key 'defaults\.seed' \(line 14\): given twice \(first at line 12\)",
    ):
        load_config(write(tmp_path, twice))
    inline = MINIMAL + "defaults:\n  segmenter_params: {max_depth: 6, max_depth: 3}\n"
    with pytest.raises(RegistryError, match=r"max_depth' \(line 12\): given twice \(on the same"):
        load_config(write(tmp_path, inline))
