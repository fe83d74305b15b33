import filecmp
import itertools
import json
from dataclasses import replace

import numpy as np
import pytest
from helpers import PAPER_EXAMPLES, region_examples

from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.pipeline.features import make_extractor
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter
from rlseg_core.segmenter.examples import cooccurrence, example_pairs
from rlseg_core.segmenter.loading import load_segmenter
from rlseg_core.segmenter.model_store import load_ensembles, read_manifest
from rlseg_core.segmenter.trees import TreeEnsemble
from rlseg_core.training.categories import evaluate_binary, train_categories

pytestmark = pytest.mark.slow  # every test here trains models on the sample


def same_tree(a, b):
    cmp = filecmp.dircmp(a, b)
    return not (cmp.left_only or cmp.right_only or cmp.diff_files) and all(
        filecmp.cmp(a / f, b / f, shallow=False) for f in cmp.common_files
    )


@pytest.fixture(scope="module")
def models(tmp_path_factory, light_registry, cache, train_features):
    folder = tmp_path_factory.mktemp("models")
    train_categories(
        light_registry, cache, train_features, ["floor", "chair"], folder, progress=False
    )
    return folder


def test_adding_a_category_leaves_the_others_untouched(
    tmp_path_factory, models, light_registry, cache, train_features, test_features
):
    snapshot = tmp_path_factory.mktemp("snapshot")
    import shutil

    for name in ("floor", "chair"):
        shutil.copytree(models / name, snapshot / name)
    train_categories(light_registry, cache, train_features, ["bed"], models, progress=False)
    for name in ("floor", "chair"):
        assert same_tree(models / name, snapshot / name)
    loaded = {
        n: load_segmenter(light_registry, models, n, cache.extractor)
        for n in ("floor", "chair", "bed")
    }
    rows = {r["category"]: r for r in evaluate_binary(loaded, test_features)}
    assert set(rows) == {"floor", "chair", "bed"}
    assert rows["floor"]["jaccard_crf"] > 0.4  # floor is easy even from 24 training frames


def test_manifest_records_provenance(models, cache):
    manifest = json.loads((models / "chair" / "manifest.json").read_text())
    assert manifest["feature_hash"] == cache.extractor.feature_hash
    assert manifest["class_id"] == 5 and manifest["segmenter"] == "boosted_crf"
    assert set(manifest["versions"]) >= {"rlseg", "scikit-learn", "numpy"}
    metrics, weights = manifest["metrics"], manifest["crf_weights"]
    # the search starts from the unary alone (bias 0, no pairwise term), so it can only improve on
    # it
    assert metrics["holdout_jaccard_crf"] >= metrics["holdout_jaccard_unary"]
    assert (
        weights["bias"] in manifest["params"]["bias_grid"]
        and weights["colour"] in manifest["params"]["crf_grid"]
    )


def test_training_is_deterministic(tmp_path, light_registry, cache, train_features, test_features):
    """Same data and seed: the same manifest (but for the zip containers' hashes) and
    predictions, whether chair computes its input rows itself (trained alone) or reads the
    ones training computed once for it and pillow."""
    for k, names in ((1, ["chair"]), (2, ["chair", "pillow"])):
        train_categories(
            light_registry, cache, train_features, names, tmp_path / str(k), progress=False
        )
    manifests = [
        json.loads((tmp_path / k / "chair" / "manifest.json").read_text()) for k in ("1", "2")
    ]
    for m in manifests:
        m.pop("files")
    assert manifests[0] == manifests[1]
    a, b = (
        load_segmenter(light_registry, tmp_path / k, "chair", cache.extractor) for k in ("1", "2")
    )
    for f in test_features:
        assert np.array_equal(a.unary(f), b.unary(f)) and np.array_equal(
            a.segment(f)[0], b.segment(f)[0]
        )


