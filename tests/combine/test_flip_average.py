"""Flip averaging: each frame is also segmented as its left-right mirror, and every category's
unary averaged with the mirror's before its CRF."""

import json
import warnings
from dataclasses import replace

import numpy as np
import pytest

from rlseg_core import Segmenter
from rlseg_core.cli import main
from rlseg_core.combine.mdp import observe
from rlseg_core.errors import ParameterError
from rlseg_core.regions.reductions import from_mirror
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.categories import evaluate_binary


def test_a_mirrored_frame_flips_every_array_and_the_principal_point(sample):
    frame = sample[0]
    mirror = frame.mirrored()
    assert np.array_equal(mirror.rgb, frame.rgb[:, ::-1])
    assert np.array_equal(mirror.depth, frame.depth[:, ::-1], equal_nan=True)
    assert np.array_equal(mirror.label, frame.label[:, ::-1])
    width = frame.shape[1]
    assert mirror.intrinsics.cx == pytest.approx(width - 1 - frame.intrinsics.cx)
    assert mirror.intrinsics.fx == frame.intrinsics.fx and mirror.frame_id == frame.frame_id
    assert mirror.content_hash != frame.content_hash
    assert mirror.mirrored().content_hash == frame.content_hash


def test_values_read_off_a_mirror_map_back_region_by_region(test_features):
    f = test_features[0]
    values = np.random.default_rng(0).random(f.n_regions)
    # a stand-in mirror whose regions are exactly the frame's flipped: every region reads its
    # own value back
    assert np.allclose(from_mirror(f, replace(f, regions=f.regions[:, ::-1]), values), values)
    with pytest.raises(ParameterError, match="a mirror has the frame's size"):
        from_mirror(f, replace(f, regions=f.regions[:, :-1]), values)


def test_the_averaged_unary_lies_between_the_frames_and_its_mirrors(
    registry, cache, sample, scene_models
):
    model = load_models(registry, scene_models, ["chair"], cache.extractor)["chair"]
    frame = sample.subset("test")[0]
    f, m = cache.get(frame), cache.get(frame.mirrored())
    own = model.unary(f)
    mirrored = model._probability(from_mirror(f, m, model._decision(model.design(m))))
    both = model.unary(f, mirror=m)
    assert both.shape == own.shape and not np.allclose(both, own)
    assert not np.allclose(both, mirrored)  # the mean of the two, not either one
    low, high = np.minimum(own, mirrored), np.maximum(own, mirrored)
    assert np.all(both >= low - 1e-12) and np.all(both <= high + 1e-12)
    # averaging with a mirror that is the frame itself, flipped, changes nothing
    same = replace(f, regions=f.regions[:, ::-1])
    assert np.allclose(model.unary(f, mirror=same), own)
    mask, prob = model.segment(f, mirror=m)
    assert np.array_equal(prob, both) and mask.shape == own.shape


def test_a_segmenter_without_mirror_support_is_refused_by_name(test_features, registry, cache):
    class Plain:
        name = "plain"
        category = registry.category("chair")

        def segment(self, features):
            mask = np.zeros(features.n_regions, bool)
            return mask, np.zeros(features.n_regions)

    f = test_features[0]
    with pytest.raises(ParameterError, match="category 'chair': its segmenter 'plain'"):
        observe(f, {"chair": Plain()}, mirror=f)
    with pytest.raises(ParameterError, match="category 'chair': its segmenter 'plain'"):
        evaluate_binary({"chair": Plain()}, [f], mirrors=[f])
    # without flip averaging it is scored as any segmenter
    (row,) = evaluate_binary({"chair": Plain()}, [f])
    assert row["category"] == "chair" and row["jaccard_crf"] == 0.0


def test_the_api_flip_averages_when_asked_and_is_deterministic(sample, scene_models):
    frame = sample.subset("test")[0]
    rgb, depth = frame.rgb, np.nan_to_num(frame.depth * 1000).astype(np.uint16)
    plain = Segmenter.load(scene_models, labels="wall,floor,chair,sofa")
    flipped = Segmenter.load(scene_models, labels="wall,floor,chair,sofa", flip_average=True)
    a, b = flipped.segment(rgb, depth), flipped.segment(rgb, depth)
    assert np.array_equal(a.label, b.label) and a.label.shape == rgb.shape[:2]
    base = plain.segment(rgb, depth)
    assert not all(
        np.allclose(a.probabilities[n], base.probabilities[n]) for n in base.probabilities
    )


def test_evaluate_with_flip_averaging_reports_it(capsys, sample_path, scene_models, cache):
    argv = ["evaluate", str(sample_path), "--models", str(scene_models)]
    argv += ["--cache", str(cache.folder.parent), "--labels", "wall,floor,sofa,chair", "--json"]
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert main([*argv, "--flip-average"]) == 0
    flipped = json.loads(capsys.readouterr().out)
    assert flipped["flip_average"] is True and plain["flip_average"] is False
    assert flipped["frames"] == plain["frames"] == 16
    assert flipped["per_class_iou"] != plain["per_class_iou"]
    assert 0 < flipped["pixel_accuracy"] <= 100


