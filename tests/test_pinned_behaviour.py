"""Hand-built cases that pin behaviour a plausible one-line bug would change.

Metrics with unlabelled pixels and unequal region sizes, the improvement reward, LSTDQ's
fixed point, the baseline policies' orders, negative mining's preference for co-occurring
classes and the feature cache's configuration check.
"""

from dataclasses import replace

import numpy as np
import pytest
from helpers import chain_features, mask, region_examples

from rlseg_core.combine.lspi import lstdq
from rlseg_core.combine.mdp import Episode, Observation
from rlseg_core.combine.policy import make_policy
from rlseg_core.combine.scenario import Scenario
from rlseg_core.errors import RlsegError
from rlseg_core.metrics import frequency_weighted_jaccard, jaccard_counts, pooled_jaccard
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.segmenter.examples import cooccurrence


def _with_unlabelled(f, region, unlabelled):
    """``f`` with ``unlabelled`` extra pixels of class 0 in ``region``."""
    hist = f.label_hist.copy()
    hist[region, 0] += unlabelled
    return replace(
        f,
        label_hist=hist,
        pixel_count=(
            f.pixel_count + np.eye(len(f.pixel_count), dtype=np.int32)[region] * unlabelled
        ),
    )


def test_frequency_weighted_jaccard_ignores_unlabelled_ground_truth():
    # regions: 10 px of class 1; 5 px of class 2 plus 5 unlabelled; 20 px unlabelled only
    f = chain_features([1, 2, 0], sizes=[10, 5, 0])
    f = _with_unlabelled(_with_unlabelled(f, 1, 5), 2, 20)
    label = np.array([1, 2, 2])
    # J1 = 10/10 and J2 = 5/5 (unlabelled pixels are neither hits nor misses); w = predicted share
    assert frequency_weighted_jaccard(f, label, [1, 2]) == pytest.approx(10 / 40 * 1 + 30 / 40 * 1)
    label = np.array([1, 1, 2])  # class 2 missed: its 5 labelled pixels now count against class 1
    assert frequency_weighted_jaccard(f, label, [1, 2]) == pytest.approx(
        20 / 40 * (10 / 15) + 20 / 40 * 0
    )


def test_pooled_jaccard_counts_false_negatives_and_pools_unequal_frames():
    a = _with_unlabelled(chain_features([1, 1, 3], sizes=[10, 30, 5]), 2, 5)
    b = chain_features([1, 2], sizes=[20, 20])
    masks = [mask(3, [0, 2]), mask(2, [1])]
    # a: hit 10, labelled in mask 10 + 5, missed 30; b: hit 0, labelled in mask 20, missed 20
    assert pooled_jaccard([a, b], masks, 1) == pytest.approx(10 / (15 + 30 + 20 + 20))
    assert jaccard_counts([a, b], masks, 1).tolist() == [[10, 45], [0, 40]]


def _observation(present, prior=None, gt=(4, 18, 5), frame_id="f"):
    scenario = Scenario(["wall"], ["bed", "pillow", "chair"])
    ids = {"wall": 1, "bed": 4, "pillow": 18, "chair": 5}
    f = chain_features([1, 1, *gt], frame_id=frame_id)
    masks = {
        "wall": mask(5, [0, 1]),
        "bed": mask(5, [2]),
        "pillow": mask(5, [3]),
        "chair": mask(5, [4]),
    }
    prior = prior or present
    obs = Observation(
        f,
        masks,
        {k: np.full(5, 0.5) for k in masks},
        {"wall": 1.0, **dict(zip(scenario.actions, prior, strict=True))},
        {"wall": 1.0, **dict(zip(scenario.actions, present, strict=True))},
        ids,
    )
    return scenario, obs


def test_max_confidence_lays_the_most_confident_first(registry):
    scenario, obs = _observation(present=[0.2, 0.9, 0.5])
    assert make_policy(registry, "max-confidence", scenario).order(obs) == [1, 2, 0]