def test_tampered_model_file_is_refused(tmp_path, models, light_registry, cache):
    import shutil

    shutil.copytree(models / "chair", tmp_path / "chair")
    part = tmp_path / "chair" / "unary.npz"
    part.write_bytes(part.read_bytes()[:-10] + b"0123456789")
    with pytest.raises(
        ModelError, match=r"unary\.npz: content does not match the manifest's SHA-256"
    ):
        load_segmenter(light_registry, tmp_path, "chair", cache.extractor)


def test_model_from_another_feature_config_is_refused(models, light_registry):
    other = make_extractor(light_registry, superpixelizer="slic")
    with pytest.raises(ModelError, match="trained on feature config .* but the current config is"):
        load_segmenter(light_registry, models, "chair", other)


def test_missing_model_folder(tmp_path, light_registry, cache):
    with pytest.raises(ModelError, match="category 'sofa' has no trained model"):
        load_segmenter(light_registry, tmp_path, "sofa", cache.extractor)


def test_models_are_not_written_into_a_folder_holding_other_things(
    tmp_path, light_registry, cache, train_features
):
    from rlseg_core.segmenter.model_store import check_models_destination

    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "notes.txt").write_text("mine")
    with pytest.raises(ModelError, match="src: holds 'notes.txt', which is no category model"):
        train_categories(light_registry, cache, train_features, ["floor"], tmp_path / "src")
    with pytest.raises(ModelError, match="holds 'src', which is no category model"):
        train_categories(light_registry, cache, train_features, ["floor"], tmp_path)
    assert [p.name for p in tmp_path.rglob("*")] == ["src", "notes.txt"]
    with pytest.raises(ModelError, match="notes.txt: is a file"):
        check_models_destination(tmp_path / "src" / "notes.txt")
    # a pack: category folders, pack.json, policies and hidden work folders
    pack = tmp_path / "pack"
    for folder in ("wall", "policies", ".fold-models"):
        (pack / folder).mkdir(parents=True)
    (pack / "wall" / "manifest.json").write_text("{}")
    (pack / "pack.json").write_text("{}")
    check_models_destination(pack)
    check_models_destination(tmp_path / "new")


def test_category_without_positive_regions(tmp_path, light_registry, cache, train_features):
    with pytest.raises(RlsegError, match="no positive training regions"):
        train_categories(
            light_registry, cache, train_features, ["bathtub"], tmp_path, progress=False
        )


def test_empty_frame_list(tmp_path, light_registry, cache):
    with pytest.raises(RlsegError, match="no training frames"):
        train_categories(light_registry, cache, [], ["chair"], tmp_path, progress=False)


def test_unlabelled_training_frames_are_named(tmp_path, light_registry, cache, train_features):
    from dataclasses import replace

    frames = [
        replace(f, label_hist=None) if i in (2, 5) else f for i, f in enumerate(train_features)
    ]
    names = f"{frames[2].frame_id}, {frames[5].frame_id}"
    with pytest.raises(
        RlsegError, match=rf"2 of the {len(frames)} training frames have no labels \({names}\)"
    ):
        train_categories(light_registry, cache, frames, ["chair"], tmp_path, progress=False)


def test_cooccurrence_mining_prefers_classes_seen_together(train_features, light_registry):
    cooc = cooccurrence(train_features, 40)
    assert cooc[4, 18] > 0 and cooc[4, 4] == sum(
        f.label_hist[:, 4].sum() > 0 for f in train_features
    )
    X, y = region_examples(train_features, 4, cooc, np.random.default_rng(0))
    assert 0.4 < y.mean() <= 0.5 + 1e-9


def test_min_negatives_draws_at_least_that_many(train_features):
    cooc = cooccurrence(train_features, 40)
    args = dict(negative_ratio=1.0, negative_frames="all")
    _, y = region_examples(train_features, 4, cooc, np.random.default_rng(0), **args)
    _, y_more = region_examples(
        train_features, 4, cooc, np.random.default_rng(0), min_negatives=600, **args
    )
    assert y.sum() == y_more.sum() < 600 and (1 - y_more).sum() == 600
    _, y_all = region_examples(
        train_features, 4, cooc, np.random.default_rng(0), min_negatives=10**9, **args
    )
    candidates = sum(
        int(((f.label_hist[:, 1:].sum(1) > 0) & (f.region_fraction(4) < 0.2)).sum())
        for f in train_features
    )
    assert (1 - y_all).sum() == candidates


