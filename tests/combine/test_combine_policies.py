import itertools
import json
import subprocess
import sys

import numpy as np
import pytest
from helpers import chain_features, install_plugin, mask

from rlseg_core.combine.canvas import Canvas
from rlseg_core.combine.mdp import Episode, Observation, block_features, region_presence
from rlseg_core.combine.policy import (
    choose_policy,
    evaluate,
    load_policy,
    make_policy,
    save_policy,
)
from rlseg_core.combine.scenario import Scenario, scenario_for
from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.metrics import frequency_weighted_jaccard
from rlseg_core.pipeline.run import observe_frames
from rlseg_core.segmenter.loading import load_models
from rlseg_core.training.scenes import cross_validate


def test_small_object_on_a_big_one_wins_its_overlap_either_way():
    f = chain_features([4] * 8 + [18] * 2)  # a bed (4) with a pillow (18) on it
    bed, pillow = mask(10, range(10)), mask(10, [8, 9])
    for first, second in (((4, bed), (18, pillow)), ((18, pillow), (4, bed))):
        canvas = Canvas(f, overlap="size_ratio")
        canvas.add(*first)
        canvas.add(*second)
        assert canvas.label.tolist() == [4] * 8 + [18] * 2


def test_large_new_segment_loses_overlap_with_a_small_existing_one_and_vice_versa():
    f = chain_features([1] * 10)
    canvas = Canvas(f, overlap="size_ratio")
    canvas.add(5, mask(10, [0, 1, 2]))  # small segment A
    # big B overlaps A at region 2: |C|/|A| = 1/3 > |C|/|B| = 1/8
    canvas.add(7, mask(10, range(2, 10)))
    assert canvas.label.tolist() == [5, 5, 5] + [7] * 7
    canvas = Canvas(f, overlap="size_ratio")
    canvas.add(7, mask(10, range(0, 9)))  # big A
    canvas.add(5, mask(10, [8, 9]))  # small B: |C|/|B| = 1/2 > |C|/|A| = 1/9
    assert canvas.label.tolist() == [7] * 8 + [5, 5]


def test_probability_rule_gives_each_overlapped_region_to_the_more_probable_category():
    f = chain_features([1] * 6)
    canvas = Canvas(f, overlap="probability")
    canvas.add(7, mask(6, range(6)), np.array([0.9, 0.9, 0.4, 0.4, 0.6, 0.6]))
    # a small segment would win all its overlap by size ratio; here only where it is likelier
    canvas.add(5, mask(6, [1, 2, 3]), np.array([0.0, 0.8, 0.5, 0.3, 0.0, 0.0]))
    assert canvas.label.tolist() == [7, 7, 5, 7, 7, 7]
    assert canvas.prob.tolist() == [0.9, 0.9, 0.5, 0.4, 0.6, 0.6]
    twin = canvas.fork()
    twin.add(9, mask(6, [5]), np.array([0, 0, 0, 0, 0, 0.7]))
    assert twin.label[5] == 9 and canvas.label[5] == 7 and canvas.prob[5] == 0.6
    size_ratio = Canvas(f, overlap="size_ratio")
    size_ratio.add(7, mask(6, range(6)))
    size_ratio.add(5, mask(6, [1, 2, 3]))
    assert size_ratio.label.tolist() == [7, 5, 5, 5, 7, 7]


def _bed_and_pillow_labels(f, masks, probs, rules, **scores) -> dict:
    """Per overlap rule, the labels after laying wall, then bed and pillow in that order."""
    obs = Observation(f, masks, probs, {}, {}, {"wall": 1, "bed": 4, "pillow": 18}, **scores)
    labels = {}
    for rule in rules:
        episode = Episode(obs, Scenario(["wall"], ["bed", "pillow"], overlap=rule))
        episode.step(0)
        episode.step(1)
        labels[rule] = episode.canvas.label.tolist()
    return labels


