"""The robust-choice and scene seed-spread studies' rules and tables, checked against values
worked out by hand."""

import pytest

from benchmarks.studies.robust_choice import simplest_within
from benchmarks.studies.scene_seed_spread import cell_spread, seed_summary
from rlseg_core.segmenter.crf import CRFWeights


def test_a_tolerance_keeps_the_simplest_candidate_near_the_best():
    scored = [
        (0.500, CRFWeights(bias=1.0, colour=2.0)),
        (0.497, CRFWeights(bias=-0.5, colour=0.0)),
        (0.498, CRFWeights(bias=0.5, colour=0.0)),
        (0.400, CRFWeights(bias=0.0, colour=0.0)),
    ]
    # within 0.005 of 0.500: the first three; no pairwise weight in the second and third, whose
    # biases tie at 0.5 from zero: grid order keeps the second
    assert simplest_within(0.005)(scored) == scored[1]
    # within 0.0025: the first and the third; the third has no pairwise weight
    assert simplest_within(0.0025)(scored) == scored[2]
    assert simplest_within(0.0)(scored) == scored[0]


def _run(values, lows, lspi_area, fixed_area):
    cells = [("bedroom", "bed", 40.0), ("bedroom", "lamp", 10.0), ("office", "desk", 3.0)]
    return {
        "jaccard": [
            {
                "scene": s,
                "class": c,
                "ours": v,
                "ours_low": lo,
                "ours_high": lo + 10,
                "paper": paper,
                "ours_minus_paper": None if v is None else v - paper,
            }
            for (s, c, paper), v, lo in zip(cells, values, lows, strict=True)
        ],
        "scenes": {
            "bedroom": {"policies": {"lspi": {"curve": lspi_area}, "fixed": {"curve": fixed_area}}}
        },
    }


def test_a_seeds_headline_counts_cells_as_points_and_by_interval():
    run = _run([45.0, 10.0, 2.0], [41.0, 5.0, 0.0], [0.3, 0.5], [0.3, 0.4])
    assert seed_summary(run) == {
        "mean_of_cells": 19.0,  # (45 + 10 + 2) / 3
        "cells": 3,
        "at_least_paper": 2,  # 45 >= 40 and 10 >= 10
        "interval_above_paper": 1,  # only 41 > 40
        "lspi_area_at_least_fixed": 1,  # 0.8 >= 0.7
        "scenes": 1,
    }


def test_cells_carry_each_seeds_value_and_their_spread():
    runs = {
        0: _run([40.0, 10.0, 2.0], [0, 0, 0], [0.1], [0.1]),
        1: _run([44.0, 16.0, 2.0], [0, 0, 0], [0.1], [0.1]),
        2: _run([42.0, 13.0, None], [0, 0, 0], [0.1], [0.1]),
    }
    bed, lamp = cell_spread(runs)  # the desk has no score under seed 2
    assert bed == {
        "scene": "bedroom",
        "class": "bed",
        "seed0": 40.0,
        "seed1": 44.0,
        "seed2": 42.0,
        "mean": 42.0,
        "sd": 2.0,  # deviations -2, 2, 0: sqrt(8 / 2)
        "range": 4.0,
        "paper": 40.0,
    }
    assert (lamp["mean"], lamp["sd"], lamp["range"]) == (13.0, pytest.approx(3.0), 6.0)