def test_a_half_positive_fraction_makes_every_labelled_region_a_candidate(train_features):
    """At 0.5 a labelled region is a positive or a candidate negative unless exactly half of it
    is the class; at the paper's 0.8 the regions between 20% and 80% are left out."""
    cooc = cooccurrence(train_features, 40)
    args = {**PAPER_EXAMPLES, "negative_frames": "all", "min_negatives": 10**9}
    counts = {}
    for fraction in (0.5, 0.8):
        pairs = example_pairs(
            train_features,
            4,
            cooc,
            np.random.default_rng(0),
            **{**args, "positive_fraction": fraction},
        )  # every candidate negative is drawn
        counts[fraction] = (len(pairs.positives), len(pairs.negatives))
    labelled = [f.label_hist[:, 1:].sum(1) > 0 for f in train_features]
    kept = sum(
        int((m & (f.region_fraction(4) != 0.5)).sum())
        for f, m in zip(train_features, labelled, strict=True)
    )
    assert sum(counts[0.5]) == kept
    assert counts[0.5][0] > counts[0.8][0] and counts[0.5][1] > counts[0.8][1]


def test_examples_are_the_frames_own_rows(train_features):
    """Only the chosen rows are gathered: the same as stacking every frame's rows and picking."""
    cooc = cooccurrence(train_features, 40)
    X, y = region_examples(
        train_features,
        4,
        cooc,
        np.random.default_rng(0),
        negative_frames="all",
        min_negatives=10**9,
    )
    labelled = [f.label_hist[:, 1:].sum(1) > 0 for f in train_features]
    pos = np.concatenate(
        [
            f.X[m & (f.region_fraction(4) > 0.8)]
            for f, m in zip(train_features, labelled, strict=True)
        ]
    )
    neg = np.concatenate(
        [
            f.X[m & (f.region_fraction(4) < 0.2)]
            for f, m in zip(train_features, labelled, strict=True)
        ]
    )
    assert np.array_equal(X[y == 1], pos)  # positives in frame and region order

    def rows_sorted(a):
        return a[np.lexsort(a.T[::-1])]

    assert np.array_equal(rows_sorted(X[y == 0]), rows_sorted(neg))  # every candidate, shuffled


def test_graph_cut_is_the_exact_minimum():
    rng = np.random.default_rng(3)
    n = 8
    edges = np.array([(i, j) for i, j in itertools.combinations(range(n), 2) if rng.random() < 0.5])
    graph = crf.RegionGraph(edges, rng.random(len(edges)), rng.random(len(edges)))
    weights = crf.CRFWeights(bias=-0.7, colour=0.7, spatial=0.4)
    prob = rng.random(n)

    def energy(x):
        p = 1 / (1 + np.exp(-(np.log(prob / (1 - prob)) + weights.bias)))
        unary = -np.log(np.where(x, p, 1 - p)).sum()
        cut = x[edges[:, 0]] != x[edges[:, 1]]
        return (
            unary
            + (weights.colour * graph.colour_affinity + weights.spatial * graph.spatial_affinity)[
                cut
            ].sum()
        )

    best = min((np.array(b, bool) for b in itertools.product([0, 1], repeat=n)), key=energy)
    assert np.array_equal(crf.solve(prob, graph, weights), best)