def test_fixed_and_oracle_orders(registry):
    # only the pillow is really there
    scenario, obs = _observation(present=[0.5, 0.5, 0.5], gt=(0, 18, 0))
    assert make_policy(registry, "fixed", scenario).order(obs) == [0, 1, 2]
    assert make_policy(registry, "oracle", scenario).order(obs) == [1, 0, 2]
    assert make_policy(registry, "fixed", scenario).order(obs, allowed=[2, 0]) == [0, 2]


def test_random_order_depends_on_the_frame_content_not_its_name(registry):
    scenario, obs = _observation(present=[0.5, 0.5, 0.5])
    policy = make_policy(
        registry, "random", Scenario(scenario.background, [f"c{i}" for i in range(8)])
    )
    keyed = [replace(obs.features, content_key=f"k{i}") for i in range(6)]
    orders = [policy.order(replace(obs, features=f)) for f in keyed]
    assert len({tuple(o) for o in orders}) > 1
    renamed = replace(keyed[0], frame_id="other-name")
    assert policy.order(replace(obs, features=renamed)) == orders[0]


def test_improvement_reward_is_the_change_of_the_score():
    scenario, obs = _observation(present=[0.5, 0.5, 0.5])
    improvement = Scenario(scenario.background, scenario.actions, "improvement")
    total = Scenario(scenario.background, scenario.actions, "total")
    a, b = Episode(obs, improvement), Episode(obs, total)
    assert a.value > 0
    for action in (1, 0, 2):
        before = a.value
        r_improvement, r_total = a.step(action), b.step(action)
        assert r_total == pytest.approx(b.value) and r_improvement == pytest.approx(
            a.value - before
        )
        assert r_improvement != pytest.approx(r_total)


def test_lstdq_solves_the_projected_bellman_equation():
    rng = np.random.default_rng(0)
    phi, nxt = rng.random((200, 12)), rng.random((200, 12)) * (rng.random((200, 1)) < 0.8)
    reward = rng.normal(size=200)
    for gamma in (0.0, 0.5, 0.9):
        w = lstdq(phi, reward, nxt, gamma, ridge=1e-3)
        residual = phi.T @ (reward + gamma * nxt @ w - phi @ w)
        assert np.allclose(residual, 1e-3 * w, atol=1e-8)
    assert not np.allclose(lstdq(phi, reward, nxt, 0.9, 1e-3), lstdq(phi, reward, nxt, 0.0, 1e-3))


def test_cooccurrence_mining_prefers_classes_seen_with_the_category(train_features):
    cooc = cooccurrence(train_features, 40)
    as_class = lambda f: f.majority_class()[:, None].astype(np.float32)  # noqa: E731 - rows that name their class
    X, y = region_examples(
        train_features, 4, cooc, np.random.default_rng(0), negative_frames="all", design=as_class
    )
    drawn = cooc[4, X[y == 0, 0].astype(int)].mean()
    candidates = np.concatenate(  # what a uniform draw of the candidate negatives averages
        [
            f.majority_class()[(f.label_hist[:, 1:].sum(1) > 0) & (f.region_fraction(4) < 0.2)]
            for f in train_features
        ]
    )
    assert drawn > cooc[4, candidates].mean() * 1.05


def test_cache_refuses_an_entry_of_another_configuration(tmp_path, cache, sample):
    frame = sample[0]
    other = FeatureCache(tmp_path, cache.extractor)
    features = replace(cache.get(frame), config_hash="0123456789abcdef")
    other.save(features)
    with pytest.raises(RlsegError, match="computed with feature config 0123456789abcdef"):
        other.load(frame.content_hash)
    other.save(replace(features, config_hash=cache.extractor.config_hash, content_key="f" * 32))
    (tmp_path / cache.extractor.config_hash / ("f" * 32 + ".npz")).rename(
        other.path(frame.content_hash)
    )
    with pytest.raises(RlsegError, match="entry of another frame"):
        other.load(frame.content_hash)
