"""Shared fixtures: the bundled real NYUv2 sample, its registry, cached features, trained models."""

import os
from pathlib import Path

import pytest

from rlseg_core.cache import FeatureCache
from rlseg_core.cli import sample_dataset_path
from rlseg_core.dataset import open_dataset
from rlseg_core.features import make_extractor
from rlseg_core.registry import Registry


def install_plugin(folder: Path, module: str, source: str, distribution: str, version: str) -> dict:
    """Install a plugin module as a distribution with an ``rlseg`` entry point under ``folder``;
    returns the environment that makes a subprocess see it."""
    (folder / f"{module}.py").write_text(source)
    info = folder / f"{distribution.replace('-', '_')}-{version}.dist-info"
    info.mkdir()
    (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {distribution}\nVersion: {version}\n")
    (info / "entry_points.txt").write_text(f"[rlseg]\n{module.removeprefix('rlseg_')} = {module}\n")
    return {**os.environ, "PYTHONPATH": str(folder)}


@pytest.fixture(scope="session")
def sample_path() -> Path:
    return sample_dataset_path()


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="session")
def sample(registry, sample_path):
    return open_dataset(sample_path, registry.host)


@pytest.fixture(scope="session")
def cache(registry, tmp_path_factory) -> FeatureCache:
    return FeatureCache(tmp_path_factory.mktemp("cache"), make_extractor(registry))


@pytest.fixture(scope="session")
def train_features(cache, sample):
    return cache.load_all(sample.subset("train"), progress=False)


@pytest.fixture(scope="session")
def test_features(cache, sample):
    return cache.load_all(sample.subset("test"), progress=False)


@pytest.fixture(scope="session")
def scene_models(tmp_path_factory, registry, cache, train_features):
    """Models of the background and a few living-room objects trained on the sample."""
    from rlseg_core.trainer import train_categories

    folder = tmp_path_factory.mktemp("scene_models")
    train_categories(registry, cache, train_features, ["wall", "floor", "ceiling", "sofa", "table", "chair", "pillow"], folder, progress=False)
    return folder