def test_presence_is_higher_on_components_that_are_the_object(
    models, light_registry, cache, train_features
):
    from rlseg_core.regions.reductions import components
    from rlseg_core.segmenter.presence import component_targets

    chair = load_segmenter(light_registry, models, "chair", cache.extractor)
    scores = {0: [], 1: []}
    for f in train_features:
        mask, prob = chair.segment(f)
        out = chair.presence(f, mask, prob)
        assert out["present"] == (max(out["components"]) if out["components"] else 0.0)
        if out["components"]:
            for target, p in zip(
                component_targets(f, components(f, mask), 5), out["components"], strict=True
            ):
                scores[int(target)].append(p)
    assert scores[0] and scores[1]
    assert np.mean(scores[1]) > np.mean(scores[0]) + 0.1


def test_training_on_a_dask_cluster(tmp_path, light_registry, cache, train_features):
    distributed = pytest.importorskip("dask.distributed")
    from joblib import parallel_config

    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster),
    ):
        with parallel_config(backend="dask"):
            rows = train_categories(
                light_registry,
                cache,
                train_features,
                ["floor", "chair"],
                tmp_path,
                jobs=2,
                progress=False,
            )
    assert [r["category"] for r in rows] == ["floor", "chair"]
    train_categories(
        light_registry,
        cache,
        train_features,
        ["floor", "chair"],
        tmp_path / "serial",
        jobs=1,
        progress=False,
    )
    for name in ("floor", "chair"):
        on_cluster, serial = (
            read_manifest(tmp_path / name),
            read_manifest(tmp_path / "serial" / name),
        )
        assert {k: v for k, v in on_cluster.items() if k != "files"} == {
            k: v for k, v in serial.items() if k != "files"
        }
        a, b = (
            load_ensembles(tmp_path / name, on_cluster),
            load_ensembles(tmp_path / "serial" / name, serial),
        )
        assert a.keys() == b.keys()
        for part in a:
            assert all(
                np.array_equal(x, y)
                for x, y in zip(a[part].arrays().values(), b[part].arrays().values(), strict=True)
            )


def test_gradient_boosting_unary_saves_and_loads_as_plain_arrays(
    tmp_path, light_registry, cache, train_features, test_features
):
    from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter

    model = BoostedCRFSegmenter(
        light_registry.category("floor"),
        cache.extractor.feature_names,
        classifier="hgb",
        n_estimators=30,
    )
    model.fit(train_features, cooccurrence(train_features, 40))
    model.save(tmp_path / "floor", cache.extractor.feature_hash, "x")
    loaded = BoostedCRFSegmenter.load(
        tmp_path / "floor",
        light_registry.category("floor"),
        cache.extractor.feature_names,
        cache.extractor.feature_hash,
    )
    f = test_features[0]
    assert np.allclose(loaded.unary(f), model.unary(f))
    assert loaded.posterior_ == model.posterior_


def chair_hgb(registry, names, **params):
    """An unfitted chair segmenter with a gradient-boosting unary."""
    return BoostedCRFSegmenter(registry.category("chair"), names, classifier="hgb", **params)


@pytest.mark.parametrize(
    "params",
    [
        {"hgb_learning_rate": 0.0},
        {"learning_rate": -0.5},
        {"positive_fraction": 0.4},  # a region could be both a positive and a negative
        {"positive_fraction": 1.5},
        {"positive_fraction": float("nan")},
        {"crf_grid": [1.0, -1.0]},  # a negative pairwise weight: the graph cut is not exact
        {"bias_grid": 1.0},
        {"n_estimators": 2.5},
        {"n_estimators": True},
        {"max_depth": "6"},
        {"max_positives": 0},
        {"negative_ratio": 0.0},
        {"min_negatives": -1},
        {"presence_estimators": 0},
        {"negative_frames": "some"},
        {"context": "vertical"},  # a name, not a list of names
        {"seed": -1},
        {"n_trees": 300},  # not a parameter
        {"refit": True},  # removed: only its value that behaves as the segmenter does is read
        {"max_bins": 63},
        {"mining": "random"},
        {"early_stopping": 0},  # not False
    ],
)
def test_bad_segmenter_settings_are_refused(light_registry, cache, params):
    with pytest.raises(ParameterError, match=next(iter(params))):
        BoostedCRFSegmenter(
            light_registry.category("chair"), cache.extractor.feature_names, **params
        )


