"""Model files: plain arrays equal to the estimators they came from, and every attack refused."""

import json
import shutil

import numpy as np
import pytest
from helpers import region_examples

from rlseg_core.config.registry import config_from_dict
from rlseg_core.errors import ModelError, RegistryError
from rlseg_core.segmenter.examples import cooccurrence
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.segmenter.model_store import (
    category_folder,
    load_ensembles,
    read_manifest,
    save_model_folder,
    sha256,
)
from rlseg_core.segmenter.trees import TreeEnsemble, native_walk


@pytest.fixture(scope="module")
def examples(train_features):
    """Real region examples (floor vs the rest) of the bundled sample."""
    rng = np.random.default_rng(0)
    return region_examples(
        train_features, 2, cooccurrence(train_features, 40), rng, max_positives=1500
    )


def _estimators():
    from imblearn.ensemble import RUSBoostClassifier
    from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier
    from sklearn.tree import DecisionTreeClassifier

    return [
        AdaBoostClassifier(DecisionTreeClassifier(max_depth=3), n_estimators=40, random_state=0),
        HistGradientBoostingClassifier(max_iter=40, random_state=0),
        RUSBoostClassifier(DecisionTreeClassifier(max_depth=2), n_estimators=20, random_state=0),
    ]


@pytest.mark.parametrize("estimator", _estimators(), ids=lambda e: type(e).__name__)
def test_tree_ensemble_equals_the_estimator_it_was_made_from(tmp_path, examples, estimator):
    X, y = examples
    X_nan = X.copy()
    X_nan[::7, ::5] = np.nan  # histogram gradient boosting routes missing values by a learned side
    data = X_nan if "Hist" in type(estimator).__name__ else X
    estimator.fit(data, y)
    ensemble = TreeEnsemble.from_estimator(estimator)
    ensemble.save(tmp_path / "e.npz")
    loaded = TreeEnsemble.load(tmp_path / "e.npz")
    assert np.allclose(loaded.decision_function(data), estimator.decision_function(data), atol=1e-9)
    assert np.allclose(loaded.predict_proba(data), estimator.predict_proba(data)[:, 1], atol=1e-9)
    # the compiled walk, numpy's complete-tree walk and the node walk give the same bits,
    # missing values included
    assert native_walk() is not None  # the package was installed with its compiled walk
    fast = loaded.decision_function(data)
    assert np.array_equal(fast, loaded._walk_complete(data))
    assert np.array_equal(fast, loaded._walk_nodes(data))
    rows = np.asfortranarray(data[5:18])  # any memory layout; a row count that is no multiple of 8
    assert np.array_equal(loaded.decision_function(rows), fast[5:18])


def test_deep_ensembles_are_walked_node_by_node_with_the_same_numbers(examples, monkeypatch):
    from sklearn.ensemble import HistGradientBoostingClassifier

    from rlseg_core.segmenter import trees

    X, y = examples
    estimator = HistGradientBoostingClassifier(max_iter=10, max_leaf_nodes=63, random_state=0)
    estimator.fit(X, y)
    complete = TreeEnsemble.from_estimator(estimator).decision_function(X)
    monkeypatch.setattr(trees, "COMPLETE_DEPTH_LIMIT", 3)
    deep = TreeEnsemble.from_estimator(estimator)
    assert deep.depth > 3
    assert np.array_equal(deep.decision_function(X), complete)
    assert "_complete" not in vars(deep)  # its complete layout was never built
    assert np.allclose(complete, estimator.decision_function(X), atol=1e-9)


def test_without_the_compiled_walk_numpy_walks_with_the_same_numbers(examples, monkeypatch):
    from sklearn.ensemble import HistGradientBoostingClassifier

    from rlseg_core.segmenter import trees

    X, y = examples
    ensemble = TreeEnsemble.from_estimator(
        HistGradientBoostingClassifier(max_iter=30, max_depth=5, random_state=0).fit(X, y)
    )
    compiled = ensemble.decision_function(X)
    assert "_native_layout" in vars(ensemble)  # the compiled walk ran
    monkeypatch.setattr(trees, "native_walk", lambda: None)  # as where no compiler was found
    assert np.array_equal(ensemble.decision_function(X), compiled)