def test_margin_rule_compares_probabilities_shifted_by_each_categorys_threshold():
    f = chain_features([1, 1, 4, 4, 18, 18])  # wall, bed, pillow
    masks = {"wall": mask(6, range(6)), "bed": mask(6, range(2, 6)), "pillow": mask(6, [4, 5])}
    probs = {
        "wall": np.full(6, 0.5),
        "bed": np.array([0, 0, 0.9, 0.9, 0.6, 0.6]),
        "pillow": np.array([0, 0, 0, 0, 0.3, 0.3]),  # a rare class: its mask is cut at a low p
    }
    shifts = {"wall": 0.0, "bed": 0.0, "pillow": 2.0}  # sigmoid(logit(0.3) + 2) = 0.76
    labels = _bed_and_pillow_labels(f, masks, probs, ("probability", "margin"), shifts=shifts)
    assert labels["probability"] == [1, 1, 4, 4, 4, 4]  # 0.6 beats the pillow's 0.3
    assert labels["margin"] == [1, 1, 4, 4, 18, 18]  # 0.3 shifted by +2 logits is 0.76
    # without shifts (an observation made elsewhere) the margin rule is the probability rule
    plain = Observation(f, masks, probs, {}, {}, {})
    assert plain.scores("pillow", "margin") is probs["pillow"]


def test_posterior_rule_compares_each_categorys_expected_share_of_the_region():
    f = chain_features([1, 1, 4, 4, 18, 18])  # wall, bed, pillow
    masks = {"wall": mask(6, range(6)), "bed": mask(6, range(2, 6)), "pillow": mask(6, [2, 3])}
    probs = {
        "wall": np.full(6, 0.5),
        "bed": np.array([0, 0, 0.6, 0.6, 0.6, 0.6]),
        "pillow": np.array([0, 0, 0.9, 0.9, 0, 0]),  # a rare class, trained on a rich sample
    }
    posteriors = {**probs, "pillow": np.array([0, 0, 0.2, 0.2, 0, 0])}
    rules = ("probability", "posterior")
    labels = _bed_and_pillow_labels(f, masks, probs, rules, posteriors=posteriors)
    assert labels["probability"] == [1, 1, 18, 18, 4, 4]  # the pillow's inflated 0.9 wins
    assert labels["posterior"] == [1, 1, 4, 4, 4, 4]  # it expects only a fifth of the pixels
    # an observation without posteriors compares the probabilities
    plain = Observation(f, masks, probs, {}, {}, {})
    assert plain.scores("pillow", "posterior") is probs["pillow"]


def test_presence_threshold_leaves_out_the_components_below_it():
    f = chain_features([1, 1, 4, 4, 18, 18])  # wall, bed, pillow
    masks = {"wall": mask(6, [0, 1]), "bed": mask(6, [2, 3, 4, 5]), "pillow": mask(6, [4, 5])}
    probs = {n: np.where(m, 0.8, 0.1) for n, m in masks.items()}
    probs["bed"] = np.array([0, 0, 0.8, 0.8, 0.9, 0.9])  # the bed would win the pillow's regions
    # the pillow's one component is likely present, the bed's one is not
    presence = {
        "wall": np.array([0.9, 0.9, 0, 0, 0, 0]),
        "bed": np.array([0, 0, 0.3, 0.3, 0.3, 0.3]),
        "pillow": np.array([0, 0, 0, 0, 0.7, 0.7]),
    }
    obs = Observation(
        f, masks, probs, {}, {}, {"wall": 1, "bed": 4, "pillow": 18}, component_presence=presence
    )
    assert obs.laid_mask("bed", 0.5).tolist() == [False] * 6
    assert obs.laid_mask("bed", 0.3).tolist() == masks["bed"].tolist()  # "at least" keeps 0.3

    def labels(threshold):
        episode = Episode(obs, Scenario(["wall"], ["bed", "pillow"], presence_threshold=threshold))
        episode.step(0)
        episode.step(1)
        return episode.canvas.label.tolist()

    assert labels(0.0) == [1, 1, 4, 4, 4, 4]
    assert labels(0.5) == [1, 1, 0, 0, 18, 18]  # the doubtful bed is not laid
    # an observation without component presence lays every component
    plain = Observation(f, masks, probs, {}, {}, {})
    assert plain.laid_mask("bed", 0.9) is masks["bed"]