def test_a_larger_hgb_learning_rate_fits_the_examples_in_fewer_trees(
    light_registry, cache, train_features
):
    from sklearn.metrics import log_loss

    names, cooc = cache.extractor.feature_names, cooccurrence(train_features, 40)
    X, y = region_examples(train_features, 5, cooc, np.random.default_rng(0))
    losses = {}
    for rate in (0.05, 0.3):
        model = chair_hgb(light_registry, names, n_estimators=10, hgb_learning_rate=rate)
        unary = TreeEnsemble.from_estimator(model._new_classifier().fit(X, y))
        losses[rate] = log_loss(y, 1 / (1 + np.exp(-unary.decision_function(X))))
    assert losses[0.3] < losses[0.05]


def test_a_model_file_from_before_a_new_parameter_is_still_current(
    tmp_path, models, light_registry, cache, train_features
):
    import shutil

    from rlseg_core.segmenter.loading import make_segmenter, training_fingerprint
    from rlseg_core.training.categories import is_current

    folder = tmp_path / "floor"
    shutil.copytree(models / "floor", folder)
    fingerprint = training_fingerprint(train_features)
    model = make_segmenter(light_registry, "floor", cache.extractor.feature_names)
    assert is_current(folder, model, cache.extractor.feature_hash, fingerprint)
    manifest = json.loads((folder / "manifest.json").read_text())
    del manifest["params"]["holdout"]  # as written before the parameter existed
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert is_current(folder, model, cache.extractor.feature_hash, fingerprint)
    manifest["params"]["refit"] = False  # a removed parameter at what the segmenter does
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert is_current(folder, model, cache.extractor.feature_hash, fingerprint)
    manifest["params"]["holdout"] = 0.3  # another value is another model
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert not is_current(folder, model, cache.extractor.feature_hash, fingerprint)
    manifest["params"].update(holdout=0.25, refit=True)  # so is a removed lever switched on
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert not is_current(folder, model, cache.extractor.feature_hash, fingerprint)
    manifest["params"]["no_such_parameter"] = 1
    (folder / "manifest.json").write_text(json.dumps(manifest))
    assert not is_current(folder, model, cache.extractor.feature_hash, fingerprint)


def test_categories_without_a_positive_region_are_untrainable(
    light_registry, cache, train_features
):
    from dataclasses import replace

    from rlseg_core.segmenter.loading import make_segmenter
    from rlseg_core.training.categories import trainable_categories

    names = cache.extractor.feature_names
    labelled = [f for f in train_features if f.label_hist[:, 4].sum() > 0]
    assert labelled  # bed is labelled in the sample ...
    assert trainable_categories(light_registry, train_features, ["bed", "otherprop"], names) == (
        ["bed"],
        ["otherprop"],
    )
    # ... but no region can be more than 100% bed: the category is listed, not trained
    strict = replace(light_registry.categories["bed"], params={"positive_fraction": 1.0})
    light_registry.categories["bed"], original = strict, light_registry.categories["bed"]
    try:
        assert trainable_categories(light_registry, train_features, ["bed", "chair"], names) == (
            ["chair"],
            ["bed"],
        )
        with pytest.raises(RlsegError, match="no positive training regions"):
            make_segmenter(light_registry, "bed", names).fit(
                train_features, cooccurrence(train_features, 40)
            )
    finally:
        light_registry.categories["bed"] = original


def test_a_category_is_untrainable_when_its_only_positive_frame_is_held_out(
    light_registry, cache, train_features
):
    from rlseg_core.segmenter.loading import make_segmenter

    names = cache.extractor.feature_names
    model = make_segmenter(light_registry, "bed", names)
    cut = model.params["positive_fraction"]
    positive = next(f for f in train_features if (f.region_fraction(4) > cut).any())
    others = [f for f in train_features if not (f.region_fraction(4) > cut).any()]
    # the one positive frame at every position: fit holds out a fixed share of the positions
    lists = [others[:i] + [positive] + others[i:] for i in range(len(others) + 1)]
    held = [frames for frames in lists if not model.can_fit(frames)]
    assert len(held) == round(model.params["holdout"] * len(lists[0])) > 0
    with pytest.raises(RlsegError, match="no positive training regions"):
        model.fit(held[0], cooccurrence(held[0], 40))