def test_feature_major_rows_are_copied_once_only_for_rows_nothing_can_change(examples):
    from sklearn.ensemble import HistGradientBoostingClassifier

    from rlseg_core.segmenter.trees import _feature_major

    X, y = examples
    ensemble = TreeEnsemble.from_estimator(
        HistGradientBoostingClassifier(max_iter=20, random_state=0).fit(X, y)
    )
    locked = np.array(X, np.float32)
    locked.flags.writeable = False
    first = _feature_major(locked)
    assert _feature_major(locked) is first  # shared by the categories of a frame
    assert np.array_equal(ensemble.decision_function(locked), ensemble.decision_function(X))
    writable = np.array(X)
    columns = _feature_major(writable)
    writable[:, 0] += 1.0  # rows that can change are copied on every call
    assert not np.array_equal(_feature_major(writable), columns)
    view = writable[:]
    view.flags.writeable = False  # a locked view of writable rows is not trusted either
    assert _feature_major(view) is not _feature_major(view)


def test_mean_of_ensembles_gives_the_mean_decision_value(examples):
    from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier
    from sklearn.tree import DecisionTreeClassifier

    X, y = examples
    parts = [
        TreeEnsemble.from_estimator(HistGradientBoostingClassifier(max_iter=15).fit(X, y)),
        TreeEnsemble.from_estimator(
            AdaBoostClassifier(DecisionTreeClassifier(max_depth=3), n_estimators=10).fit(X, y)
        ),
    ]
    mean = TreeEnsemble.mean(parts)
    expected = (parts[0].decision_function(X) + parts[1].decision_function(X)) / 2
    assert mean.feature.shape[0] == 25 and np.allclose(mean.decision_function(X), expected)
    with pytest.raises(ModelError, match="different widths"):
        TreeEnsemble.mean(
            [
                parts[0],
                TreeEnsemble.from_estimator(
                    HistGradientBoostingClassifier(max_iter=2).fit(X[:, :5], y)
                ),
            ]
        )


def _rewrite(folder, part, **changes):
    """Change arrays of a stored ensemble and re-sign the manifest, as an attacker would."""
    path = folder / f"{part}.npz"
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    arrays.update(changes)
    np.savez(path, **arrays)
    _resign(folder)


def _resign(folder):
    manifest = json.loads((folder / "manifest.json").read_text())
    for entry in manifest["files"].values():
        if (folder / entry["file"]).is_file():
            entry["sha256"] = sha256(folder / entry["file"])
    (folder / "manifest.json").write_text(json.dumps(manifest))


@pytest.fixture
def chair_copy(tmp_path, scene_models):
    shutil.copytree(scene_models / "chair", tmp_path / "chair")
    return tmp_path / "chair"


def _bad_left(left):
    bad = left.copy()
    bad[0, 0] = 10_000
    return bad


def _cycle(left):
    bad = left.copy()
    bad[0, 1] = 0  # node 1 points back to the root
    return bad


@pytest.mark.parametrize(
    "attack, message",
    [
        (lambda a: {"left": _bad_left(a["left"])}, "child indices must lie in"),
        (
            lambda a: {"feature": np.full_like(a["feature"], 9_999_999)},
            "split features must lie in",
        ),
        (lambda a: {"left": _cycle(a["left"])}, "children must come after it"),
        (
            lambda a: {"threshold": np.full_like(a["threshold"], np.nan)},
            "thresholds must not be NaN",
        ),
        (lambda a: {"value": np.full_like(a["value"], np.inf)}, "must be finite"),
        (lambda a: {"right": a["right"][:, :2]}, "has shape"),
        (lambda a: {"feature": a["feature"].astype(np.float64) + 0.5}, "has dtype float64"),
    ],
)
@pytest.mark.parametrize("part", ["unary", "presence"])
def test_tree_indices_and_values_are_checked_before_use(
    tmp_path, scene_models, registry, cache, part, attack, message
):
    name = "chair" if part == "unary" else "wall"  # the sample's wall has a presence classifier
    folder = tmp_path / name
    shutil.copytree(scene_models / name, folder)
    with np.load(folder / f"{part}.npz") as data:
        arrays = {k: data[k] for k in data.files}
    _rewrite(folder, part, **attack(arrays))
    with pytest.raises(ModelError, match=message):
        load_segmenter(registry, tmp_path, name, cache.extractor)


