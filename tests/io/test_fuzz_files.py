"""Mutated manifests, policy files and registries, and damaged bytes of every file kind: every
outcome is a clean error or a valid load, within a time and memory bound."""

import copy
import functools
import json
import shutil
import time
import tracemalloc
import warnings
import zlib
from pathlib import Path

import numpy as np
import pytest
import yaml
from helpers import damaged
from rlseg_plugins.policies import FixedPolicy, LSPIPolicy

import rlseg_core
from rlseg_core.combine.policy import load_policy, save_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.config.registry import (
    Registry,
    config_from_dict,
    default_registry_path,
    load_config,
)
from rlseg_core.errors import RlsegError
from rlseg_core.io.frame import read_depth, read_label, read_rgb
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.segmenter.trees import TreeEnsemble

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


# -- damaged bytes: every file kind, read as the commands read it ------------------------------
def _bounded_outcome(read):
    """``read()``'s outcome ("loaded" or "refused"), each within 10 s and 512 MB of numpy and
    Python allocations; any other exception fails the test."""
    tracemalloc.start()
    start = time.monotonic()
    try:
        return _outcome(read)
    finally:
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        assert time.monotonic() - start < 10 and peak < 512 * 2**20, (time.monotonic(), peak)


def _use_ensemble(path):
    ensemble = TreeEnsemble.load(path)
    ensemble.decision_function(np.zeros((3, ensemble.n_features)))


@pytest.mark.parametrize(
    "kind, relative, read",
    [
        ("tree ensemble", "pack/chair/unary.npz", _use_ensemble),
        ("presence ensemble", "pack/chair/presence.npz", _use_ensemble),
        ("policy", "pack/policies/bedroom.json", None),
        ("registry", "registry.yaml", load_config),
        ("rgb", "sample_data/nyuv2/rgb/0060.jpg", read_rgb),
        ("depth", "sample_data/nyuv2/depth/0060.png", read_depth),
        ("label", "sample_data/nyuv2/label40/0060.png", lambda p: read_label(p, 40)),
    ],
)
def test_damaged_files_are_read_or_refused_within_bounds(tmp_path, registry, kind, relative, read):
    source = Path(rlseg_core.__file__).parent / relative
    valid = source.read_bytes()
    read = read or (lambda p: load_policy(p, registry))
    rng = np.random.default_rng(zlib.crc32(kind.encode()))
    path = tmp_path / source.name
    seen = set()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # damaged images warn; the outcome is what is tested
        for _ in range(60):
            path.write_bytes(damaged(valid, rng))
            seen.add(_bounded_outcome(lambda: read(path)))
    assert "refused" in seen


def test_damaged_cache_entries_are_refused_within_bounds(tmp_path, cache, sample):
    key = cache.keys(sample.subset(ids=["0060"]), progress=False)[0][0]
    valid = cache.path(key).read_bytes()
    copy = FeatureCache(tmp_path, cache.extractor)
    rng = np.random.default_rng(5)
    seen = set()
    for _ in range(40):
        copy.path(key).write_bytes(damaged(valid, rng))
        seen.add(_bounded_outcome(lambda: copy.load(key)))
    assert "refused" in seen
