"""The combination's numbers worked out by hand on three-region frames: overlap ties, the
entropy half of the state features, the transitions LSTDQ learns from, LSPI's stopping rule,
and what playing a policy for some steps lays."""

import re

import numpy as np
import pytest
from helpers import chain_features, mask

from rlseg_core.combine.canvas import Canvas
from rlseg_core.combine.lspi import LSPIParams, collect_samples, lspi
from rlseg_core.combine.mdp import Episode, Observation, binary_entropy, block_features
from rlseg_core.combine.play import play_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.metrics import jaccard_counts, summed_confusion

#: Bernoulli entropies in bits, by hand: H(p) = -p log2 p - (1 - p) log2 (1 - p).
H_HALF, H_QUARTER, H_TENTH = 1.0, 0.8112781244591328, 0.4689955935892812


@pytest.mark.parametrize("rule", ["probability", "margin", "posterior"])
def test_an_exact_tie_goes_to_the_same_category_whichever_is_laid_first(rule):
    f = chain_features([7, 7, 5])
    everywhere, half = mask(3, range(3)), np.full(3, 0.5)
    first = Canvas(f, overlap=rule)
    first.add(7, everywhere, half)
    first.add(5, everywhere, half)
    second = Canvas(f, overlap=rule)
    second.add(5, everywhere, half)
    second.add(7, everywhere, half)
    assert first.label.tolist() == second.label.tolist() == [5, 5, 5]


def test_entropy_is_in_bits():
    assert binary_entropy(np.array([0.5, 0.25, 0.9])) == pytest.approx([H_HALF, H_QUARTER, H_TENTH])


def _bed_and_pillow():
    """Wall, bed, pillow regions of 100, 200 and 100 pixels, each mask exactly its region."""
    f = chain_features([1, 4, 18], sizes=[100, 200, 100])
    obs = Observation(
        f,
        masks={"wall": mask(3, [0]), "bed": mask(3, [1]), "pillow": mask(3, [2])},
        probs={"wall": np.array([0.9, 0, 0]), "bed": np.array([0, 0.8, 0]), "pillow": np.eye(3)[2]},
        prior={"wall": 1.0, "bed": 0.5, "pillow": 0.25},
        present={"wall": 1.0, "bed": 0.9, "pillow": 0.8},
        class_ids={"wall": 1, "bed": 4, "pillow": 18},
    )
    return obs, Scenario(["wall"], ["bed", "pillow"], overlap="probability")


def test_block_features_hold_the_beliefs_and_their_entropies():
    obs, scenario = _bed_and_pillow()
    # the bed taken (its observed presence 0.9), the pillow not (its prior 0.25); action pillow
    psi = block_features(obs, scenario, [0], 1)
    assert psi.tolist() == pytest.approx([0] * 5 + [0.25, 0.9, 0.25, H_TENTH, H_QUARTER])


def test_the_map_scores_step_by_step():
    obs, scenario = _bed_and_pillow()
    episode = Episode(obs, scenario)
    # only the wall: weight 100/400, Jaccard 1
    assert episode.value == pytest.approx(0.25)
    assert episode.step(0) == pytest.approx(0.5)  # the bed: + 200/400 * 1
    assert episode.step(1) == pytest.approx(0.25)  # the pillow: + 100/400 * 1
    assert episode.value == pytest.approx(1.0)


def test_lstdq_learns_from_the_next_state_under_the_greedy_policy():
    obs, scenario = _bed_and_pillow()
    w = np.zeros(10)  # every Q is 0: the greedy policy takes the lowest index, the bed first
    phi, reward, nxt, returns = collect_samples([obs], scenario, w, 0.0, np.random.default_rng(0))
    first = [0.5, 0.5, 0.25, H_HALF, H_QUARTER] + [0] * 5
    second = [0] * 5 + [0.25, 0.9, 0.25, H_TENTH, H_QUARTER]
    assert phi.tolist() == [pytest.approx(first), pytest.approx(second)]
    assert nxt.tolist() == [pytest.approx(second), [0.0] * 10]  # nothing after the last action
    assert reward.tolist() == pytest.approx([0.5, 0.25]) and returns == pytest.approx([0.75])