@pytest.mark.parametrize("bad", [-0.1, 1.0, 2, "0.5", True, float("nan")])
def test_presence_threshold_outside_zero_to_one_is_refused(bad):
    with pytest.raises(ParameterError, match=r"presence threshold must be a number in \[0, 1\)"):
        Scenario(["wall"], ["bed"], presence_threshold=bad)


def test_region_presence_maps_each_component_to_its_regions():
    f = chain_features([1] * 6)
    m = mask(6, [0, 1, 4])  # two components on a chain: {0, 1} and {4}
    out = region_presence(f, m, [0.25, 0.75])
    assert out.tolist() == [0.25, 0.25, 0, 0, 0.75, 0]
    assert region_presence(f, mask(6, []), []).tolist() == [0.0] * 6
    with pytest.raises(RlsegError, match="1 component presences for 2 components"):
        region_presence(f, m, [0.5])


def test_unknown_overlap_rule_and_missing_probabilities_are_refused():
    f = chain_features([1] * 3)
    with pytest.raises(ParameterError, match="unknown overlap rule 'votes'.*size_ratio"):
        Canvas(f, overlap="votes")
    with pytest.raises(ParameterError, match="unknown overlap rule"):
        Scenario(["wall"], ["bed"], overlap="votes")
    with pytest.raises(ParameterError, match="needs the category's probabilities"):
        Canvas(f).add(5, mask(3, [0]))  # the default rule is the probability rule


def test_fill_gives_leftover_regions_their_most_probable_laid_class():
    f = chain_features([1] * 4)
    canvas = Canvas(f, overlap="size_ratio")
    canvas.add(5, mask(4, [0]))
    canvas.fill([5, 7], [np.array([0.9, 0.2, 0.6, 0.5]), np.array([0.1, 0.3, 0.4, 0.5])])
    # laid regions keep their label; the others take the larger probability (the first on ties)
    assert canvas.label.tolist() == [5, 7, 5, 5]
    empty = Canvas(f)
    empty.fill([], [])
    assert empty.label.tolist() == [0] * 4


def test_reward_is_the_frequency_weighted_jaccard():
    f = chain_features([1] * 5 + [2] * 5)
    label = np.array([1] * 6 + [2] * 4)
    wall_j, floor_j = 5 / 6, 4 / 5
    assert frequency_weighted_jaccard(f, label, [1, 2]) == pytest.approx(
        0.6 * wall_j + 0.4 * floor_j
    )


def synthetic_scenario(n_frames=30, seed=0):
    """Three objects; in each frame one is really there (high prior, correct mask), two are false
    alarms."""
    rng = np.random.default_rng(seed)
    # every probability is 0.5, so overlaps go by the segment-size ratio
    scenario = Scenario(["wall"], ["sofa", "table", "chair"], overlap="size_ratio")
    ids = {"wall": 1, "sofa": 6, "table": 7, "chair": 5}
    observations = []
    for n in range(n_frames):
        true = int(rng.integers(3))
        gt = np.array([1] * 6 + [ids[scenario.actions[true]]] * 4)
        f = chain_features(gt, frame_id=f"s{n}")
        masks = {"wall": mask(10, range(10))}
        prior, present = {"wall": 1.0}, {"wall": 1.0}
        for k, name in enumerate(scenario.actions):
            masks[name] = (
                mask(10, range(6, 10)) if k == true else mask(10, rng.choice(6, 3, replace=False))
            )
            prior[name] = 0.8 if k == true else 0.2
            present[name] = 0.9 if k == true else 0.1
        observations.append(
            Observation(f, masks, {k: np.full(10, 0.5) for k in masks}, prior, present, ids)
        )
    return scenario, observations


