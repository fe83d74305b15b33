"""The generic binary object/background segmenter: boosted unary, learned binary CRF, presence.

One instance serves one :class:`~rlseg_core.config.registry.Category`. Training uses only the
cached :class:`~rlseg_core.regions.features.FrameFeatures` of the training frames, so categories are
trained independently (and in parallel) and adding one never touches another.
"""

from __future__ import annotations

import platform
from collections.abc import Callable, Sequence
from dataclasses import asdict
from pathlib import Path

import numpy as np

from rlseg_core.config.parameters import (
    checked_parameters,
    choice,
    grid,
    integer,
    names,
    number,
    optional,
    without_retired,
)
from rlseg_core.config.registry import Category
from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.regions.context import (
    check_context,
    context_width,
    design_key,
    design_matrix,
)
from rlseg_core.regions.features import FrameFeatures
from rlseg_core.regions.frame_store import release_pages
from rlseg_core.regions.precision import quantised
from rlseg_core.regions.reductions import components, from_mirror
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.examples import (
    NEGATIVE_FRAMES,
    ExamplePairs,
    example_pairs,
    positive_regions,
)
from rlseg_core.segmenter.manifest_fields import (
    check_identity,
    crf_weights,
    finite_numbers,
    unit_number,
)
from rlseg_core.segmenter.model_store import load_ensembles, read_manifest, save_model_folder
from rlseg_core.segmenter.presence import (
    component_features,
    component_targets,
    fit_presence_classifier,
    prior_probability,
)
from rlseg_core.segmenter.trees import TreeEnsemble
from rlseg_core.version import __version__

#: Unary classifiers (see ``classifier``).
CLASSIFIERS = ("adaboost", "hgb")

#: Feature columns holding a region's mean surface normal (for the room context).
NORMAL_FEATURES = ("geometry.normal_up", "geometry.normal_fwd", "geometry.normal_lat")

#: Every parameter (see :class:`BoostedCRFSegmenter`) with its default and what it accepts;
#: the defaults are the shipped models' (``docs/measured_choices.md`` says how each was chosen).
PARAMETERS = {
    "classifier": ("hgb", choice(CLASSIFIERS)),
    "n_estimators": (300, integer(1)),
    "max_depth": (6, integer(0)),
    "learning_rate": (0.5, number(0, low_open=True)),
    "hgb_learning_rate": (0.1, number(0, low_open=True)),
    "max_leaf_nodes": (31, integer(2)),
    "feature_blocks": (None, optional(names())),
    "context": (("vertical", "vertical_ring"), names()),
    "context_blocks": (("colour", "geometry", "perspective"), names()),
    "negative_frames": ("all", choice(NEGATIVE_FRAMES)),
    "positive_fraction": (0.5, number(0.5, 1)),
    "negative_ratio": (3.0, number(0, low_open=True)),
    "min_negatives": (20000, integer(0)),
    "max_positives": (None, optional(integer(1))),
    "holdout": (0.25, number(0, 1, low_open=True, high_open=True)),
    "crf_grid": ((0.0, 0.25, 0.5, 1.0, 2.0, 4.0), grid(number(0))),
    "bias_grid": ((-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0), grid(number())),
    "presence_estimators": (50, integer(1)),
    "seed": (0, integer(0)),
}

#: Parameters of earlier versions, measured no better and removed, with the one value that
#: behaves as this version does (``docs/measured_choices.md`` names the commit that held the
#: code): a stored model or registry that gives exactly this value is read without them, any
#: other value is refused.
RETIRED = {
    "max_features": 1.0,
    "early_stopping": False,
    "auto_context_folds": 0,
    "mining": "cooccurrence",
    "example_weight": "none",
    "class_weight": "none",
    "hard_negatives": 0.0,
    "calibration_folds": 0,
    "refit": False,
    "normal_grid": [0.0],
    "gate_grid": [0.0],
    "colour_scale_grid": [crf.CRFWeights.colour_scale],
    "spatial_scale_grid": [crf.CRFWeights.spatial_scale],
    "min_samples_leaf": 20,
    "l2_regularization": 0.0,
    "max_bins": 255,
}


