"""Binary region CRF solved exactly by graph cut (PyMaxflow).

Energy of a labelling ``x`` (1 = object) of regions with unary probability ``p``::

    E(x) = w_u * sum_i -log q_i(x_i),   q_i = sigmoid(logit(p_i) + bias)
         + w_c * sum_(i,j) b_ij exp(-|c_i - c_j| / s_c) [x_i != x_j]
         + w_s * sum_(i,j) b_ij exp(-|t_i - t_j| / s_s) [x_i != x_j]

with ``c`` the mean Lab colours, ``t`` the mean 3D positions (a depth edge between two regions
makes them cheap to separate) and ``b`` the relative boundary lengths. ``bias`` is a learned
shift of the unary's decision threshold: the boosted unary is calibrated on balanced examples,
while objects are rare in real frames. The pairwise weights are non-negative, so the energy
is submodular and the minimum cut gives its exact minimum.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace

import maxflow
import numpy as np

from rlseg_core.errors import ModelError
from rlseg_core.metrics import pooled_jaccard

_EPS = 1e-6


@dataclass(frozen=True)
class CRFWeights:
    """Weights of the unary, colour and spatial terms, and the distance scales."""

    unary: float = 1.0
    bias: float = 0.0
    colour: float = 0.0
    spatial: float = 0.0
    colour_scale: float = 10.0
    spatial_scale: float = 0.3


@dataclass
class RegionGraph:
    """What the CRF needs of a frame's regions: edges and their pairwise affinities."""

    edges: np.ndarray
    colour_affinity: np.ndarray
    spatial_affinity: np.ndarray

    @classmethod
    def from_features(cls, features, weights: CRFWeights) -> RegionGraph:
        """Build from :class:`~rlseg_core.regions.features.FrameFeatures` (Lab and 3D means,
        boundaries) with the distance scales of ``weights``."""
        e = features.edges
        if len(e) == 0:
            empty = np.zeros(0)
            return cls(e, empty, empty)
        i, j = e[:, 0], e[:, 1]
        b = features.boundary / max(float(np.median(features.boundary)), 1.0)
        dc = np.linalg.norm(features.lab_mean[i] - features.lab_mean[j], axis=1)
        ds = np.linalg.norm(features.xyz_mean[i] - features.xyz_mean[j], axis=1)
        return cls(
            e, b * np.exp(-dc / weights.colour_scale), b * np.exp(-ds / weights.spatial_scale)
        )


def logit(prob: np.ndarray) -> np.ndarray:
    """``log(p / (1 - p))`` of probabilities kept within ``[eps, 1 - eps]``."""
    p = np.clip(np.asarray(prob, np.float64), _EPS, 1 - _EPS)
    return np.log(p / (1 - p))


def shift_probability(prob: np.ndarray, bias: float) -> np.ndarray:
    """``sigmoid(logit(prob) + bias)``, kept within ``[eps, 1 - eps]``: the unary probability
    as the CRF sees it once its decision threshold is shifted by ``bias`` logits."""
    p = np.clip(prob, _EPS, 1 - _EPS)
    if bias:
        p = np.clip(1.0 / (1.0 + (1 - p) / p * np.exp(-bias)), _EPS, 1 - _EPS)
    return p


def solve(prob: np.ndarray, graph: RegionGraph, weights: CRFWeights) -> np.ndarray:
    """Exact MAP labelling (bool, True = object) of the binary CRF by a single min cut."""
    p = shift_probability(prob, weights.bias)
    n = p.size
    g = maxflow.Graph[float](n, max(len(graph.edges), 1))
    nodes = g.add_nodes(n)
    # source side = object: cutting the sink edge costs the object label, the source edge the
    # background
    source, sink = weights.unary * -np.log1p(-p), weights.unary * -np.log(p)
    _check_capacities(source, sink)
    g.add_grid_tedges(nodes, source, sink)
    if len(graph.edges):
        pair = weights.colour * graph.colour_affinity + weights.spatial * graph.spatial_affinity
        _check_capacities(pair)
        keep = pair > 0
        if keep.any():
            e = graph.edges[keep]
            g.add_edges(nodes[e[:, 0]], nodes[e[:, 1]], pair[keep], pair[keep])
    g.maxflow()
    return ~g.get_grid_segments(nodes)


#: A search step's rule: given ``[(score, weights)]`` of its candidates in grid order, the pair
#: it keeps.
Choice = Callable[[list[tuple[float, "CRFWeights"]]], tuple[float, "CRFWeights"]]


def first_best(scored: list[tuple[float, CRFWeights]]) -> tuple[float, CRFWeights]:
    """The best-scoring candidate, the first in grid order among equal scores."""
    return max(scored, key=lambda t: t[0])


def search_weights(
    frames: Sequence,
    probs: Sequence[np.ndarray],
    class_id: int,
    crf_grid: Sequence[float],
    bias_grid: Sequence[float],
    choose: Choice = first_best,
) -> tuple[CRFWeights, float]:
    """``(weights, pooled Jaccard)`` of a coordinate search over ``frames`` (labelled
    :class:`~rlseg_core.regions.features.FrameFeatures`) given their unary ``probs``: the bias
    from ``bias_grid``, then the colour and spatial weights from ``crf_grid`` squared, then the
    bias again, each step keeping the candidate ``choose`` picks."""
    graphs = [RegionGraph.from_features(f, CRFWeights()) for f in frames]

    def step(candidates: list[CRFWeights]) -> tuple[float, CRFWeights]:
        scored = []
        for w in candidates:
            masks = [solve(q, g, w) for q, g in zip(probs, graphs, strict=True)]
            scored.append((pooled_jaccard(frames, masks, class_id), w))
        return choose(scored)

    _, best = step([CRFWeights(bias=b) for b in bias_grid])
    pairs = itertools.product(crf_grid, repeat=2)
    _, best = step([replace(best, colour=wc, spatial=ws) for wc, ws in pairs])
    score, best = step([replace(best, bias=b) for b in bias_grid])
    return best, score


def _check_capacities(*capacities: np.ndarray) -> None:
    """Refuse capacities the graph cut cannot use: a non-finite one would never let the cut
    finish."""
    for c in capacities:
        if not np.isfinite(c).all():
            raise ModelError(
                "CRF: non-finite edge capacities (weights too large or not numbers); the model's "
                "crf_weights are out of range"
            )