def play(obs, scenario, order) -> np.ndarray:
    """Scores of the map (frequency-weighted Jaccard) after each action of ``order``."""
    episode = Episode(obs, scenario)
    out = []
    for a in order:
        episode.step(a)
        out.append(episode.value)
    return np.asarray(out)


def test_optimal_equals_brute_force(registry):
    scenario, observations = synthetic_scenario(6)
    optimal = make_policy(registry, "optimal", scenario)
    for obs in observations:
        best = max(
            itertools.permutations(range(3)),
            key=lambda o: (play(obs, scenario, o).sum(), [-x for x in o]),
        )
        assert play(obs, scenario, optimal.order(obs)).sum() == pytest.approx(
            play(obs, scenario, best).sum()
        )


def test_optimal_refuses_too_many_actions(registry):
    scenario = Scenario([], [f"c{i}" for i in range(9)])
    with pytest.raises(
        RlsegError, match="9 actions means 362880 orders per image; refusing more than 7"
    ):
        make_policy(registry, "optimal", scenario)


def test_lspi_learns_the_known_best_order(registry):
    scenario, observations = synthetic_scenario(60)
    train, test = observations[:40], observations[40:]
    lspi = make_policy(registry, "lspi", scenario).fit(train)
    optimal = make_policy(registry, "optimal", scenario)
    lspi_curve, _ = evaluate(lspi, test)
    optimal_curve, _ = evaluate(optimal, test)
    fixed_curve, _ = evaluate(make_policy(registry, "fixed", scenario), test)
    # the state tells which object is really there, so LSPI lays it first, as the optimum does;
    # which false alarm comes next is invisible in the state, so later steps may differ a little
    assert lspi_curve.mean(0)[1] == pytest.approx(optimal_curve.mean(0)[1])
    assert lspi_curve.sum(1).mean() > 0.97 * optimal_curve.sum(1).mean()
    assert lspi_curve.mean(0)[1] > fixed_curve.mean(0)[1] + 0.1
    firsts = [lspi.order(o)[0] for o in test]
    assert firsts == [int(np.argmax([o.prior[a] for a in scenario.actions])) for o in test]


def test_removed_lspi_settings_are_read_only_at_the_value_this_version_uses(registry):
    from rlseg_core.errors import ParameterError

    scenario, observations = synthetic_scenario(20)
    plain = make_policy(registry, "lspi", scenario).fit(observations)
    old = {"keep_best": False, "select_bias": False, "bias": False}
    stored = make_policy(registry, "lspi", scenario, old).fit(observations)
    assert np.array_equal(stored.weights, plain.weights) and "keep_best" not in stored.params
    for name in old:
        with pytest.raises(ParameterError, match=f"parameter '{name}' was removed"):
            make_policy(registry, "lspi", scenario, {name: True})


def test_policies_are_deterministic(registry):
    scenario, observations = synthetic_scenario(20)
    for name in ("lspi", "random", "fixed", "oracle", "max-confidence"):
        a = make_policy(registry, name, scenario).fit(observations[:10])
        b = make_policy(registry, name, scenario).fit(observations[:10])
        assert [a.order(o) for o in observations[10:]] == [b.order(o) for o in observations[10:]]


def test_block_features_layout():
    scenario, observations = synthetic_scenario(1)
    psi = block_features(observations[0], scenario, [0], 2)
    assert psi.shape == (3 * 7,)
    assert not psi[:14].any() and psi[14] == observations[0].prior["chair"]
    assert psi[15] == observations[0].present["sofa"]  # taken: the observed presence


