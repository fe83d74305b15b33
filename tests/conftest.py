"""Shared fixtures: the bundled real NYUv2 sample, its registry, cached features, trained models."""

from pathlib import Path

import pytest
import yaml

from rlseg_core.config.registry import Registry, default_registry_path
from rlseg_core.io.cache import FeatureCache
from rlseg_core.io.dataset import open_dataset, sample_dataset_path
from rlseg_core.regions.features import make_extractor

#: Fixtures that train category models on the sample (seconds to a minute each, once a session
#: or module); every test that uses one is marked ``slow``.
TRAINING_FIXTURES = {"scene_models", "models"}


def pytest_collection_modifyitems(items):
    for item in items:
        if TRAINING_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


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
    from rlseg_core.segmenter.training import train_categories

    folder = tmp_path_factory.mktemp("scene_models")
    train_categories(
        registry,
        cache,
        train_features,
        ["wall", "floor", "ceiling", "sofa", "table", "chair", "pillow"],
        folder,
        progress=False,
    )
    return folder


@pytest.fixture(scope="session")
def small_registry(tmp_path_factory):
    """The built-in registry cut to six categories and one scene, with fewer boosting rounds."""
    data = yaml.safe_load(default_registry_path().read_text())
    keep = ["wall", "floor", "ceiling", "bed", "pillow", "chair"]
    data["categories"] = {k: v for k, v in data["categories"].items() if k in keep}
    data["scenes"] = {"bedroom": ["bed", "pillow", "chair"]}
    data["defaults"]["segmenter_params"]["n_estimators"] = 40
    path = tmp_path_factory.mktemp("registry") / "registry.yaml"
    path.write_text(yaml.safe_dump(data))
    return path
