"""Mutated manifests, policy files and registries: every outcome is a clean error or a valid
load."""

import copy
import functools
import json
import shutil

import numpy as np
import pytest
import yaml
from rlseg_plugins.policies import FixedPolicy, LSPIPolicy

from rlseg_core.combine.policy import load_policy, save_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.config.registry import Registry, config_from_dict, default_registry_path
from rlseg_core.errors import RlsegError
from rlseg_core.segmenter.training import load_segmenter

JUNK = [
    None,
    True,
    -1,
    0,
    10**30,
    1e308,
    -1e308,
    "x",
    "",
    [],
    {},
    [[{}]],
    {"a": [1, {"b": None}]},
    "NaN",
    [1.5] * 3,
]


def _paths(node, prefix=()):
    """Every key path of a JSON-like tree."""
    yield prefix
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _paths(v, prefix + (k,))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            yield from _paths(v, prefix + (i,))


def mutate(doc, rng):
    """``doc`` with one random key dropped or one value replaced by junk."""
    doc = copy.deepcopy(doc)
    paths = list(_paths(doc))[1:]
    path = paths[rng.integers(len(paths))]
    parent = doc
    for k in path[:-1]:
        parent = parent[k]
    if rng.random() < 0.3 and isinstance(parent, dict):
        del parent[path[-1]]
    else:
        parent[path[-1]] = copy.deepcopy(JUNK[rng.integers(len(JUNK))])
    return doc


def _outcome(load):
    try:
        load()
        return "loaded"
    except RlsegError:
        return "refused"


def test_mutated_manifests(tmp_path, scene_models, registry, cache):
    folder = tmp_path / "chair"
    shutil.copytree(scene_models / "chair", folder)
    valid = json.loads((folder / "manifest.json").read_text())
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(120):
        (folder / "manifest.json").write_text(json.dumps(mutate(valid, rng)))
        seen.add(_outcome(lambda: load_segmenter(registry, tmp_path, "chair", cache.extractor)))
    assert "refused" in seen


@pytest.mark.parametrize("policy_cls", [LSPIPolicy, FixedPolicy])
def test_mutated_policy_files(tmp_path, registry, policy_cls):
    scenario = Scenario(["wall", "floor"], ["bed", "chair", "pillow"])
    save_policy(tmp_path / "p.json", policy_cls(scenario), scene="bedroom")
    valid = json.loads((tmp_path / "p.json").read_text())
    rng = np.random.default_rng(1)
    seen = set()
    for _ in range(120):
        (tmp_path / "p.json").write_text(json.dumps(mutate(valid, rng)))
        seen.add(_outcome(lambda: load_policy(tmp_path / "p.json", registry)))
    assert seen == {"loaded", "refused"}


def test_mutated_registries(tmp_path):
    valid = yaml.safe_load(default_registry_path().read_text())
    rng = np.random.default_rng(2)
    seen = set()
    for k in range(150):
        doc = mutate(valid, rng)
        seen.add(_outcome(functools.partial(config_from_dict, doc)))
        if k % 25 == 0:  # the whole load, plugins and cross-references included, from a file
            path = tmp_path / f"r{k}.yaml"
            path.write_text(yaml.safe_dump(doc))
            seen.add(_outcome(functools.partial(Registry, path)))
    assert "refused" in seen