def test_posterior_estimates_the_share_of_class_pixels_over_every_region(
    light_registry, cache, train_features, test_features
):
    """A unary trained and calibrated on as many negatives as positives overstates how much of
    the frame is chair; the posterior, refitted on every held-out region, does not."""
    chair = BoostedCRFSegmenter(
        light_registry.category("chair"),
        cache.extractor.feature_names,
        classifier="hgb",
        n_estimators=30,
        max_depth=2,
        context=(),
        max_positives=None,
        positive_fraction=0.8,
        negative_ratio=1.0,
        min_negatives=0,
        negative_frames="all",
    ).fit(train_features, cooccurrence(train_features, 40))
    cid = light_registry.category("chair").class_id
    labelled = np.concatenate([f.label_hist[:, 1:].sum(axis=1) for f in test_features])
    share = np.concatenate([f.region_fraction(cid) for f in test_features])
    prob = np.concatenate([chair.unary(f) for f in test_features])
    posterior = chair.posterior(prob)
    truth = np.average(share, weights=labelled)
    assert abs(np.average(posterior, weights=labelled) - truth) < 0.5 * abs(
        np.average(prob, weights=labelled) - truth
    )
    # a monotone map of the unary: the order of the regions is kept
    order = np.argsort(prob, kind="stable")
    assert np.all(np.diff(posterior[order]) >= 0)


def test_searched_crf_weights_are_what_the_model_segments_with_and_scores_best(
    tmp_path, light_registry, cache, train_features, test_features
):
    names, category = cache.extractor.feature_names, light_registry.category("floor")
    model = BoostedCRFSegmenter(category, names, n_estimators=20, min_negatives=2000)
    model.fit(train_features, cooccurrence(train_features, 40))
    w = model.crf_weights_
    assert (w.colour_scale, w.spatial_scale) == (10.0, 0.3)
    assert w.bias in model.params["bias_grid"] and w.colour in model.params["crf_grid"]
    model.save(tmp_path / "floor", cache.extractor.feature_hash, "x")
    loaded = BoostedCRFSegmenter.load(
        tmp_path / "floor", category, names, cache.extractor.feature_hash
    )
    assert loaded.crf_weights_ == w
    for f in test_features[:3]:
        prob = model.unary(f)
        assert np.array_equal(
            loaded.segment(f)[0], crf.solve(prob, crf.RegionGraph.from_features(f, w), w)
        )
    # the search's best score is that of the weights it returns, and no single-candidate
    # change of its last step (the bias) scores higher
    probs = [model.unary(f) for f in test_features]

    def score(weights):
        masks = [
            crf.solve(q, crf.RegionGraph.from_features(f, weights), weights)
            for q, f in zip(probs, test_features, strict=True)
        ]
        return pooled_jaccard(test_features, masks, category.class_id)

    searched, metrics = model._fit_crf(test_features, probs)
    assert metrics["holdout_jaccard_crf"] == pytest.approx(score(searched))
    assert score(searched) == max(
        score(replace(searched, bias=b)) for b in model.params["bias_grid"]
    )


def test_frames_labelled_with_the_class_alone_give_no_negatives_and_say_so():
    from helpers import chain_features, paper_pairs

    # a bed region and two unlabelled ones, as a frame labelled only for beds is
    frames = [chain_features([4, 0, 0], sizes=[100, 50, 50])]
    cooc = cooccurrence(frames, 40)
    with pytest.raises(RlsegError, match="label the regions around it as their own classes"):
        paper_pairs(frames, 4, cooc, np.random.default_rng(0))