def test_policy_file_round_trip_and_action_set_check(registry, tmp_path):
    scenario, observations = synthetic_scenario(20)
    lspi = make_policy(registry, "lspi", scenario).fit(observations)
    save_policy(tmp_path / "p.json", lspi, scene="living_room")
    loaded, data = load_policy(tmp_path / "p.json", registry, actions=["sofa", "table", "chair"])
    assert np.array_equal(loaded.weights, lspi.weights) and data["scene"] == "living_room"
    assert loaded.learned_flip_averaged is None  # the file does not say
    save_policy(tmp_path / "flip.json", lspi, extra={"flip_average": True})
    assert load_policy(tmp_path / "flip.json", registry)[0].learned_flip_averaged is True
    save_policy(tmp_path / "bad_flip.json", lspi, extra={"flip_average": "yes"})
    with pytest.raises(ModelError, match=r"bad_flip\.json: key 'flip_average' must be true or"):
        load_policy(tmp_path / "bad_flip.json", registry)
    assert loaded.learned_from == frozenset()  # nor which frames it learned from
    keys = ["0" * 32, "a" * 32]
    save_policy(tmp_path / "keys.json", lspi, extra={"frame_keys": keys})
    assert load_policy(tmp_path / "keys.json", registry)[0].learned_from == set(keys)
    save_policy(tmp_path / "bad_keys.json", lspi, extra={"frame_keys": ["../x"]})
    with pytest.raises(ModelError, match=r"bad_keys\.json: key 'frame_keys' must be a list of"):
        load_policy(tmp_path / "bad_keys.json", registry)
    # the file records the overlap rule the policy learned with (synthetic_scenario's)
    assert data["overlap"] == "size_ratio" and loaded.scenario.overlap == "size_ratio"
    del data["overlap"]  # a file from before the rule was recorded: the paper's rule
    (tmp_path / "old.json").write_text(json.dumps(data))
    assert load_policy(tmp_path / "old.json", registry)[0].scenario.overlap == "size_ratio"
    data["overlap"] = "votes"
    (tmp_path / "bad.json").write_text(json.dumps(data))
    with pytest.raises(ModelError, match=r"bad\.json: malformed policy file.*unknown overlap rule"):
        load_policy(tmp_path / "bad.json", registry)
    with pytest.raises(
        ModelError,
        match=r"p\.json: policy was learned for actions \['sofa', 'table', 'chair'\], "
        r"not \['sofa', 'bed'\]",
    ):
        load_policy(tmp_path / "p.json", registry, actions=["sofa", "bed"])
    other = scenario_for(registry, registry.choose(labels="wall,sofa,bed"))
    with pytest.raises(RlsegError, match=r"cannot order \['bed'\]"):
        choose_policy(registry, other, policy_file=tmp_path / "p.json")


def test_unknown_policy_name(registry):
    from rlseg_core.errors import PluginError

    with pytest.raises(
        PluginError,
        match="unknown policy 'greedy-ish'; installed: fixed, lspi, max-confidence, optimal, "
        "oracle, random",
    ):
        choose_policy(registry, Scenario([], ["sofa"]), policy="greedy-ish")
    with pytest.raises(PluginError, match=r"unknown policy 'lsp' \(did you mean 'lspi'\?\)"):
        choose_policy(registry, Scenario([], ["sofa"]), policy="lsp")


def test_cross_validation_on_real_frames(registry, cache, scene_models, test_features):
    living = [f for f in test_features if f.scene == "living_room"]
    scenario = scenario_for(
        registry, registry.choose(labels="wall,floor,ceiling,sofa,table,chair,pillow")
    )
    models = load_models(registry, scene_models, scenario.names, cache.extractor)
    observations = observe_frames(living, models, progress=False)
    result = cross_validate(
        registry, scenario, observations, ["lspi", "fixed", "random", "oracle", "optimal"], folds=2
    )
    for name in ("lspi", "fixed", "random", "oracle", "optimal"):
        curve = result[name]["curve"]
        assert len(curve) == 5 and all(0 <= v <= 1 for v in curve)
    assert sorted(i for fold in result["folds"] for i in fold) == sorted(f.frame_id for f in living)
    auc = {
        name: sum(result[name]["curve"])
        for name in ("lspi", "fixed", "random", "oracle", "optimal")
    }
    # the best order of every frame bounds every policy, and on these frames the order matters:
    # some policy's order falls short of it
    assert all(auc["optimal"] >= auc[name] - 1e-9 for name in auc)
    assert auc["optimal"] > min(auc.values()) + 1e-3


