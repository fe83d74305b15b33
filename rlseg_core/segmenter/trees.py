"""Boosted tree ensembles as plain, validated arrays: what a model file stores of an estimator.

A fitted binary :class:`~sklearn.ensemble.AdaBoostClassifier` (the unary and, through
imbalanced-learn's RUSBoost, the presence classifier) or
:class:`~sklearn.ensemble.HistGradientBoostingClassifier` is converted once, after training,
into a :class:`TreeEnsemble`: per tree and node the split feature, threshold, children, the
side taken by missing values, and the leaf contribution. Its decision value is the bias plus
the sum of the reached leaves' values, equal to the estimator's ``decision_function``. Where
the package's compiled walk (``_treewalk.c``) was built, it walks the trees; otherwise numpy walks
all trees together, level by level. Both add the leaf values in tree order and give the same
numbers.

Stored as ``.npz`` and read with ``allow_pickle=False``, a tree ensemble holds numbers only:
loading validates shapes, dtypes, finiteness and that every index is in range and every child
lies after its parent (so every walk ends at a leaf), and nothing in it can choose code to run.
"""

from __future__ import annotations

import ctypes
import importlib.util
import weakref
from dataclasses import dataclass
from functools import cache, cached_property
from pathlib import Path

import numpy as np

from rlseg_core.errors import ModelError
from rlseg_core.io.atomic import write_with
from rlseg_core.io.bounded import load_npz

#: Array names of a stored ensemble, with the dtype each is read as.
ARRAYS = {
    "feature": np.int32,
    "threshold": np.float64,
    "left": np.int32,
    "right": np.int32,
    "missing_left": np.bool_,
    "value": np.float64,
    "bias": np.float64,
    "n_features": np.int64,
}


#: Limits of a stored ensemble, checked before its arrays are decompressed or walked: its
#: arrays' bytes, its trees, the nodes of a tree, and the levels from a root to a leaf.
MAX_ENSEMBLE_BYTES = 256 * 2**20
MAX_TREES = 100_000
MAX_NODES = 2**16
MAX_DEPTH = 64
#: Most leaf positions of a complete layout (trees times ``2**depth``); an ensemble with more
#: is walked node by node.
COMPLETE_POSITIONS_LIMIT = 2**22

#: Deepest ensemble walked on its complete layout (``2**depth`` leaf positions a tree); deeper
#: ones, whose complete trees would be too large, are walked node by node.
COMPLETE_DEPTH_LIMIT = 12


@cache
def native_walk():
    """The compiled walk of the complete layout (a ctypes function), or None where the extension
    was not built (the numpy walk is used then)."""
    spec = importlib.util.find_spec("rlseg_core.segmenter._treewalk")
    if spec is None or not spec.origin:
        return None
    try:
        walk = ctypes.CDLL(spec.origin).rlseg_walk_complete
    except (OSError, AttributeError):
        return None
    pointer, size = ctypes.c_void_p, ctypes.c_int64
    walk.argtypes = [pointer, size, size, pointer, pointer, pointer, pointer, size, size]
    walk.argtypes += [ctypes.c_double, pointer]
    walk.restype = ctypes.c_int
    return walk


#: ``(rows, their feature-major copy)`` of the last :func:`_feature_major` of read-only rows,
#: the rows by weak reference.
_last_feature_major: tuple = (lambda: None, None)


def _feature_major(X: np.ndarray) -> np.ndarray:
    """``X`` as feature-major float64 columns, as the compiled walk reads them; the copy of
    read-only rows that own their data (the design rows the categories of a frame share,
    which nothing can change) is made once."""
    global _last_feature_major
    rows, columns = _last_feature_major
    if rows() is X:
        return columns
    columns = np.ascontiguousarray(X.T, np.float64)
    if not X.flags.writeable and X.flags.owndata:
        _last_feature_major = (weakref.ref(X), columns)
    return columns


def _in_tree_order(bias: float, leaf_values: np.ndarray) -> np.ndarray:
    """``bias`` plus each row's ``(N, T)`` leaf values added tree after tree, the compiled walk's
    order, so that every walk gives the same bits."""
    out = np.full(leaf_values.shape[0], bias, np.float64)
    for column in leaf_values.T:
        out += column
    return out


