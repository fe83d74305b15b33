import numpy as np
import pytest
from imblearn.ensemble import RUSBoostClassifier
from sklearn.tree import DecisionTreeClassifier

from rlseg_core.segmenter.presence import fit_presence_classifier


def plain_fit(X, y, seed=0):
    model = RUSBoostClassifier(
        DecisionTreeClassifier(max_depth=2), n_estimators=10, random_state=seed
    )
    return model.fit(X, y)


def rare_positives():
    """3 positive components among 60 negatives, two thirds of which look like the positives:
    a tree that finds the positives errs on 40 of the 63 components."""
    X = np.concatenate([np.zeros(3), np.zeros(40), np.ones(20)])[:, None]
    y = np.concatenate([np.ones(3), np.zeros(60)]).astype(int)
    return X, y


def test_a_first_round_refused_under_uniform_weights_is_fitted_with_balanced_weights():
    X, y = rare_positives()
    with pytest.raises(ValueError, match="worse than random"):
        plain_fit(X, y)
    model, weights = fit_presence_classifier(X, y, n_estimators=10, seed=0)
    assert weights == "balanced"
    p = model.predict_proba(X)[:, 1]
    assert p[y == 1].min() > p[43:].max()  # above the negatives that look unlike them


def test_a_fit_that_succeeds_keeps_uniform_weights_and_the_plain_model():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(80, 3))
    y = (X[:, 0] + 0.3 * rng.normal(size=80) > 0.5).astype(int)
    model, weights = fit_presence_classifier(X, y, n_estimators=10, seed=3)
    assert weights == "uniform"
    np.testing.assert_array_equal(model.predict_proba(X), plain_fit(X, y, seed=3).predict_proba(X))


def test_components_no_feature_tells_apart_are_refused_under_either_weighting():
    X = np.zeros((12, 1))  # a constant tree errs on half the weight when it is balanced
    y = np.array([1] * 8 + [0] * 4)
    with pytest.raises(ValueError, match="worse than random"):
        fit_presence_classifier(X, y, n_estimators=5, seed=0)