def test_observed_component_presence_matches_the_presence_classifier_on_real_frames(
    registry, cache, scene_models, test_features
):
    living = [f for f in test_features if f.scene == "living_room"]
    names = registry.choose(labels="wall,sofa,pillow")
    models = load_models(registry, scene_models, names, cache.extractor)
    seen = 0
    for obs in observe_frames(living, models, progress=False):
        for name in names:
            per_region, m = obs.component_presence[name], obs.masks[name]
            assert per_region.shape == m.shape and not per_region[~m].any()
            if m.any():  # P(B | O) is the largest component presence
                assert per_region[m].max() == pytest.approx(obs.present[name])
                assert (per_region[m] > 0).all()
                seen += 1
        # a zero threshold lays the mask as it is
        assert obs.laid_mask("wall", 0.0) is obs.masks["wall"]
    assert seen > len(living)


def test_policies_can_learn_from_other_frames_than_the_scored_ones(
    registry, cache, scene_models, train_features, test_features
):
    living = [f for f in test_features if f.scene == "living_room"]
    scenario = scenario_for(registry, registry.choose(labels="wall,floor,ceiling,sofa,table,chair"))
    models = load_models(registry, scene_models, scenario.names, cache.extractor)
    scored = observe_frames(living, models, progress=False)
    learn = observe_frames(train_features, models, progress=False)
    result = cross_validate(registry, scenario, scored, ["lspi"], folds=2, learn_from=learn)
    alone = make_policy(registry, "lspi", scenario).fit(learn)
    # one policy, learned from the other frames, scores every fold
    assert result["lspi"]["weights"] == [alone.weights.tolist()]
    expected, _ = evaluate(alone, [scored[i] for i in range(len(scored))])
    by_id = {o.features.frame_id: row for o, row in zip(scored, expected, strict=True)}
    order = [i for fold in result["folds"] for i in fold]
    assert np.allclose(result["lspi"]["curve"], np.mean([by_id[i] for i in order], axis=0))
    folds_only = cross_validate(registry, scenario, scored, ["lspi"], folds=2)
    assert len(folds_only["lspi"]["weights"]) == 2


THIRD_PARTY_POLICY = """
from rlseg_core.plugin.spec import hookimpl
from rlseg_core.combine.policy import Policy

class ReversePolicy(Policy):
    name = "reverse"
    def order(self, obs, allowed=None):
        return list(reversed(range(self.scenario.k) if allowed is None else allowed))

@hookimpl
def rlseg_register_policies(register):
    register("reverse", ReversePolicy)
"""


def test_third_party_policy_through_the_cli(tmp_path, sample_path, scene_models, cache):
    env = install_plugin(tmp_path, "rlseg_reverse", THIRD_PARTY_POLICY, "rlseg-reverse", "0.1")
    out = tmp_path / "seg.png"
    cmd = [
        sys.executable,
        "-m",
        "rlseg_core.cli",
        "segment",
        "--rgb",
        sample_path / "rgb" / "0154.jpg",
        "--depth",
        sample_path / "depth" / "0154.png",
        "--models",
        scene_models,
        "--labels",
        "wall,floor,sofa,chair,pillow",
        "--policy",
        "reverse",
        "-o",
        out,
    ]
    done = subprocess.run(
        [str(c) for c in cmd], env=env, capture_output=True, text=True, timeout=300
    )
    assert done.returncode == 0, done.stderr
    assert "wall > floor > pillow > chair > sofa" in done.stdout
    from PIL import Image

    image = Image.open(out)
    assert image.mode == "P" and image.size == (320, 240)
    assert set(np.unique(np.asarray(image))) <= {0, 1, 2, 5, 6, 18}
    assert (tmp_path / "seg_overlay.png").is_file()