def test_the_final_maps_confusions_are_summed_over_episodes():
    obs, scenario = _bed_and_pillow()
    played = Episode(obs, scenario)
    played.step(0)  # wall and bed laid; the pillow's 100 pixels stay unlabelled (0)
    background_only = Episode(obs, scenario)
    conf = summed_confusion([played, background_only], 18)
    # by hand, rows ground truth, columns prediction: wall right twice (200 px); the bed right
    # once (200) and unlaid once (200 as 0); the pillow unlaid twice (200 as 0)
    assert conf[1, 1] == 200 and conf[4, 4] == 200 and conf[4, 0] == 200 and conf[18, 0] == 200
    assert conf.sum() == 800


class _Model:
    """What :func:`observe` asks of a category model, its posterior a fixed 0.7."""

    def __init__(self, class_id, mask):
        self.category = type("C", (), {"class_id": class_id})()
        self._mask = mask

    def segment(self, features, mirror=None):
        return self._mask, np.where(self._mask, 0.9, 0.1)

    def presence(self, features, mask, prob):
        return {"prior": 0.5, "present": 0.8, "components": [0.8]}

    def posterior(self, prob):
        return np.full(prob.shape, 0.7)


def test_observe_records_each_models_posterior(monkeypatch):
    from rlseg_core.combine import mdp

    f = chain_features([1, 4, 18])
    monkeypatch.setattr(
        mdp, "segment_frame", lambda name, model, feats, mirror: model.segment(feats)
    )
    obs = mdp.observe(f, {"bed": _Model(4, mask(3, [1]))})
    assert obs.posteriors["bed"].tolist() == [0.7, 0.7, 0.7]
    assert obs.scores("bed", "posterior").tolist() == [0.7, 0.7, 0.7]
    assert obs.scores("bed", "probability").tolist() == [0.1, 0.9, 0.1]
    assert obs.shifts == {"bed": 0.0}  # a model without a decision_shift shifts nothing


def test_a_policy_file_without_a_seed_is_read_with_seed_0(tmp_path, registry):
    import json

    from rlseg_plugins.policies import RandomPolicy

    from rlseg_core.combine.policy import load_policy, save_policy

    _, scenario = _bed_and_pillow()
    save_policy(tmp_path / "p.json", RandomPolicy(scenario, seed=5), scene="bedroom")
    data = json.loads((tmp_path / "p.json").read_text())
    assert data.pop("seed") == 5
    (tmp_path / "p.json").write_text(json.dumps(data))
    assert load_policy(tmp_path / "p.json", registry)[0].seed == 0


def test_size_ratio_compares_each_overlap_with_its_own_segment():
    f = chain_features([1] * 10)
    canvas = Canvas(f, overlap="size_ratio")
    canvas.add(5, mask(10, [0] + list(range(2, 10))))  # two segments: {0} and {2..9}
    canvas.add(7, mask(10, [0, 1, 2]))  # |B| = 300 px
    # region 0: |C|/|A| = 100/100 > |C|/|B| = 100/300, the old segment keeps it; region 2:
    # |C|/|A| = 100/800 < 100/300, the new one takes it; region 1 was free
    assert canvas.label.tolist() == [5, 7, 7] + [5] * 7


def test_size_ratio_finds_each_overlapped_segment_among_many():
    # four segments of class 5 (regions 0, 2, 4, 6) of 1000, 100, 100 and 100 px, then one
    # of class 7 over regions 6-8 (300 px): region 6 is compared with its own segment, the
    # fourth (|C|/|A| = 100/100 > 100/300), not the first (100/1000), so class 5 keeps it
    f = chain_features([1] * 9, sizes=[1000] + [100] * 8)
    canvas = Canvas(f, overlap="size_ratio")
    canvas.add(5, mask(9, [0, 2, 4, 6]))
    canvas.add(7, mask(9, [6, 7, 8]))
    assert canvas.label.tolist() == [5, 0, 5, 0, 5, 0, 5, 7, 7]


def test_only_a_run_without_a_subset_or_scene_makes_a_complete_map():
    from rlseg_core import Segmenter
    from rlseg_core.segmenter.pack import PACK_FILE, installed_pack_path

    if not (installed_pack_path() / PACK_FILE).is_file():
        pytest.skip("no pack installed")
    assert not Segmenter.load(labels="wall,floor,chair").complete
    assert not Segmenter.load(scene="bedroom").complete
    assert Segmenter.load(labels="all").complete