class _Flat:
    """The rows of ``X`` flattened for the level-by-level walk of ``trees`` trees of ``width``
    positions each."""

    def __init__(self, X: np.ndarray, trees: int, width: int):
        self.values = X.ravel()
        self.row_start = (np.arange(X.shape[0]) * X.shape[1])[:, None]
        self.tree_offset = (np.arange(trees) * width)[None, :]
        # without missing values, one comparison decides
        self.missing = bool(np.isnan(self.values).any())

    def goes_left(self, at, feature, threshold, missing_left) -> np.ndarray:
        """Whether each row goes left at the nodes ``at`` (flat indices into the flat node
        arrays ``feature``, ``threshold`` and ``missing_left``, the side of a NaN)."""
        x = self.values[self.row_start + feature[at]]
        go_left = x <= threshold[at]
        return np.where(np.isnan(x), missing_left[at], go_left) if self.missing else go_left


@dataclass(frozen=True, eq=False)
class TreeEnsemble:
    """An additive ensemble of binary decision trees, padded to a common node count.

    Attributes
    ----------
    feature : (T, W) int32
        Split feature of each node (0 at leaves).
    threshold : (T, W) float64
        A sample goes left when ``x[feature] <= threshold``.
    left, right : (T, W) int32
        Children; a leaf points to itself on both sides.
    missing_left : (T, W) bool
        Side taken by a NaN feature value.
    value : (T, W) float64
        Contribution of each leaf to the decision value (0 at inner nodes).
    bias : float
        Constant added to the decision value.
    n_features : int
        Number of input columns.
    """

    feature: np.ndarray
    threshold: np.ndarray
    left: np.ndarray
    right: np.ndarray
    missing_left: np.ndarray
    value: np.ndarray
    bias: float
    n_features: int

    def __post_init__(self):
        object.__setattr__(self, "depth", _validated_depth(self, "tree ensemble"))

    # -- conversion from fitted estimators ----------------------------------------------------
    @classmethod
    def from_estimator(cls, model) -> TreeEnsemble:
        """Convert a fitted binary AdaBoost (or RUSBoost) or histogram gradient boosting model."""
        from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier

        if len(model.classes_) != 2:
            raise ModelError(
                f"{type(model).__name__}: only binary ensembles can be stored, got classes "
                f"{list(model.classes_)}"
            )
        if isinstance(model, HistGradientBoostingClassifier):
            return cls._from_hgb(model)
        if isinstance(model, AdaBoostClassifier):
            return cls._from_adaboost(model)
        raise ModelError(
            f"cannot store a {type(model).__name__}; expected AdaBoost or histogram gradient "
            f"boosting"
        )

    @classmethod
    def _from_adaboost(cls, model) -> TreeEnsemble:
        """SAMME's binary decision value: each tree votes ``+-2`` times its normalised weight."""
        trees = [est.tree_ for est in model.estimators_]
        weights = np.asarray(model.estimator_weights_[: len(trees)], np.float64)
        weights = weights / weights.sum()
        nodes = []
        for t, w in zip(trees, weights, strict=False):
            c = t.node_count
            positive = t.value[:c, 0, :].argmax(axis=1) == 1
            missing = getattr(t, "missing_go_to_left", np.ones(c, np.uint8))[:c].astype(bool)
            nodes.append(
                (
                    t.feature[:c],
                    t.threshold[:c],
                    t.children_left[:c],
                    t.children_right[:c],
                    missing,
                    np.where(positive, 2.0 * w, -2.0 * w),
                )
            )
        return cls._padded(nodes, 0.0, model.n_features_in_)

    @classmethod
    def _from_hgb(cls, model) -> TreeEnsemble:
        """Baseline plus the leaf values of every iteration's tree (numeric splits only)."""
        nodes = []
        for (predictor,) in model._predictors:
            n = predictor.nodes
            if n["is_categorical"].any():
                raise ModelError(
                    "histogram gradient boosting with categorical splits cannot be stored"
                )
            leaf = n["is_leaf"].astype(bool)
            left, right = n["left"].astype(np.int64), n["right"].astype(np.int64)
            nodes.append(
                (
                    n["feature_idx"],
                    n["num_threshold"],
                    np.where(leaf, -1, left),
                    np.where(leaf, -1, right),
                    n["missing_go_to_left"].astype(bool),
                    n["value"],
                )
            )
        return cls._padded(
            nodes, float(np.ravel(model._baseline_prediction)[0]), model.n_features_in_
        )

    @classmethod
    def _padded(cls, nodes, bias: float, n_features: int) -> TreeEnsemble:
        """Stack per-tree node arrays (children ``-1`` at leaves) into padded ``(T, W)`` arrays."""
        width = max(len(n[0]) for n in nodes)
        shape = (len(nodes), width)
        out = {
            k: np.zeros(shape, dtype)
            for k, dtype in ARRAYS.items()
            if k not in ("bias", "n_features")
        }
        out["left"][:] = out["right"][:] = np.arange(width)
        for k, (feature, threshold, left, right, missing, value) in enumerate(nodes):
            c = len(feature)
            leaf = np.asarray(left) < 0
            out["feature"][k, :c] = np.where(leaf, 0, feature)
            out["threshold"][k, :c] = np.where(leaf, 0.0, threshold)
            out["left"][k, :c] = np.where(leaf, np.arange(c), left)
            out["right"][k, :c] = np.where(leaf, np.arange(c), right)
            out["missing_left"][k, :c] = missing
            out["value"][k, :c] = np.where(leaf, value, 0.0)
        return cls(**out, bias=float(bias), n_features=int(n_features))

    @classmethod
    def mean(cls, ensembles: list[TreeEnsemble]) -> TreeEnsemble:
        """One ensemble whose decision value is the mean of ``ensembles``' (same inputs)."""
        widths = {e.n_features for e in ensembles}
        if len(widths) != 1:
            raise ModelError(f"cannot average tree ensembles of different widths {sorted(widths)}")
        width = max(e.feature.shape[1] for e in ensembles)
        out = {}
        for name in ("feature", "threshold", "left", "right", "missing_left", "value"):
            parts = []
            for e in ensembles:
                a = getattr(e, name)
                pad = np.zeros((a.shape[0], width - a.shape[1]), a.dtype)
                if name in ("left", "right"):
                    pad[:] = np.arange(a.shape[1], width)
                parts.append(np.concatenate([a, pad], axis=1))
            out[name] = np.concatenate(parts)
        out["value"] = out["value"] / len(ensembles)
        bias = float(np.mean([e.bias for e in ensembles]))
        return cls(**out, bias=bias, n_features=widths.pop())

    # -- evaluation -----------------------------------------------------------------------------
    def decision_function(self, X: np.ndarray) -> np.ndarray:
        """Decision value of each row of ``X`` (``(N, n_features)``); equal to the estimator's.

        Ensembles of at most :data:`COMPLETE_DEPTH_LIMIT` levels and
        :data:`COMPLETE_POSITIONS_LIMIT` leaf positions are walked on their complete layout
        (:attr:`_complete`), by the compiled walk where it was built (:func:`native_walk`) or by
        numpy (:meth:`_walk_complete`); others node by node (:meth:`_walk_nodes`).
        All give the same numbers (leaf values are added in tree order).
        """
        X = np.asarray(X)
        if X.ndim != 2 or X.shape[1] != self.n_features:
            raise ModelError(
                f"tree ensemble expects {self.n_features} feature columns, got an array of shape "
                f"{X.shape}"
            )
        if (
            self.depth > COMPLETE_DEPTH_LIMIT
            or self.feature.shape[0] << self.depth > COMPLETE_POSITIONS_LIMIT
        ):
            return self._walk_nodes(X)
        walk = native_walk()
        if walk is None:
            return self._walk_complete(X)
        feature, threshold, missing_left, leaf_value = self._native_layout
        columns = _feature_major(X)
        out = np.empty(X.shape[0], np.float64)
        status = walk(
            columns.ctypes.data,
            X.shape[0],
            X.shape[1],
            feature.ctypes.data,
            threshold.ctypes.data,
            missing_left.ctypes.data,
            leaf_value.ctypes.data,
            feature.shape[0],
            self.depth,
            float(self.bias),
            out.ctypes.data,
        )
        if status:
            raise ModelError(
                f"tree ensemble: a split feature lies outside the {X.shape[1]} feature columns"
            )
        return out

    def _walk_complete(self, X: np.ndarray) -> np.ndarray:
        """:meth:`decision_function` by numpy on the complete layout, all trees level by level."""
        feature, threshold, missing_left, leaf_value = self._complete
        t, inner = feature.shape
        nodes = (feature.ravel(), threshold.ravel(), missing_left.ravel())
        flat = _Flat(X, t, inner)
        node = np.zeros((X.shape[0], t), np.intp)  # heap position: children of p are 2p+1, 2p+2
        for _ in range(self.depth):
            at = flat.tree_offset + node
            node = 2 * node + 2 - flat.goes_left(at, *nodes)
        leaf = (np.arange(t) * (inner + 1))[None, :] + node - inner
        return _in_tree_order(self.bias, leaf_value.ravel()[leaf])

    def _walk_nodes(self, X: np.ndarray) -> np.ndarray:
        """:meth:`decision_function` by following each tree's child indices, level by level."""
        t, width = self.feature.shape
        flat = _Flat(X, t, width)
        node = np.broadcast_to(flat.tree_offset, (X.shape[0], t))
        for _ in range(self.depth):
            go_left = flat.goes_left(
                node, self.feature.ravel(), self.threshold.ravel(), self.missing_left.ravel()
            )
            node = self._children[node, go_left.view(np.uint8)]
        return _in_tree_order(self.bias, self.value.ravel()[node])

    @cached_property
    def _complete(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The trees as complete binary trees of :attr:`depth` levels, in heap order: split
        feature, threshold and missing side of the ``2**depth - 1`` inner positions ``(T, I)``
        and the value of the ``2**depth`` leaf positions ``(T, I + 1)``. A leaf reached before
        the last level fills every position below it (its children are itself), so a walk of
        exactly ``depth`` levels ends on its value (computed once per ensemble)."""
        t = self.feature.shape[0]
        trees = np.arange(t)[:, None]
        node = np.zeros((t, 1), np.int64)
        levels = []
        for _ in range(self.depth):
            levels.append(node)
            # position i of a level has children 2i and 2i + 1 on the next
            node = np.stack([self.left[trees, node], self.right[trees, node]], axis=-1)
            node = node.reshape(t, -1)
        inner = np.concatenate(levels, axis=1) if levels else np.zeros((t, 0), np.int64)
        return (
            self.feature[trees, inner],
            self.threshold[trees, inner],
            self.missing_left[trees, inner],
            self.value[trees, node],
        )

    @cached_property
    def _native_layout(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:attr:`_complete` as the compiled walk reads it: contiguous int64 features, float64
        thresholds and values, uint8 missing sides."""
        feature, threshold, missing_left, leaf_value = self._complete
        return (
            np.ascontiguousarray(feature, np.int64),
            np.ascontiguousarray(threshold, np.float64),
            np.ascontiguousarray(missing_left, np.uint8),
            np.ascontiguousarray(leaf_value, np.float64),
        )

    @cached_property
    def _children(self) -> np.ndarray:
        """``(trees * nodes, 2)`` flat node indices: ``[node, 1]`` the left child, ``[node, 0]``
        the right (computed once per ensemble, not per call)."""
        t, width = self.feature.shape
        offset = np.repeat(np.arange(t) * width, width)[:, None]
        return np.stack([self.right, self.left], axis=-1).reshape(-1, 2) + offset

    def predict_proba(self, X: np.ndarray) -> np.ndarray:
        """Probability of the positive class, ``sigmoid(decision)`` (both ensembles' binary
        rule)."""
        return 1.0 / (1.0 + np.exp(-self.decision_function(X)))

    # -- storage ------------------------------------------------------------------------------
    def arrays(self) -> dict[str, np.ndarray]:
        """The plain arrays a model file stores."""
        return {k: np.asarray(getattr(self, k), dtype) for k, dtype in ARRAYS.items()}

    def save(self, path: str | Path) -> None:
        """Write the ensemble as an ``.npz`` file, atomically."""
        write_with(path, lambda tmp: np.savez_compressed(tmp, **self.arrays()))

    @classmethod
    def load(cls, path: str | Path) -> TreeEnsemble:
        """Read and validate an ensemble written by :meth:`save`; anything else is a
        :class:`ModelError`."""
        path = Path(path)
        raw = load_npz(path, "tree ensemble", ModelError, names=ARRAYS, budget=MAX_ENSEMBLE_BYTES)
        if set(raw) != set(ARRAYS):
            missing, extra = sorted(set(ARRAYS) - set(raw)), sorted(set(raw) - set(ARRAYS))
            raise ModelError(
                f"{path}: not a tree ensemble (missing arrays {missing}, unexpected {extra})"
            )
        try:
            return cls(**_checked_arrays(raw, path))
        except ModelError as exc:
            if str(exc).startswith(str(path)):
                raise
            raise ModelError(f"{path}: {exc}") from None


def _checked_arrays(raw: dict, where) -> dict:
    """Cast the stored arrays to their dtypes after checking kinds and shapes."""
    out = {}
    for name, dtype in ARRAYS.items():
        a = raw[name]
        kind = np.dtype(dtype).kind
        allowed = {"i": "iu", "f": "fiu", "b": "b"}[kind]
        if a.dtype.kind not in allowed:
            raise ModelError(
                f"{where}: array '{name}' has dtype {a.dtype}, expected {np.dtype(dtype).name}"
            )
        if (
            kind == "i"
            and a.size
            and (a.min() < np.iinfo(dtype).min or a.max() > np.iinfo(dtype).max)
        ):
            raise ModelError(
                f"{where}: array '{name}' holds values outside the {np.dtype(dtype).name} range"
            )
        out[name] = a.astype(dtype)
    for name in ("bias", "n_features"):
        if out[name].shape != ():
            raise ModelError(f"{where}: '{name}' must be a scalar, got shape {out[name].shape}")
        out[name] = out[name].item()
    return out


def _validated_depth(e: TreeEnsemble, where) -> int:
    """Check every array of ``e`` (within the limits :data:`MAX_TREES`, :data:`MAX_NODES`,
    :data:`MAX_DEPTH`); return the number of levels a walk needs to reach a leaf. The cost is
    linear in the number of nodes."""
    shape = np.shape(e.feature)
    if len(shape) != 2 or shape[0] < 1 or shape[1] < 1:
        raise ModelError(
            f"{where}: node arrays must be (trees, nodes) with at least one of each, got shape "
            f"{shape}"
        )
    if shape[0] > MAX_TREES or shape[1] > MAX_NODES:
        raise ModelError(
            f"{where}: {shape[0]} trees of {shape[1]} nodes; at most {MAX_TREES} trees of "
            f"{MAX_NODES} nodes are read"
        )
    for name in ("threshold", "left", "right", "missing_left", "value"):
        if np.shape(getattr(e, name)) != shape:
            raise ModelError(
                f"{where}: array '{name}' has shape {np.shape(getattr(e, name))}, expected {shape}"
            )
    if not (isinstance(e.n_features, (int, np.integer)) and 1 <= e.n_features <= 10**7):
        raise ModelError(f"{where}: n_features must be a positive integer, got {e.n_features!r}")
    if not np.isfinite(e.bias) or not np.isfinite(e.value).all():
        raise ModelError(f"{where}: leaf values and bias must be finite numbers")
    if np.isnan(e.threshold).any():
        raise ModelError(f"{where}: thresholds must not be NaN")
    width = shape[1]
    col = np.broadcast_to(np.arange(width), shape)
    leaf = (e.left == col) & (e.right == col)
    inner = ~leaf
    if ((e.left < 0) | (e.left >= width) | (e.right < 0) | (e.right >= width)).any():
        raise ModelError(f"{where}: child indices must lie in [0, {width})")
    if ((e.left <= col) & inner).any() or ((e.right <= col) & inner).any():
        raise ModelError(f"{where}: every inner node's children must come after it (no cycles)")
    # leaves too: the complete layout repeats a leaf's feature below it, and walks read it
    if ((e.feature < 0) | (e.feature >= e.n_features)).any():
        raise ModelError(
            f"{where}: split features must lie in [0, {e.n_features}), leaves' included"
        )
    if (e.value[inner] != 0).any():
        raise ModelError(f"{where}: inner nodes must carry no leaf value")
    flat = np.arange(shape[0])[:, None] * width
    kids = np.concatenate([(flat + e.left)[inner], (flat + e.right)[inner]])
    if np.bincount(kids).max(initial=0) > 1:
        raise ModelError(f"{where}: a node is the child of more than one parent (not a tree)")
    # Levels from the roots, one frontier at a time: every node enters a frontier at most once
    # (it has one parent), so the cost is linear in the nodes.
    children = np.stack([(flat + e.left).ravel(), (flat + e.right).ravel()], axis=1)
    is_inner = inner.ravel()
    frontier, depth = flat.ravel(), 0
    while True:
        frontier = frontier[is_inner[frontier]]
        if not frontier.size:
            return depth
        depth += 1
        if depth > MAX_DEPTH:
            raise ModelError(f"{where}: trees deeper than {MAX_DEPTH} levels are not read")
        frontier = children[frontier].ravel()
