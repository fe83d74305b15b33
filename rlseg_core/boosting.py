"""Vectorised evaluation of a fitted AdaBoost ensemble of decision trees.

scikit-learn's ``AdaBoostClassifier.decision_function`` calls every tree in a Python loop;
for the hundred shallow trees of a unary that dominates the cost per frame. Here the trees'
node arrays are stacked once and all trees are walked together, level by level, giving the
same decision values.
"""

from __future__ import annotations

import numpy as np
from sklearn.ensemble import AdaBoostClassifier


class StackedTrees:
    """The trees of a binary :class:`~sklearn.ensemble.AdaBoostClassifier` as padded arrays."""

    def __init__(self, model: AdaBoostClassifier):
        if len(model.classes_) != 2:
            raise ValueError("StackedTrees evaluates binary ensembles only")
        trees = [est.tree_ for est in model.estimators_]
        width = max(t.node_count for t in trees)
        n = len(trees)
        self.feature = np.zeros((n, width), np.int64)
        self.threshold = np.zeros((n, width))
        self.left = np.zeros((n, width), np.int64)
        self.right = np.zeros((n, width), np.int64)
        self.positive = np.zeros((n, width), bool)
        for k, t in enumerate(trees):
            c = t.node_count
            leaf = t.children_left[:c] < 0
            self.feature[k, :c] = np.where(leaf, 0, t.feature[:c])
            self.threshold[k, :c] = t.threshold[:c]
            self.left[k, :c] = np.where(leaf, np.arange(c), t.children_left[:c])
            self.right[k, :c] = np.where(leaf, np.arange(c), t.children_right[:c])
            self.positive[k, :c] = t.value[:c, 0, :].argmax(axis=1) == 1
        self.depth = max(est.get_depth() for est in model.estimators_)
        weights = np.asarray(model.estimator_weights_[: n], np.float64)
        self.weights = weights / weights.sum()

    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """Equal to the ensemble's ``decision_function``: SAMME's symmetric votes (+1 for the
        predicted class, -1 for the other) summed over the two class columns, i.e. twice the
        normalised weight voting for class 1 minus that voting for class 0."""
        n, t = X.shape[0], self.feature.shape[0]
        trees = np.arange(t)[None, :]
        node = np.zeros((n, t), np.int64)
        rows = np.arange(n)[:, None]
        for _ in range(self.depth):
            go_left = X[rows, self.feature[trees, node]] <= self.threshold[trees, node]
            node = np.where(go_left, self.left[trees, node], self.right[trees, node])
        votes = np.where(self.positive[trees, node], 2.0, -2.0)
        return votes @ self.weights
