"""Object presence from the connected components of a predicted region mask.

``P(B | CC_j)`` comes from a RUSBoost classifier (imbalanced-learn) on component features
(:func:`fit_presence_classifier`);
``P(B | O)`` is the maximum over components, and the prior ``P(B_prior)`` the mean unary
probability of the components over ``min_prior_px`` pixels.
"""

from __future__ import annotations

import numpy as np

from rlseg_core.regions.features import FrameFeatures
from rlseg_core.regions.reductions import group_mean


def component_features(features: FrameFeatures, comp: np.ndarray, prob: np.ndarray) -> np.ndarray:
    """``(K, D + 4)``: pixel-weighted mean region features, log size, mean and max probability,
    region count."""
    k = comp.max() + 1
    if k <= 0:
        return np.zeros((0, features.X.shape[1] + 4), np.float32)
    inside = comp >= 0
    c, w = comp[inside], features.pixel_count[inside].astype(np.float64)
    mean_x, size = group_mean(c, features.X[inside], k, w)
    mean_p, _ = group_mean(c, prob[inside], k, w)
    max_p = np.full(k, 0.0)
    np.maximum.at(max_p, c, prob[inside])
    n_regions = np.bincount(c, minlength=k)
    return np.column_stack([mean_x, np.log1p(size), mean_p, max_p, n_regions]).astype(np.float32)


def component_targets(
    features: FrameFeatures, comp: np.ndarray, class_id: int, min_overlap: float = 0.5
) -> np.ndarray:
    """1 where at least ``min_overlap`` of a component's labelled pixels are ``class_id``."""
    k = comp.max() + 1
    inside = comp >= 0
    hist = features.label_hist[inside]
    labelled = np.bincount(comp[inside], hist[:, 1:].sum(axis=1), k)
    hit = np.bincount(comp[inside], hist[:, class_id], k)
    return (hit >= min_overlap * np.maximum(labelled, 1)).astype(int) & (labelled > 0)


def prior_probability(
    features: FrameFeatures, comp: np.ndarray, prob: np.ndarray, min_prior_px: int = 50
) -> float:
    """Mean over the components larger than ``min_prior_px`` of their pixel-weighted mean
    probability."""
    k = comp.max() + 1
    if k <= 0:
        return 0.0
    inside = comp >= 0
    w = features.pixel_count[inside].astype(np.float64)
    mean_p, size = group_mean(comp[inside], prob[inside], k, w)
    big = size > min_prior_px
    return float(mean_p[big].mean()) if big.any() else 0.0


def fit_presence_classifier(X: np.ndarray, y: np.ndarray, n_estimators: int, seed: int):
    """``(model, weights)``: RUSBoost with depth-2 trees fitted to components ``X`` with
    targets ``y``, and the initial sample weights it took.

    RUSBoost fits each tree on a balanced under-sample but scores it, as AdaBoost does, on
    every component. With uniform weights and few positives, a first tree that finds the
    positives errs on more than half of the weight and is refused; the fit is then made
    again with each class's initial weights summing to one half (``weights`` is
    ``"balanced"``, else ``"uniform"``). Raises ValueError if that fails too.
    """
    from imblearn.ensemble import RUSBoostClassifier
    from sklearn.tree import DecisionTreeClassifier

    def fit(sample_weight):
        model = RUSBoostClassifier(
            DecisionTreeClassifier(max_depth=2), n_estimators=n_estimators, random_state=seed
        )
        return model.fit(X, y, sample_weight=sample_weight)

    try:
        return fit(None), "uniform"
    except ValueError:
        counts = np.bincount(y, minlength=2).astype(np.float64)
        return fit(0.5 / counts[y]), "balanced"