def test_segment_bad_inputs(tmp_path, sample_path, scene_models, capsys):
    import cv2

    from rlseg_core.cli import main

    rgb, depth = sample_path / "rgb" / "0154.jpg", sample_path / "depth" / "0154.png"
    out = ["--models", str(scene_models), "-o", str(tmp_path / "o.png")]
    base = ["segment", "--rgb", str(rgb), "--depth", str(depth), *out]
    assert main(base + ["--labels", "wall,bed"]) == 2
    assert "category 'bed' has no trained model" in capsys.readouterr().err
    assert main(base + ["--labels", "wall,sofa", "--policy", "nope"]) == 2
    assert "unknown policy 'nope'" in capsys.readouterr().err
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), cv2.imread(str(depth), cv2.IMREAD_UNCHANGED)[:120, :160])
    argv = ["segment", "--rgb", str(rgb), "--depth", str(small), *out, "--labels", "wall,sofa"]
    assert main(argv) == 2
    assert "depth is 160x120 but" in capsys.readouterr().err
    assert main(base + ["--labels", "wall,sofa", "--policy", "lspi"]) == 2
    assert "policy 'lspi' must be learned first" in capsys.readouterr().err
    taken = tmp_path / "taken.png"  # e.g. -o naming the depth image itself
    taken.write_bytes(depth.read_bytes())
    argv = ["segment", "--rgb", str(rgb), "--depth", str(taken), "--models", str(scene_models)]
    assert main([*argv, "-o", str(taken), "--labels", "wall,sofa"]) == 2
    assert "taken.png: exists and is no label map of an earlier" in capsys.readouterr().err
    assert taken.read_bytes() == depth.read_bytes()
    assert main(base + ["--labels", "wall,sofa"]) == 0  # no policy named: the fixed order
    assert main(base + ["--labels", "wall,sofa"]) == 0  # its own label map is overwritten


def test_segmenting_a_dataset_writes_every_frame_and_prints_its_scores(
    tmp_path, sample_path, scene_models, cache, capsys, registry
):
    from rlseg_core.cli import main

    out = tmp_path / "maps"
    living = [
        line.split(",")[0]
        for line in (sample_path / "frames.csv").read_text().splitlines()
        if line.endswith(",living_room")
    ]
    out.mkdir()
    truth = sample_path / "label40" / f"{int(living[0]):04d}.png"
    (out / truth.name).write_bytes(truth.read_bytes())  # e.g. -o naming the labels' folder
    argv = [
        "segment",
        str(sample_path),
        "--models",
        str(scene_models),
        "--cache",
        str(cache.folder),
        "--labels",
        "wall,floor,sofa,chair",
        "--scene-filter",
        "living_room",
        "-o",
        str(out),
    ]
    assert main(argv) == 2
    assert f"{truth.name}: exists and is no label map" in capsys.readouterr().err
    assert (out / truth.name).read_bytes() == truth.read_bytes() and len(list(out.iterdir())) == 1
    (out / truth.name).unlink()
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert len(list(out.glob("*_legend.json"))) == len(living)
    assert f"{len(living)} frames against their labels, 4 classes (percent): pixel accuracy" in text
    # the printed scores are those of `rlseg evaluate` on the same frames and policy
    assert main(["evaluate", *argv[1:-2], "--json"]) == 0
    measured = json.loads(capsys.readouterr().out)
    assert f"mIoU {measured['mean_iou']:.1f}," in text and measured["fill"] is False
    # filling the leftover pixels labels more of them, and some correctly
    assert main(["evaluate", *argv[1:-2], "--json", "--fill"]) == 0
    filled = json.loads(capsys.readouterr().out)
    assert filled["fill"] is True and filled["pixel_accuracy"] > measured["pixel_accuracy"]
    # every trained category laid: a complete map unless --no-fill
    every = ["all" if a == "wall,floor,sofa,chair" else a for a in argv[1:-2]]
    assert main(["evaluate", *every, "--json"]) == 0
    complete = json.loads(capsys.readouterr().out)
    assert main(["evaluate", *every, "--json", "--no-fill"]) == 0
    holes = json.loads(capsys.readouterr().out)
    assert complete["fill"] is True and holes["fill"] is False and len(holes["categories"]) == 7
    assert complete["pixel_accuracy"] > holes["pixel_accuracy"]
    # ... scored on every class of the label space, as without --labels
    assert len(complete["per_class_iou"]) == len(registry.class_names)
    i = every.index("--labels")
    assert main(["evaluate", *every[:i], *every[i + 2 :], "--json"]) == 0
    default = json.loads(capsys.readouterr().out)
    assert sorted(default.pop("categories")) == sorted(complete.pop("categories"))
    assert default == complete