#: The stages of :meth:`BoostedCRFSegmenter.fit`, in order, as its ``progress`` names them.
FIT_STAGES = ("examples", "unary", "calibration", "crf search", "presence")


class BoostedCRFSegmenter:
    """Binary segmenter of one category (the paper's object/background model).

    Parameters
    ----------
    category : Category
    feature_names : list of str
        Column names of the cached features (``block.feature``).
    classifier : {"adaboost", "hgb"}
        Unary classifier: histogram gradient boosting, or the paper's AdaBoost on shallow trees.
    n_estimators, max_depth
        Boosting rounds and tree depth (0: unlimited, histogram gradient boosting only).
    learning_rate, hgb_learning_rate : float
        AdaBoost's learning rate, and histogram gradient boosting's (shrinkage of each tree).
    max_leaf_nodes : int
        Leaves per histogram-gradient-boosting tree.
    feature_blocks : list of str, optional
        Use only these feature blocks' columns (default: all).
    context : list of str
        Context appended to a region's features, any of
        :data:`~rlseg_core.regions.context.CONTEXT_KINDS` (:mod:`rlseg_core.regions.context`):
        the mean of the ``context_blocks`` columns over its neighbours, over its neighbours above
        and below it, over the regions two or three steps away above and below it, over the
        whole frame, and the region's place in the room.
    context_blocks : list of str
        Feature blocks whose columns serve as context.
    negative_frames : {"with_class", "all"}
        Frames negatives are drawn from (see :func:`~rlseg_core.segmenter.examples.example_pairs`;
        negatives are mined by co-occurrence).
    positive_fraction : float
        A region is a positive example when more than this share of its labelled pixels is
        the class, a candidate negative when less than ``1 - positive_fraction`` is (in
        ``[0.5, 1]``; the paper's 0.8 leaves the regions in between out).
    negative_ratio : float
        Negatives drawn per positive.
    min_negatives : int
        Negative examples drawn at least (all candidates if fewer).
    max_positives : int or None
        Cap on positive regions per category (a uniform sample is kept); None keeps all.
    holdout : float
        Fraction of training frames held out to calibrate the sigmoid, learn the CRF weights
        and train the presence classifier.
    crf_grid : sequence of float
        Candidate colour and spatial weights.
    bias_grid : sequence of float
        Candidate unary threshold shifts (logit units). Bias, then the pairwise weights, then
        the bias again are chosen for the best held-out pooled Jaccard (coordinate search).
    presence_estimators : int
        RUSBoost rounds.
    seed : int
    """

    name = "boosted_crf"

    def __init__(self, category: Category, feature_names: Sequence[str], **params):
        where = f"category '{category.name}'"
        self.category, self.feature_names = category, list(feature_names)
        self.params = checked_parameters(where, without_retired(where, params, RETIRED), PARAMETERS)
        self.params["feature_blocks"] = self.params["feature_blocks"] or None
        self.params["context"] = check_context(self.params["context"], where)
        self.normal_columns_ = [
            self.feature_names.index(n) for n in NORMAL_FEATURES if n in self.feature_names
        ]
        if "room" in self.params["context"] and len(self.normal_columns_) != 3:
            raise ParameterError(
                f"{where}: the room context needs the geometry feature block's normals "
                f"({', '.join(NORMAL_FEATURES)})",
                "context",
            )
        self.columns_ = self._block_mask("feature_blocks", where)
        self.context_columns_ = self._block_mask("context_blocks", where)

    def _block_mask(self, parameter: str, where: str) -> np.ndarray:
        """Feature columns of the blocks the parameter ``parameter`` names (all for None)."""
        blocks = self.params[parameter]
        mask = np.array(
            [blocks is None or n.split(".", 1)[0] in blocks for n in self.feature_names], bool
        )
        if not mask.any():
            raise ParameterError(
                f"{where}: {parameter} {blocks} select no feature column", parameter
            )
        return mask

    # -- model parts ------------------------------------------------------------------------
    def _new_classifier(self):
        from sklearn.ensemble import AdaBoostClassifier, HistGradientBoostingClassifier
        from sklearn.tree import DecisionTreeClassifier

        p = self.params
        if p["classifier"] == "hgb":
            return HistGradientBoostingClassifier(
                max_iter=p["n_estimators"],
                max_depth=p["max_depth"] or None,
                max_leaf_nodes=p["max_leaf_nodes"],
                learning_rate=p["hgb_learning_rate"],
                early_stopping=False,
                random_state=p["seed"],
            )
        return AdaBoostClassifier(
            DecisionTreeClassifier(max_depth=p["max_depth"] or None),
            n_estimators=p["n_estimators"],
            learning_rate=p["learning_rate"],
            random_state=p["seed"],
        )

    def design(self, features: FrameFeatures) -> np.ndarray:
        """The unary's ``(R, D)`` input rows of a frame: the selected columns and their
        context."""
        return design_matrix(
            features,
            self.columns_,
            self.context_columns_,
            self.params["context"],
            self.normal_columns_,
        )

    @property
    def input_rows(self) -> tuple[str, Callable[[FrameFeatures], np.ndarray]]:
        """``(name, rows)``: the :func:`~rlseg_core.regions.context.design_key` of the unary's
        input rows and the function giving a frame's; categories with the same columns and
        context read the same rows, which training computes once for all of them."""
        key = design_key(
            self.columns_, self.context_columns_, self.params["context"], self.normal_columns_
        )
        return key, self.design

    @property
    def n_inputs(self) -> int:
        """Width of :meth:`design`."""
        return int(
            self.columns_.sum()
            + context_width(self.params["context"], int(self.context_columns_.sum()))
        )

    def _decision(self, rows: np.ndarray) -> np.ndarray:
        return self.unary_.decision_function(rows)

    def unary(self, features: FrameFeatures, mirror: FrameFeatures | None = None) -> np.ndarray:
        """Object probability of each region: a sigmoid of the boosted decision value (with
        ``mirror``, the features of the frame's left-right mirror, of the mean of the region's
        decision value and the mirror's read off at its pixels)."""
        decision = self._decision(self.design(features))
        if mirror is not None:
            mirrored = from_mirror(features, mirror, self._decision(self.design(mirror)))
            decision = 0.5 * (decision + mirrored)
        return self._probability(decision)

    def _probability(self, decision: np.ndarray) -> np.ndarray:
        """The calibrated sigmoid of boosted decision values."""
        return _sigmoid(self.sigmoid_[0] * decision + self.sigmoid_[1])

    def posterior(self, prob: np.ndarray) -> np.ndarray:
        """The share of a region's pixels that are the category, as estimated from its unary
        ``prob``: ``sigmoid(a logit(prob) + b)`` with ``(a, b)`` fitted on every region of the
        calibration frames (:meth:`_fit_posterior`). Unlike ``prob``, which is calibrated on the
        sampled training examples, it is comparable across categories."""
        a, b = self.posterior_
        return _sigmoid(a * crf.logit(prob) + b)

    @property
    def decision_shift(self) -> float:
        """The learned shift of the unary's decision threshold (logits; the CRF's bias)."""
        return float(self.crf_weights_.bias)

    def segment(
        self,
        features: FrameFeatures,
        use_crf: bool = True,
        mirror: FrameFeatures | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(mask, prob)``: region mask (the CRF's MAP labelling, ``prob > 0.5`` without it)
        and unary probabilities (averaged with the frame's ``mirror``, see :meth:`unary`)."""
        return self._segment(features, self.unary(features, mirror), use_crf)

    def _segment(
        self, features: FrameFeatures, prob: np.ndarray, use_crf: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`segment` given the unary probabilities ``prob``."""
        if not use_crf:
            return prob > 0.5, prob
        graph = crf.RegionGraph.from_features(features, self.crf_weights_)
        return crf.solve(prob, graph, self.crf_weights_), prob

    def _component_presence(
        self, features: FrameFeatures, comp: np.ndarray, prob: np.ndarray
    ) -> np.ndarray:
        """``P(B | CC_j)`` of each component (at least one)."""
        cf = component_features(features, comp, prob)
        if self.presence_ is None:  # too few or inseparable components: their mean probability
            return cf[:, -3].astype(np.float64)
        return self.presence_.predict_proba(cf)

    def presence(self, features: FrameFeatures, mask: np.ndarray, prob: np.ndarray) -> dict:
        """``{"prior": P(B_prior), "present": P(B | O), "components": [P(B | CC_j)]}`` of one
        frame."""
        comp = components(features, mask)
        prior = prior_probability(features, comp, prob)
        if comp.max() < 0:
            return {"prior": prior, "present": 0.0, "components": []}
        per = self._component_presence(features, comp, prob)
        return {"prior": prior, "present": float(per.max()), "components": per.tolist()}

    # -- training ---------------------------------------------------------------------------
    def can_fit(self, frames: Sequence[FrameFeatures]) -> bool:
        """Whether the unary :meth:`fit` boosts on ``frames`` gets a positive example (a region
        more than ``positive_fraction`` of the category's class) among its fitting frames."""
        p, cid = self.params, self.category.class_id
        _, fitting = self._holdout_split(frames, np.random.default_rng([p["seed"], cid]))
        return any(positive_regions(f, cid, p["positive_fraction"]).any() for f in fitting)

    def _holdout_split(self, frames, rng) -> tuple[list, list]:
        """``(calibration frames, fitting frames)``: the seeded ``holdout`` fraction and the
        rest."""
        order = rng.permutation(len(frames))
        n_hold = int(round(self.params["holdout"] * len(frames)))
        return [frames[i] for i in order[:n_hold]], [frames[i] for i in order[n_hold:]]

    def fit(
        self, frames: Sequence[FrameFeatures], cooc: np.ndarray, progress=None
    ) -> BoostedCRFSegmenter:
        """Train unary, sigmoid, CRF weights and presence classifier on training-frame features.

        The unary is boosted on the fitting frames; the sigmoid, CRF weights, posterior and
        presence classifier learn from its decision values on the held-out calibration frames.
        ``progress(stage)``, if given, is called as each of :data:`FIT_STAGES` begins.
        """
        progress = progress or (lambda stage: None)
        progress(FIT_STAGES[0])
        if not frames:
            raise RlsegError(f"category '{self.category.name}': no training frames")
        p, cid = self.params, self.category.class_id
        rng = np.random.default_rng([p["seed"], cid])
        held, rest = self._holdout_split(frames, rng)
        dtype = np.float64 if p["classifier"] == "hgb" else np.float32
        pairs = self._example_pairs(rest, cooc, rng)
        X, y = pairs.examples(rest, self.design, dtype)
        release_pages(rest)  # the rows are copied; boosting needs only them
        if len(np.unique(y)) < 2:
            raise RlsegError(
                f"category '{self.category.name}': training examples have a single class"
            )
        progress(FIT_STAGES[1])
        self.unary_ = TreeEnsemble.from_estimator(self._new_classifier().fit(X, y))
        del X
        self.metrics_ = {
            "positives": int(y.sum()),
            "negatives": int((1 - y).sum()),
            "fit_frames": len(rest),
            "holdout_frames": len(held),
        }
        progress(FIT_STAGES[2])
        decisions = [self._decision(self.design(f)) for f in held]
        self._fit_sigmoid(
            [(f, d) for f, d in zip(held, decisions, strict=True) if f.label_hist[:, cid].sum()],
            cooc,
            rng,
        )
        probs = [self._probability(d) for d in decisions]
        progress(FIT_STAGES[3])
        self.crf_weights_, crf_metrics = self._fit_crf(held, probs)
        self.posterior_ = self._fit_posterior(held, probs)
        progress(FIT_STAGES[4])
        self.presence_ = self._fit_presence(held, probs)
        self.metrics_.update(crf_metrics)
        return self

    def _example_pairs(self, frames, cooc, rng) -> ExamplePairs:
        """The category's example regions in ``frames``, drawn by the segmenter's parameters."""
        p = self.params
        return example_pairs(
            frames,
            self.category.class_id,
            cooc,
            rng,
            positive_fraction=p["positive_fraction"],
            negative_ratio=p["negative_ratio"],
            min_negatives=p["min_negatives"],
            max_positives=p["max_positives"],
            negative_frames=p["negative_frames"],
        )

    def _fit_sigmoid(self, held: Sequence[tuple[FrameFeatures, np.ndarray]], cooc, rng) -> None:
        """Platt scaling of the decision value on examples of the held-out frames that hold the
        class, ``held`` pairing each with its region decision values (a fixed slope if too
        few)."""
        self.sigmoid_ = (2.0, 0.0)
        frames = [f for f, _ in held]
        by_frame = {id(f): d[:, None] for f, d in held}
        try:
            pairs = self._example_pairs(frames, cooc, rng)
        except RlsegError:
            return
        X, y = pairs.examples(frames, lambda f: by_frame[id(f)], np.float64)
        if len(np.unique(y)) == 2 and len(y) >= 10:
            from sklearn.linear_model import LogisticRegression

            lr = LogisticRegression(C=10.0).fit(X, y)
            self.sigmoid_ = _coefficients(lr)

    def _fit_crf(
        self, hold: Sequence[FrameFeatures], probs: Sequence[np.ndarray]
    ) -> tuple[crf.CRFWeights, dict]:
        """CRF weights of the best held-out pooled Jaccard (:func:`~rlseg_core.segmenter.crf.
        search_weights`), given the held-out frames' unary ``probs``."""
        p, cid = self.params, self.category.class_id
        if not hold:
            return crf.CRFWeights(), {}
        unary_j = pooled_jaccard(hold, [q > 0.5 for q in probs], cid)
        best, best_j = crf.search_weights(hold, probs, cid, p["crf_grid"], p["bias_grid"])
        return best, {"holdout_jaccard_unary": unary_j, "holdout_jaccard_crf": best_j}

    def _fit_posterior(
        self, hold: Sequence[FrameFeatures], probs: Sequence[np.ndarray]
    ) -> tuple[float, float]:
        """``(a, b)`` of :meth:`posterior`: a logistic regression of each held-out region's
        share of class pixels on the logit of its unary ``probs``, every region of every
        held-out frame weighted by its labelled pixels (identity if they hold one class only)."""
        from sklearn.linear_model import LogisticRegression

        if not hold:
            return (1.0, 0.0)
        cid = self.category.class_id
        z = np.concatenate([crf.logit(p) for p in probs])
        labelled = np.concatenate([f.label_hist[:, 1:].sum(axis=1) for f in hold])
        share = np.concatenate([f.region_fraction(cid) for f in hold])
        positive, negative = labelled * share, labelled * (1 - share)
        if positive.sum() <= 0 or negative.sum() <= 0:
            return (1.0, 0.0)
        X = np.concatenate([z, z])[:, None]
        y = np.repeat([1, 0], len(z))
        weight = np.concatenate([positive, negative]).astype(np.float64)
        keep = weight > 0
        lr = LogisticRegression(C=10.0).fit(X[keep], y[keep], sample_weight=weight[keep])
        return _coefficients(lr)

    def _fit_presence(self, hold: Sequence[FrameFeatures], probs: Sequence[np.ndarray]):
        """RUSBoost on the connected components of the held-out CRF masks, given the held-out
        frames' unary ``probs`` (None if one class only or no fit is better than chance)."""
        cid = self.category.class_id
        feats, targets = [], []
        for f, unary in zip(hold, probs, strict=True):
            mask, prob = self._segment(f, unary)
            comp = components(f, mask)
            if comp.max() >= 0:
                feats.append(component_features(f, comp, prob))
                targets.append(component_targets(f, comp, cid))
        if not feats:
            return None
        X, y = np.concatenate(feats), np.concatenate(targets)
        self.metrics_["presence_components"], self.metrics_["presence_positive"] = (
            int(len(y)),
            int(y.sum()),
        )
        if len(np.unique(y)) < 2 or min(y.sum(), len(y) - y.sum()) < 2:
            return None
        try:
            model, weights = fit_presence_classifier(
                X, y, self.params["presence_estimators"], self.params["seed"]
            )
        except ValueError as exc:  # no fit better than chance: no usable classifier
            self.metrics_["presence_fallback"] = str(exc)
            return None
        if weights != "uniform":
            self.metrics_["presence_weights"] = weights
        return TreeEnsemble.from_estimator(model)

    # -- storage ----------------------------------------------------------------------------
    def save(self, folder: str | Path, feature_hash: str, fingerprint: str) -> None:
        """Write the model folder (tree ensembles as ``.npz``, the rest in the manifest),
        atomically."""
        import sklearn

        ensembles = {"unary": self.unary_}
        if self.presence_ is not None:
            ensembles["presence"] = self.presence_
        manifest = {
            "category": self.category.name,
            "class_id": self.category.class_id,
            "segmenter": self.name,
            "params": self.params,
            "feature_hash": feature_hash,
            "training_fingerprint": fingerprint,
            "sigmoid": list(self.sigmoid_),
            "posterior": list(self.posterior_),
            "crf_weights": asdict(self.crf_weights_),
            "metrics": self.metrics_,
            "versions": {
                "rlseg": __version__,
                "scikit-learn": sklearn.__version__,
                "numpy": np.__version__,
                "python": platform.python_version(),
            },
        }
        save_model_folder(folder, ensembles, manifest)

    @classmethod
    def load(
        cls, folder: str | Path, category: Category, feature_names: Sequence[str], feature_hash: str
    ) -> BoostedCRFSegmenter:
        """Read a model folder, refusing one of another category, segmenter kind or feature
        config."""
        folder = Path(folder)
        manifest = read_manifest(folder)
        where = folder / "manifest.json"
        check_identity(manifest, where, category, cls.name, feature_hash)
        params = manifest.get("params")
        if not isinstance(params, dict):
            raise ModelError(f"{where}: key 'params' must be an object of segmenter parameters")
        try:
            model = cls(category, feature_names, **params)
        except (RlsegError, TypeError, ValueError) as exc:
            raise ModelError(
                f"{where}: key 'params' does not fit segmenter '{cls.name}' ({exc})"
            ) from None
        model.sigmoid_ = finite_numbers(manifest, "sigmoid", 2, where)
        model.posterior_ = finite_numbers(manifest, "posterior", 2, where)
        model.crf_weights_ = crf_weights(manifest, where)
        if "presence_threshold" in manifest and unit_number(manifest, "presence_threshold", where):
            raise ModelError(
                f"{where}: key 'presence_threshold' is {manifest['presence_threshold']}; the "
                "presence gate was removed, so only 0 (no gate) is accepted"
            )
        parts = load_ensembles(folder, manifest)
        if set(parts) - {"presence"} != {"unary"}:
            raise ModelError(
                f"{where}: model parts {sorted(parts)}; expected 'unary' and optionally 'presence'"
            )
        if parts["unary"].n_features != model.n_inputs:
            raise ModelError(
                f"{where}: unary ensemble takes {parts['unary'].n_features} features, the "
                f"feature config gives {model.n_inputs}"
            )
        if "presence" in parts and parts["presence"].n_features != len(feature_names) + 4:
            raise ModelError(
                f"{where}: presence ensemble takes {parts['presence'].n_features} features, "
                f"expected {len(feature_names) + 4}"
            )
        model.unary_, model.presence_ = parts["unary"], parts.get("presence")
        metrics = manifest.get("metrics", {})
        model.metrics_ = metrics if isinstance(metrics, dict) else {}
        return model


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-z))``."""
    with np.errstate(over="ignore"):  # exp overflows to inf for a certain 0
        return 1.0 / (1.0 + np.exp(-z))


def _coefficients(lr) -> tuple[float, float]:
    """``(slope, intercept)`` of a fitted one-input logistic regression, rounded as the
    features are (:func:`~rlseg_core.regions.precision.quantised`): its solver's last bits
    follow the processor's BLAS."""
    slope, intercept = quantised([lr.coef_[0, 0], lr.intercept_[0]]).tolist()
    return slope, intercept