def test_the_reward_leaves_unlabelled_predictions_out_of_its_classes():
    from rlseg_core.metrics import frequency_weighted_jaccard

    f = chain_features([1, 4, 18], sizes=[100, 200, 100])
    f.label_hist[1, 0] += 50  # 50 unlabelled pixels in the bed's region
    f.pixel_count[1] += 50
    label = np.array([1, 0, 0])
    # class 0 in the list changes nothing: only the wall, 100/450 of the pixels, Jaccard 1
    assert frequency_weighted_jaccard(f, label, [0, 1]) == pytest.approx(100 / 450)


@pytest.mark.parametrize(
    "seed, refusal",
    [
        (10**18 - 1, None),
        (0, None),
        (10**18, "integer of 19 digits; at most 18 are read"),
        (-1, "'seed' must be a non-negative integer"),
        (True, "'seed' must be a non-negative integer"),
    ],
)
def test_a_policy_seed_is_a_non_negative_integer_of_at_most_18_digits(
    tmp_path, registry, seed, refusal
):
    import json

    from rlseg_plugins.policies import RandomPolicy

    from rlseg_core.combine.policy import load_policy, save_policy
    from rlseg_core.errors import ModelError

    _, scenario = _bed_and_pillow()
    save_policy(tmp_path / "p.json", RandomPolicy(scenario, seed=5), scene="bedroom")
    data = json.loads((tmp_path / "p.json").read_text())
    (tmp_path / "p.json").write_text(json.dumps({**data, "seed": seed}))
    if refusal is None:
        assert load_policy(tmp_path / "p.json", registry)[0].seed == seed
    else:
        with pytest.raises(ModelError, match=re.escape(refusal)):
            load_policy(tmp_path / "p.json", registry)


class _PillowThenBed:
    """A policy written for the test: the pillow first, then the bed."""

    name, needs_ground_truth = "pillow-then-bed", False

    def order(self, obs, allowed=None):
        return [1, 0]


def test_play_lays_only_the_first_steps_objects_and_names_them_in_order():
    obs, scenario = _bed_and_pillow()
    episode, laid = play_policy(obs, _PillowThenBed(), scenario, steps=1)
    assert laid == ["pillow"] and episode.laid_names == ["wall", "pillow"]
    assert episode.canvas.label.tolist() == [1, 0, 18]  # the bed's region is left unlabelled
    assert episode.value == pytest.approx(0.5)  # wall 100/400 + pillow 100/400
    everything, laid = play_policy(obs, _PillowThenBed(), scenario)
    assert laid == ["pillow", "bed"] and everything.laid_names == ["wall", "pillow", "bed"]
    assert everything.canvas.label.tolist() == [1, 4, 18]


def test_lspi_runs_every_iteration_unless_the_weights_settle():
    obs, scenario = _bed_and_pillow()
    never = lspi([obs] * 4, scenario, np.random.default_rng(0), LSPIParams(iterations=3, tol=0))
    assert len(never.history) == 3 and not never.converged
    # the first iteration's change from the zero weights is 1 (relative): below 10, it stops
    at_once = lspi([obs] * 4, scenario, np.random.default_rng(0), LSPIParams(iterations=3, tol=10))
    assert len(at_once.history) == 1 and at_once.converged
    assert at_once.history[0]["weight_change"] == pytest.approx(1.0)


def test_jaccard_counts_refuse_a_mask_list_of_another_length():
    f = chain_features([1, 4, 18])
    with pytest.raises(ValueError, match="zip"):
        jaccard_counts([f, f], [mask(3, [0])], 1)


def test_lstdq_solves_on_one_blas_thread(monkeypatch):
    import contextlib

    from rlseg_core.combine import lspi as lspi_module

    asked = []

    class Recorder:
        @contextlib.contextmanager
        def limit(self, **kwargs):
            asked.append(kwargs)
            yield

    monkeypatch.setattr(lspi_module, "_blas_controller", lambda: Recorder())
    phi, nxt = np.eye(2), np.zeros((2, 2))
    w = lspi_module.lstdq(phi, np.array([1.0, 2.0]), nxt, 0.5, 0.0)
    assert w.tolist() == pytest.approx([1.0, 2.0])  # phi = I, no next state: w = r
    assert asked == [{"limits": 1, "user_api": "blas"}]