def test_eval_binary_with_flip_averaging_scores_the_averaged_masks(
    capsys, sample_path, sample, scene_models, cache, registry
):
    from rlseg_core.metrics import pooled_jaccard

    argv = ["eval-binary", str(sample_path), "--models", str(scene_models)]
    argv += ["--cache", str(cache.folder.parent), "--categories", "chair,sofa", "--json"]
    assert main([*argv, "--flip-average"]) == 0
    flipped = json.loads(capsys.readouterr().out)
    assert main(argv) == 0
    plain = json.loads(capsys.readouterr().out)
    assert flipped["flip_average"] is True and plain["flip_average"] is False
    test = sample.subset("test")
    frames = [cache.get(frame) for frame in test]
    mirrors = [cache.get(frame.mirrored()) for frame in test]
    models = load_models(registry, scene_models, ["chair", "sofa"], cache.extractor)
    for row, plain_row in zip(flipped["categories"], plain["categories"], strict=True):
        model, cid = models[row["category"]], row["class_id"]
        crf = [model.segment(f, mirror=m)[0] for f, m in zip(frames, mirrors, strict=True)]
        assert row["jaccard_crf"] == pytest.approx(100 * pooled_jaccard(frames, crf, cid))
        plain_crf = [model.segment(f)[0] for f in frames]
        assert plain_row["jaccard_crf"] == pytest.approx(
            100 * pooled_jaccard(frames, plain_crf, cid)
        )
    assert flipped["categories"] != plain["categories"]


def test_train_policy_learns_from_the_scenes_frames_flip_averaged_when_asked(
    capsys, tmp_path, sample_path, sample, scene_models, cache, registry
):
    from rlseg_core.combine.policy import load_policy
    from rlseg_core.combine.scenario import scenario_for
    from rlseg_core.pipeline.run import observe_frames
    from rlseg_core.training.scenes import cross_validate

    actions = ["sofa", "table", "chair", "pillow"]
    argv = ["train-policy", str(sample_path), "--models", str(scene_models)]
    argv += ["--cache", str(cache.folder.parent), "--scene", "living_room"]
    argv += ["--labels", ",".join(actions), "--folds", "2"]
    files = {}
    for flip in (False, True):
        files[flip] = tmp_path / f"policy_{flip}.json"
        assert main([*argv, "-o", str(files[flip])] + ["--flip-average"] * flip) == 0
        assert f"written to {files[flip]}" in capsys.readouterr().out
    scene = [f for f in sample.subset("test") if f.scene == "living_room"]
    frames = [cache.get(f) for f in scene]
    scenario = scenario_for(
        registry, registry.choose(labels=",".join(actions), scene="living_room")
    )
    models = load_models(registry, scene_models, scenario.names, cache.extractor)
    for flip, path in files.items():
        policy, data = load_policy(path, registry, scenario.actions)
        assert policy.name == "lspi" and policy.weights is not None
        assert data["flip_average"] is flip
        assert data["frames"] == [f.frame_id for f in frames] and len(frames) == 8
        mirrors = [cache.get(f.mirrored()) for f in scene] if flip else None
        observed = observe_frames(frames, models, progress=False, mirrors=mirrors)
        expected = cross_validate(registry, scenario, observed, list(data["cross_validation"]), 2)
        for name, curve in data["cross_validation"].items():
            assert curve == pytest.approx(expected[name]["curve"])
    plain, flipped = (load_policy(files[f], registry)[1] for f in (False, True))
    assert plain["cross_validation"] != flipped["cross_validation"]
    labels = ",".join(actions)
    with pytest.warns(UserWarning, match="learned from flip-averaged masks, but this run segments"):
        Segmenter.load(scene_models, labels=labels, policy_file=files[True])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        Segmenter.load(scene_models, labels=labels, policy_file=files[True], flip_average=True)
        Segmenter.load(scene_models, labels=labels, policy_file=files[False])
    # a subset of the policy's actions: its state still holds the masks of all four
    seg = Segmenter.load(scene_models, labels="wall,floor,sofa,chair", policy_file=files[False])
    policy = load_policy(files[False], registry)[0]
    allowed = [actions.index("sofa"), actions.index("chair")]
    for frame in scene[:3]:
        result = seg.segment(frame.rgb, frame.depth, frame.intrinsics)
        # the frame as the API sees it: without labels (they take part in its seeds)
        features = cache.extractor.extract(replace(frame, label=None))
        expected = [actions[a] for a in policy.order(observe(features, models), allowed)]
        assert result.order == ["wall", "floor", *expected]
    # scored on the frames it learned from, the policy's scores are said to be in-sample
    assert sorted(f.content_key for f in frames) == plain["frame_keys"]
    argv = ["evaluate", str(sample_path), "--models", str(scene_models), "--labels", labels]
    argv += ["--cache", str(cache.folder.parent), "--policy-file", str(files[False])]
    assert main(argv) == 0
    said = f"rlseg: warning: 8 of the 16 frames scored ({', '.join(data['frames'][:5])}, ...) are "
    assert said + "among the frames the policy learned from: their scores are in-sample" in (
        capsys.readouterr().err
    )
    assert main([*argv, "--split", "train"]) == 0
    assert "in-sample" not in capsys.readouterr().err
