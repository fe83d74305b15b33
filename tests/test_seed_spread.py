"""The seed-spread study's table: per category and for the mean, each seed's Jaccard, their
mean, sample standard deviation and range, checked against values worked out by hand."""

import pytest

from benchmarks.studies.seed_spread import spread


def test_spread_rows_hold_each_seed_their_mean_sd_and_range():
    per_seed = {
        0: {"bed": 0.40, "sofa": 0.10},
        1: {"bed": 0.44, "sofa": 0.16},
        2: {"bed": 0.42, "sofa": 0.13},
    }
    bed, sofa, mean = spread(per_seed, ["bed", "sofa"])
    assert bed == {
        "category": "bed",
        "seed0": 40.0,
        "seed1": 44.0,
        "seed2": 42.0,
        "mean": 42.0,
        "sd": 2.0,  # deviations -2, 2, 0: sqrt(8 / 2)
        "range": 4.0,
    }
    assert (sofa["mean"], sofa["sd"], sofa["range"]) == (13.0, 3.0, 6.0)
    # the mean of the two categories per seed: 25, 30, 27.5
    assert [mean[f"seed{s}"] for s in range(3)] == [25.0, 30.0, 27.5]
    assert mean["category"] == "mean" and mean["sd"] == pytest.approx(2.5)


def test_one_seed_has_no_spread():
    (row, _) = spread({3: {"bed": 0.5}}, ["bed"])
    assert (row["seed3"], row["sd"], row["range"]) == (50.0, 0.0, 0.0)