class _Payload:
    """An object whose unpickling would create a marker file."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def test_a_pickled_object_in_a_model_file_never_runs(chair_copy, registry, cache):
    marker = chair_copy.parent / "pwned"
    payload = np.empty(1, dtype=object)
    payload[0] = _Payload(marker)
    with np.load(chair_copy / "unary.npz") as data:
        arrays = {k: data[k] for k in data.files}
    arrays["feature"] = payload
    np.savez(chair_copy / "unary.npz", **arrays)  # numpy pickles object arrays when writing
    _resign(chair_copy)
    with pytest.raises(
        ModelError, match=r"unary.npz \(feature\): array of dtype object in the tree ensemble"
    ):
        load_segmenter(registry, chair_copy.parent, "chair", cache.extractor)
    assert not marker.exists()


@pytest.mark.parametrize(
    "file", ["../floor/unary.npz", "/etc/passwd", ".hidden.npz", "unary.skops"]
)
def test_manifest_part_paths_stay_inside_the_folder(chair_copy, registry, cache, file):
    manifest = json.loads((chair_copy / "manifest.json").read_text())
    manifest["files"]["unary"]["file"] = file
    (chair_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="expected a plain name ending in .npz inside the folder"):
        load_ensembles(chair_copy, read_manifest(chair_copy))


@pytest.mark.parametrize("name", ["../victim", "/tmp/victim", ".hidden", "a/b", "a\\b", ""])
def test_category_names_that_are_paths_are_refused(tmp_path, name):
    data = {
        "dataset": {"classes": ["wall", "floor"]},
        "background": ["wall"],
        "categories": {
            "wall": {"class": "wall", "segmenter": "boosted_crf"},
            name: {"class": "floor", "segmenter": "boosted_crf"},
        },
        "scenes": {},
    }
    with pytest.raises(RegistryError, match="category name"):
        config_from_dict(data)
    with pytest.raises(ModelError, match="not a plain folder name"):
        category_folder(tmp_path, name)


def test_saving_never_replaces_a_folder_that_is_not_a_model(tmp_path, scene_models):
    victim = tmp_path / "victim"
    victim.mkdir()
    (victim / "precious.txt").write_text("keep me")
    ensembles = load_ensembles(scene_models / "chair", read_manifest(scene_models / "chair"))
    with pytest.raises(ModelError, match="holds no manifest.json; refusing to replace it"):
        save_model_folder(victim, ensembles, {"category": "victim"})
    assert (victim / "precious.txt").read_text() == "keep me"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["victim"]


@pytest.mark.parametrize(
    "content, message",
    [
        ("[1, 2]", "must be a JSON object"),
        ('{"format": "rlseg-category/3", "sigmoid": [NaN, 1]}', "non-finite number NaN"),
        ("{", "not a valid model manifest"),
    ],
)
def test_malformed_manifests_are_clean_errors(chair_copy, registry, cache, content, message):
    (chair_copy / "manifest.json").write_text(content)
    with pytest.raises(ModelError, match=message):
        load_segmenter(registry, chair_copy.parent, "chair", cache.extractor)


@pytest.mark.parametrize("posterior", [[1.0], [1.0, "0"], None])
def test_a_posterior_that_is_not_two_numbers_is_refused(chair_copy, registry, cache, posterior):
    manifest = json.loads((chair_copy / "manifest.json").read_text())
    manifest["posterior"] = posterior
    (chair_copy / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(ModelError, match="key 'posterior' must be a list of 2 numbers within"):
        load_segmenter(registry, chair_copy.parent, "chair", cache.extractor)


def test_files_follow_the_users_umask(tmp_path, scene_models):
    import os

    old = os.umask(0o022)
    try:
        ensembles = load_ensembles(scene_models / "chair", read_manifest(scene_models / "chair"))
        save_model_folder(tmp_path / "chair", ensembles, {"category": "chair"})
    finally:
        os.umask(old)
    assert (tmp_path / "chair").stat().st_mode & 0o777 == 0o755
    assert (tmp_path / "chair" / "manifest.json").stat().st_mode & 0o777 == 0o644
    assert (tmp_path / "chair" / "unary.npz").stat().st_mode & 0o777 == 0o644
