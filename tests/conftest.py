"""Shared fixtures: the bundled real NYUv2 sample, its registry, cached features, trained models."""

import hashlib
import os
from pathlib import Path

import pytest
from helpers import SCENE_MODEL_CATEGORIES, registry_file
from threadpoolctl import threadpool_limits

from rlseg_core.config.registry import Registry
from rlseg_core.io.dataset import open_dataset, sample_dataset_path
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.regions.cache import FeatureCache

#: Fixtures that train category models on the sample (seconds each, once a session or module);
#: every test that uses one is marked ``slow``.
TRAINING_FIXTURES = {"scene_models", "models"}


def pytest_configure(config):
    """One thread per test worker: the suite runs on every core through pytest-xdist, and a
    worker's histogram gradient boosting would otherwise start an OpenMP thread per core, whose
    waits spin against the other workers' threads (the suite took several times as long).
    OpenMP reads its thread count when scikit-learn first loads it, after this hook; the BLAS
    libraries numpy has loaded already are limited in place."""
    if os.environ.get("PYTEST_XDIST_WORKER"):
        os.environ["OMP_NUM_THREADS"] = "1"
        threadpool_limits(1)


def pytest_collection_modifyitems(items):
    for item in items:
        if TRAINING_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.slow)


def _tree_digest(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture(scope="session", autouse=True)
def inputs_stay_unchanged():
    """No test may change the bundled sample or the installed pack (their files are what
    every other test reads): each worker compares their content before and after its tests."""
    from rlseg_core.segmenter.pack import installed_pack_path

    folders = (sample_dataset_path(), installed_pack_path())
    before = [_tree_digest(f) for f in folders]
    yield
    for folder, digest in zip(folders, before, strict=True):
        assert _tree_digest(folder) == digest, f"{folder}: changed by the tests"


@pytest.fixture(scope="session")
def sample_path() -> Path:
    return sample_dataset_path()


@pytest.fixture(scope="session")
def registry() -> Registry:
    return Registry()


@pytest.fixture(scope="session")
def light_registry_path(tmp_path_factory) -> Path:
    """The built-in registry, every category and scene, with :data:`helpers.TEST_ROUNDS` rounds."""
    return registry_file(tmp_path_factory.mktemp("light_registry"))


@pytest.fixture(scope="session")
def light_registry(light_registry_path) -> Registry:
    return Registry(light_registry_path)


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
    """Models of the background and a few living-room objects trained on the sample with the
    built-in settings, as a user's would be: the API and CLI tests that use them check what the
    maps gain from filling and from the overlap rule."""
    from rlseg_core.training.categories import train_categories

    folder = tmp_path_factory.mktemp("scene_models")
    train_categories(
        registry,
        cache,
        train_features,
        SCENE_MODEL_CATEGORIES,
        folder,
        progress=False,
    )
    return folder


@pytest.fixture(scope="session")
def small_registry(tmp_path_factory) -> Path:
    """The built-in registry cut to six categories and one scene, with :data:`helpers.TEST_ROUNDS`
    rounds."""
    return registry_file(
        tmp_path_factory.mktemp("registry"),
        keep=["wall", "floor", "ceiling", "bed", "pillow", "chair"],
        scenes={"bedroom": ["bed", "pillow", "chair"]},
    )