def test_lspi_orders_all_37_objects_of_the_40_class_map(registry):
    """``--labels all`` lays 37 objects after the background: LSPI's block features have
    K (1 + 2K) = 2775 entries; it learns on real-shaped episodes and orders every object, and
    the optimal policy keeps refusing K! orders."""
    names = [n for n in registry.categories if n not in registry.background]
    assert len(names) == 37
    scenario = Scenario(["wall"], names)
    ids = {n: registry.category(n).class_id for n in ["wall", *names]}
    rng = np.random.default_rng(3)
    observations = []
    for k in range(12):
        present = rng.choice(37, 3, replace=False)
        gt = np.array([1] * 10 + [ids[names[i]] for i in present for _ in range(3)])
        f = chain_features(gt, frame_id=f"f{k}")
        r = gt.size
        masks = {"wall": mask(r, range(10))}
        for i, n in enumerate(names):
            where = np.flatnonzero(gt == ids[n]) if i in present else rng.choice(10, 2)
            masks[n] = mask(r, where)
        prior = {n: (0.8 if i in present else 0.1) for i, n in enumerate(names)} | {"wall": 1.0}
        probs = {n: np.full(r, 0.5) for n in masks}
        observations.append(Observation(f, masks, probs, prior, dict(prior), ids))
    lspi = make_policy(registry, "lspi", scenario, {"iterations": 3}).fit(observations)
    assert lspi.weights.shape == (2775,) and np.isfinite(lspi.weights).all()
    order = lspi.order(observations[0])
    assert sorted(order) == list(range(37))
    with pytest.raises(RlsegError, match="refusing more than 7 actions"):
        make_policy(registry, "optimal", scenario)


def test_a_policy_file_naming_categories_by_number_is_refused(registry, tmp_path):
    scenario, observations = synthetic_scenario(5)
    save_policy(tmp_path / "p.json", make_policy(registry, "fixed", scenario).fit(observations))
    data = json.loads((tmp_path / "p.json").read_text())
    (tmp_path / "p.json").write_text(json.dumps({**data, "background": [1, 2]}))
    with pytest.raises(ModelError, match="key 'background' must be a list of category names"):
        load_policy(tmp_path / "p.json", registry)


def test_a_run_flip_averaging_masks_warns_of_a_policy_learned_from_plain_ones(registry):
    from rlseg_core.pipeline.run import _warn_flip_mismatch

    scenario, observations = synthetic_scenario(5)
    policy = make_policy(registry, "lspi", scenario).fit(observations)
    policy.learned_flip_averaged = False
    with pytest.warns(UserWarning, match="learned from plain masks, but this run segments flip"):
        _warn_flip_mismatch(policy, True)
