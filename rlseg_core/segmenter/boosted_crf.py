"""The generic binary object/background segmenter: boosted unary, learned binary CRF, presence.

One instance serves one :class:`~rlseg_core.config.registry.Category`. Training uses only the
cached :class:`~rlseg_core.regions.features.FrameFeatures` of the training frames, so categories are
trained independently (and in parallel) and adding one never touches another.
"""

from __future__ import annotations

import itertools
import platform
from collections.abc import Callable, Sequence
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from rlseg_core.config.parameters import (
    checked_parameters,
    choice,
    flag,
    grid,
    integer,
    names,
    number,
    optional,
)
from rlseg_core.config.registry import Category
from rlseg_core.errors import ModelError, ParameterError, RlsegError
from rlseg_core.io.frame_store import release_pages
from rlseg_core.io.model_store import load_ensembles, read_manifest, save_model_folder
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.regions.context import (
    AUTO_CONTEXT_COLUMNS,
    auto_context,
    check_context,
    context_width,
    design_key,
    design_matrix,
)
from rlseg_core.regions.features import FrameFeatures
from rlseg_core.regions.reductions import components, from_mirror
from rlseg_core.segmenter import crf
from rlseg_core.segmenter.examples import (
    MINING,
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

#: Ways to weight the unary's training examples (see ``example_weight``).
EXAMPLE_WEIGHTS = ("none", "pixels")

#: Ways to weight the boosted unary's examples by class (see ``class_weight``).
CLASS_WEIGHTS = ("none", "balanced")

#: Feature columns holding a region's mean surface normal (for the CRF's normal term).
NORMAL_FEATURES = ("geometry.normal_up", "geometry.normal_fwd", "geometry.normal_lat")

#: Every parameter (see :class:`BoostedCRFSegmenter`) with its default and what it accepts.
PARAMETERS = {
    "classifier": ("adaboost", choice(CLASSIFIERS)),
    "n_estimators": (100, integer(1)),
    "max_depth": (2, integer(0)),
    "learning_rate": (0.5, number(0, low_open=True)),
    "hgb_learning_rate": (0.1, number(0, low_open=True)),
    "max_leaf_nodes": (31, integer(2)),
    "min_samples_leaf": (20, integer(1)),
    "l2_regularization": (0.0, number(0)),
    "max_bins": (255, integer(2, 255)),
    "max_features": (1.0, number(0, 1, low_open=True)),
    "early_stopping": (False, flag()),
    "feature_blocks": (None, optional(names())),
    "context": ((), names()),
    "context_blocks": (("colour", "geometry", "perspective"), names()),
    "auto_context_folds": (0, integer(0, never=(1,))),
    "mining": ("cooccurrence", choice(MINING)),
    "negative_frames": ("with_class", choice(NEGATIVE_FRAMES)),
    "positive_fraction": (0.8, number(0.5, 1)),
    "negative_ratio": (1.0, number(0, low_open=True)),
    "example_weight": ("none", choice(EXAMPLE_WEIGHTS)),
    "class_weight": ("none", choice(CLASS_WEIGHTS)),
    "min_negatives": (0, integer(0)),
    "hard_negatives": (0.0, number(0)),
    "max_positives": (4000, optional(integer(1))),
    "holdout": (0.25, number(0, 1, low_open=True, high_open=True)),
    "calibration_folds": (0, integer(0, never=(1,))),
    "refit": (False, flag()),
    "crf_grid": ((0.0, 0.25, 0.5, 1.0, 2.0, 4.0), grid(number(0))),
    "normal_grid": ((0.0,), grid(number(0))),
    "bias_grid": ((-3.0, -2.0, -1.5, -1.0, -0.5, 0.0, 0.5, 1.0), grid(number())),
    "colour_scale_grid": ((10.0,), grid(number(0, low_open=True))),
    "spatial_scale_grid": ((0.3,), grid(number(0, low_open=True))),
    "presence_estimators": (50, integer(1)),
    "gate_grid": ((0.0,), grid(number(0, 1))),
    "seed": (0, integer(0)),
}


class BoostedCRFSegmenter:
    """Binary segmenter of one category (the paper's object/background model).

    Parameters
    ----------
    category : Category
    feature_names : list of str
        Column names of the cached features (``block.feature``).
    classifier : {"adaboost", "hgb"}
        Unary classifier: AdaBoost on shallow trees, or histogram gradient boosting.
    n_estimators, max_depth, learning_rate
        Boosting rounds, tree depth (0: unlimited, histogram gradient boosting only) and the
        AdaBoost learning rate.
    hgb_learning_rate : float
        Histogram gradient boosting's learning rate (shrinkage of each tree).
    max_leaf_nodes : int
        Leaves per histogram-gradient-boosting tree.
    min_samples_leaf, l2_regularization
        Histogram gradient boosting only: examples a leaf holds at least, and the L2 penalty
        on leaf values (scikit-learn's parameters).
    max_bins : int
        Histogram gradient boosting only: bins each feature is cut into before boosting
        (2 to 255; scikit-learn's parameter). Fewer bins make each tree faster to grow.
    max_features : float
        The share of the feature columns, drawn at random (seeded) at every node, among which
        its split is chosen (in ``(0, 1]``; scikit-learn's parameter, for both classifiers).
        Below 1 each tree is weaker, the trees differ more and each grows faster.
    early_stopping : bool
        Histogram gradient boosting only: stop adding trees once the loss on a tenth of the
        examples, held out, has not improved for 10 rounds (``n_estimators`` is then a cap).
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
    auto_context_folds : int
        0: one boosted unary. k >= 2: two stages (auto-context); the second also sees the first
        stage's decision values of the region, its neighbours and the frame
        (:func:`~rlseg_core.regions.context.auto_context`), which on the training frames come from
        k-fold cross-fitting so that the second stage learns from honest first-stage values. At
        run time the first stage is the mean of the k fold models, so the second stage reads
        values of the kind it learned on.
    mining : {"cooccurrence", "random"}
        Negative mining (see :func:`rlseg_core.segmenter.examples.example_pairs`).
    negative_frames : {"with_class", "all"}
        Frames negatives are drawn from.
    positive_fraction : float
        A region is a positive example when more than this share of its labelled pixels is
        the class, a candidate negative when less than ``1 - positive_fraction`` is (in
        ``[0.5, 1]``; the paper's 0.8 leaves the regions in between out).
    negative_ratio : float
        Negatives drawn per positive.
    example_weight : {"none", "pixels"}
        Weight of each training example in the unary and its sigmoid: equal, or the region's
        pixel count (relative to the mean), so the loss counts pixels as the Jaccard does.
    class_weight : {"none", "balanced"}
        Weight of the boosted unary's examples by class: equal, or inversely to the class's
        count (scikit-learn's ``"balanced"``: positives and negatives weigh the same in all),
        times the ``example_weight``. The sigmoid is fitted without it. Either weighting makes
        histogram gradient boosting much slower to fit: scikit-learn then bins each feature at
        weighted quantiles, one percentile at a time (chair, 20 rounds, on the bundled
        sample's 24 train frames: 77 s balanced, 1.2 s unweighted, on 2 cores).
    min_negatives : int
        Negative examples drawn at least (all candidates if fewer).
    hard_negatives : float
        0: one boosted unary on the drawn examples. r > 0: bootstrapping: the unary is boosted
        again with ``r`` times as many further negatives added, the candidate negatives of the
        fitting frames (not drawn) that the first unary scores highest, i.e. its most confident
        false positives.
    max_positives : int or None
        Cap on positive regions per category (a uniform sample is kept); None keeps all.
    holdout : float
        Fraction of training frames held out to calibrate the sigmoid, learn the CRF weights
        and train the presence classifier (without ``calibration_folds``).
    calibration_folds : int
        0: calibrate on the ``holdout`` frames. k >= 2: cross-fitted calibration: a unary is
        boosted on each k-1 of k seeded folds of the training frames and scores the fold left
        out, so the sigmoid, CRF weights and presence classifier learn from every training
        frame's out-of-fold values. The unary kept is then the mean of the k fold unaries (or,
        with ``refit``, one boosted on every frame).
    refit : bool
        After calibration, fit the unary again on every training frame, keeping the
        calibration: with the hold-out, rare categories get a third more examples.
    crf_grid : sequence of float
        Candidate colour and spatial weights.
    normal_grid : sequence of float
        Candidate weights of the surface-normal term, searched after the colour and spatial
        weights (``(0.0,)``: no normal term).
    bias_grid : sequence of float
        Candidate unary threshold shifts (logit units). Bias, then the pairwise weights, then
        the bias again are chosen for the best held-out pooled Jaccard (coordinate search).
    colour_scale_grid, spatial_scale_grid : sequence of float
        Candidate distance scales of the colour term (Lab units) and of the spatial term
        (metres), positive. With more than one candidate, the scale pair is searched after the
        normal weight, then the colour and spatial weights again, before the last bias. The
        search starts from the first pair: one that switches the pairwise terms off (a tiny
        scale) leaves every weight, and then every pair, tied, so put working scales first.
    presence_estimators : int
        RUSBoost rounds.
    gate_grid : sequence of float
        Candidate presence thresholds: components of the CRF mask with ``P(B | CC)`` below the
        one with the best held-out pooled Jaccard are dropped (``(0.0,)``: keep every component).
    seed : int
    """

    name = "boosted_crf"

    def __init__(self, category: Category, feature_names: Sequence[str], **params):
        where = f"category '{category.name}'"
        self.category, self.feature_names = category, list(feature_names)
        self.params = checked_parameters(where, params, PARAMETERS)
        self.params["feature_blocks"] = self.params["feature_blocks"] or None
        self.params["context"] = check_context(self.params["context"], where)
        if (
            self.params["calibration_folds"]
            and self.params["auto_context_folds"]
            and not self.params["refit"]
        ):
            raise ParameterError(
                f"{where}: auto-context with calibration_folds needs refit (fold unaries with "
                "different first stages cannot be averaged)",
                "calibration_folds",
            )
        self.first_stage_: TreeEnsemble | None = None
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
                min_samples_leaf=p["min_samples_leaf"],
                l2_regularization=p["l2_regularization"],
                max_bins=p["max_bins"],
                max_features=p["max_features"],
                learning_rate=p["hgb_learning_rate"],
                early_stopping=p["early_stopping"],
                validation_fraction=0.1,
                n_iter_no_change=10,
                random_state=p["seed"],
            )
        return AdaBoostClassifier(
            DecisionTreeClassifier(
                max_depth=p["max_depth"] or None, max_features=p["max_features"]
            ),
            n_estimators=p["n_estimators"],
            learning_rate=p["learning_rate"],
            random_state=p["seed"],
        )

    def _first_design(self, features: FrameFeatures) -> np.ndarray:
        """The first stage's ``(R, D)`` input rows: the selected columns and their context."""
        return design_matrix(
            features,
            self.columns_,
            self.context_columns_,
            self.params["context"],
            self.normal_columns_,
        )

    @property
    def input_rows(self) -> tuple[str, Callable[[FrameFeatures], np.ndarray]]:
        """``(name, rows)``: the :func:`~rlseg_core.regions.context.design_key` of the first
        stage's input rows and the function giving a frame's; categories with the same columns
        and context read the same rows, which training computes once for all of them."""
        key = design_key(
            self.columns_, self.context_columns_, self.params["context"], self.normal_columns_
        )
        return key, self._first_design

    def design(self, features: FrameFeatures) -> np.ndarray:
        """The unary's ``(R, D)`` input rows of a frame: the selected columns, their context and,
        with auto-context, the first stage's verdicts."""
        rows = self._first_design(features)
        if self.first_stage_ is None:
            return rows
        return _with_auto_context(features, rows, self.first_stage_.decision_function(rows))

    @property
    def n_first_inputs(self) -> int:
        """Width of the first stage's input rows."""
        return int(
            self.columns_.sum()
            + context_width(self.params["context"], int(self.context_columns_.sum()))
        )

    @property
    def n_inputs(self) -> int:
        """Width of :meth:`design`."""
        auto = AUTO_CONTEXT_COLUMNS if self.params["auto_context_folds"] else 0
        return self.n_first_inputs + auto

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
        gate: bool = True,
        mirror: FrameFeatures | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(mask, prob)``: region mask and unary probabilities (averaged with the frame's
        ``mirror``, see :meth:`unary`).

        The mask is the CRF's MAP labelling (``prob > 0.5`` without it) without the connected
        components whose presence ``P(B | CC)`` is below the learned ``presence_threshold_``
        (with ``gate``).
        """
        return self._segment(features, self.unary(features, mirror), use_crf, gate)

    def _segment(
        self, features: FrameFeatures, prob: np.ndarray, use_crf: bool = True, gate: bool = True
    ) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`segment` given the unary probabilities ``prob``."""
        if not use_crf:
            return prob > 0.5, prob
        weights = self.crf_weights_
        mask = crf.solve(prob, self._graph(features, weights, weights.normal > 0), weights)
        if gate and self.presence_threshold_ > 0:
            comp = components(features, mask)
            if comp.max() >= 0:
                mask = _gated(
                    mask,
                    comp,
                    self._component_presence(features, comp, prob),
                    self.presence_threshold_,
                )
        return mask, prob

    def _graph(
        self, features: FrameFeatures, weights: crf.CRFWeights, with_normals: bool
    ) -> crf.RegionGraph:
        """The CRF's region graph of a frame, with the normal affinities if ``with_normals`` (and
        the features hold normals)."""
        use = with_normals and len(self.normal_columns_) == 3
        return crf.RegionGraph.from_features(
            features, weights, features.X[:, self.normal_columns_] if use else None
        )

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
        """Whether every classifier :meth:`fit` boosts on ``frames`` gets a positive example
        (a region more than ``positive_fraction`` of the category's class): the fitting frames
        of each calibration part, each auto-context first-stage part of them and, with
        ``refit``, of all frames."""
        p, cid = self.params, self.category.class_id
        plan = self._calibration_parts(frames, np.random.default_rng([p["seed"], cid]))
        fitting = [rest for _, rest in plan] + ([list(frames)] if p["refit"] else [])
        parts = fitting + [rest for f in fitting for _, rest in self._first_stage_parts(f)]
        return all(
            any(positive_regions(f, cid, p["positive_fraction"]).any() for f in part)
            for part in parts
        )

    def _calibration_parts(self, frames, rng) -> list[tuple[list, list]]:
        """``[(calibration frames, fitting frames)]``: the seeded ``holdout`` fraction and the
        rest or, with ``calibration_folds``, each seeded fold and the other folds."""
        order = rng.permutation(len(frames))
        folds = self.params["calibration_folds"]
        if not folds:
            n_hold = int(round(self.params["holdout"] * len(frames)))
            return [([frames[i] for i in order[:n_hold]], [frames[i] for i in order[n_hold:]])]
        return [
            (
                [frames[i] for i in order[k::folds]],
                [frames[i] for j, i in enumerate(order) if j % folds != k],
            )
            for k in range(folds)
        ]

    def _first_stage_parts(self, fit_frames) -> list[tuple[list, list]]:
        """``[(held, rest)]`` of the auto-context folds (none without auto-context)."""
        folds = self.params["auto_context_folds"]
        return [
            (fit_frames[k::folds], [f for i, f in enumerate(fit_frames) if i % folds != k])
            for k in range(folds)
        ]

    def fit(self, frames: Sequence[FrameFeatures], cooc: np.ndarray) -> BoostedCRFSegmenter:
        """Train unary, sigmoid, CRF weights and presence classifier on training-frame features.

        Each calibration part's unary is boosted on its fitting frames and gives the decision
        values of its calibration frames; the sigmoid, CRF weights, presence classifier and
        gate then learn from those values.
        """
        if not frames:
            raise RlsegError(f"category '{self.category.name}': no training frames")
        p, cid = self.params, self.category.class_id
        rng = np.random.default_rng([p["seed"], cid])
        example_args = dict(
            positive_fraction=p["positive_fraction"],
            negative_ratio=p["negative_ratio"],
            min_negatives=p["min_negatives"],
            mining=p["mining"],
            max_positives=p["max_positives"],
            negative_frames=p["negative_frames"],
            design=self.design,
            dtype=np.float64 if p["classifier"] == "hgb" else np.float32,
        )
        calibration, decisions, unaries, targets = [], [], [], []
        for held, rest in self._calibration_parts(frames, rng):
            targets.append(self._fit_unary(rest, cooc, rng, example_args))
            unaries.append(self.unary_)
            calibration += held
            decisions += [self._decision(self.design(f)) for f in held]
        y = np.concatenate(targets)
        self.metrics_ = {
            "positives": int(y.sum()),
            "negatives": int((1 - y).sum()),
            "fit_frames": len(frames) - len(calibration) if len(unaries) == 1 else len(frames),
            "holdout_frames": len(calibration),
        }
        self._calibrate(calibration, decisions, cooc, rng, example_args)
        if p["refit"]:
            y = self._fit_unary(list(frames), cooc, rng, example_args)
            self.metrics_.update(
                positives=int(y.sum()), negatives=int((1 - y).sum()), fit_frames=len(frames)
            )
        elif len(unaries) > 1:
            self.unary_ = TreeEnsemble.mean(unaries)
        return self

    def _calibrate(self, frames, decisions, cooc, rng, example_args) -> None:
        """Learn sigmoid, CRF weights, presence classifier and gate from the calibration
        ``frames`` and their unary ``decisions`` (one array of region values per frame)."""
        cid = self.category.class_id
        by_frame = {id(f): d for f, d in zip(frames, decisions, strict=True)}
        self._fit_sigmoid(
            [f for f in frames if f.label_hist[:, cid].sum() > 0],
            lambda f: by_frame[id(f)][:, None],
            cooc,
            rng,
            example_args,
        )
        probs = [self._probability(d) for d in decisions]
        self.crf_weights_, crf_metrics = self._fit_crf(frames, probs)
        self.posterior_ = self._fit_posterior(frames, probs)
        self.presence_threshold_ = 0.0
        self.presence_ = self._fit_presence(frames, probs)
        self.metrics_.update(crf_metrics)
        self.presence_threshold_ = self._fit_gate(frames, probs)

    def _fit_unary(self, fit_frames, cooc, rng, example_args) -> np.ndarray:
        """Fit the unary (both stages with auto-context); returns the final stage's targets."""
        parts = self._first_stage_parts(fit_frames)
        self.first_stage_ = None
        if parts:
            out_of_fold, stages = {}, []
            for held, rest in parts:
                stages.append(self._boost(rest, cooc, rng, example_args, self._first_design)[0])
                for f in held:
                    out_of_fold[id(f)] = stages[-1].decision_function(self._first_design(f))

            def design(f):
                return _with_auto_context(f, self._first_design(f), out_of_fold[id(f)])
        else:
            design = self._first_design
        self.unary_, y = self._boost(fit_frames, cooc, rng, example_args, design)
        if parts:
            self.first_stage_ = TreeEnsemble.mean(stages)
        return y

    def _boost(self, frames, cooc, rng, example_args, design) -> tuple[TreeEnsemble, np.ndarray]:
        """A boosted classifier (as a :class:`TreeEnsemble`) on ``frames``' region examples, and
        the examples' targets; with ``hard_negatives``, boosted again with the first one's
        highest-scoring unchosen negatives added."""
        args = {**example_args, "design": design}
        pairs = self._example_pairs(frames, cooc, rng, args)
        X, y, weight = self._example_rows(frames, pairs, args)
        release_pages(frames)  # the rows are copied; boosting needs only them
        if len(np.unique(y)) < 2:
            raise RlsegError(
                f"category '{self.category.name}': training examples have a single class"
            )
        unary = self._fit_classifier(X, y, weight)
        n_hard = int(round(self.params["hard_negatives"] * len(pairs.negatives)))
        if n_hard:
            del X
            pairs = pairs.with_hardest(frames, lambda f: unary.decision_function(design(f)), n_hard)
            X, y, weight = self._example_rows(frames, pairs, args)
            release_pages(frames)
            unary = self._fit_classifier(X, y, weight)
        return unary, y

    def _fit_classifier(self, X, y, weight) -> TreeEnsemble:
        """The unary classifier boosted on examples ``X, y`` with example weights (None:
        equal) and the ``class_weight`` rule."""
        if self.params["class_weight"] == "balanced":
            balance = len(y) / (2.0 * np.bincount(y, minlength=2))
            weight = balance[y] * (1.0 if weight is None else weight)
        return TreeEnsemble.from_estimator(self._new_classifier().fit(X, y, sample_weight=weight))

    def _example_pairs(self, frames, cooc, rng, example_args) -> ExamplePairs:
        """The category's example regions in ``frames`` (``example_args``' selection)."""
        selection = {k: v for k, v in example_args.items() if k not in ("design", "dtype")}
        return example_pairs(frames, self.category.class_id, cooc, rng, **selection)

    def _example_rows(self, frames, pairs: ExamplePairs, example_args):
        """``(X, y, weight)``: the rows of ``pairs`` (``example_args``' design and dtype) and
        their weights (None: equal)."""
        design, dtype = example_args.get("design"), example_args.get("dtype", np.float32)
        if self.params["example_weight"] == "none":
            return (*pairs.examples(frames, design, dtype), None)
        X, y, pixels = pairs.examples(frames, design, dtype, with_pixels=True)
        return X, y, pixels / pixels.mean()

    def _examples(self, frames, cooc, rng, example_args):
        """``(X, y, weight)``: region examples and their weights (None: equal)."""
        return self._example_rows(
            frames, self._example_pairs(frames, cooc, rng, example_args), example_args
        )

    def _fit_gate(self, hold: Sequence[FrameFeatures], probs: Sequence[np.ndarray]) -> float:
        """The presence threshold of ``gate_grid`` with the best held-out pooled Jaccard (lowest on
        ties), given the held-out frames' unary ``probs``."""
        cid, grid = self.category.class_id, self.params["gate_grid"]
        if not hold or len(grid) <= 1:
            return float(grid[0]) if grid else 0.0
        cut = [self._segment(f, prob, gate=False) for f, prob in zip(hold, probs, strict=True)]
        comps = [components(f, m) for f, (m, _) in zip(hold, cut, strict=True)]
        presence = [
            self._component_presence(f, c, p) if c.max() >= 0 else np.zeros(0)
            for f, c, (_, p) in zip(hold, comps, cut, strict=True)
        ]
        scores = []
        for t in grid:
            masks = [
                _gated(m, c, per, t) if c.max() >= 0 else m
                for (m, _), c, per in zip(cut, comps, presence, strict=True)
            ]
            scores.append(pooled_jaccard(hold, masks, cid))
        best = int(np.argmax(scores))
        self.metrics_["holdout_jaccard_gated"] = scores[best]
        return float(grid[best])

    def _fit_sigmoid(self, hold_frames, decision_column, cooc, rng, example_args) -> None:
        """Platt scaling of the decision value on held-out examples (a fixed slope if too few);
        ``decision_column(frame)`` gives a frame's ``(R, 1)`` decision values."""
        self.sigmoid_ = (2.0, 0.0)
        try:
            X, y, weight = self._examples(
                hold_frames,
                cooc,
                rng,
                {**example_args, "design": decision_column, "dtype": np.float64},
            )
        except RlsegError:
            return
        if len(np.unique(y)) == 2 and len(y) >= 10:
            from sklearn.linear_model import LogisticRegression

            lr = LogisticRegression(C=10.0).fit(X, y, sample_weight=weight)
            self.sigmoid_ = (float(lr.coef_[0, 0]), float(lr.intercept_[0]))

    def _fit_crf(
        self, hold: Sequence[FrameFeatures], probs: Sequence[np.ndarray]
    ) -> tuple[crf.CRFWeights, dict]:
        """Coordinate search of bias, colour and spatial weights, normal weight, (with more than
        one candidate scale) distance scales and the weights again, bias for the best held-out
        pooled Jaccard, given the held-out frames' unary ``probs``."""
        p, cid = self.params, self.category.class_id
        base = crf.CRFWeights(
            colour_scale=p["colour_scale_grid"][0], spatial_scale=p["spatial_scale_grid"][0]
        )
        if not hold:
            return base, {}
        graphs = {}

        def score(w: crf.CRFWeights) -> float:
            scales = (w.colour_scale, w.spatial_scale)
            if scales not in graphs:
                graphs[scales] = [self._graph(f, w, any(p["normal_grid"])) for f in hold]
            return pooled_jaccard(
                hold, [crf.solve(q, g, w) for q, g in zip(probs, graphs[scales], strict=True)], cid
            )

        def best_of(candidates):
            scored = [(score(w), -i, w) for i, w in enumerate(candidates)]
            return max(scored, key=lambda t: (t[0], t[1]))[::2]

        def pairwise(best):
            pairs = itertools.product(p["crf_grid"], repeat=2)
            return best_of([replace(best, colour=wc, spatial=ws) for wc, ws in pairs])

        unary_j = pooled_jaccard(hold, [q > 0.5 for q in probs], cid)
        best_j, best = best_of([replace(base, bias=b) for b in p["bias_grid"]])
        best_j, best = pairwise(best)
        best_j, best = best_of([replace(best, normal=wn) for wn in p["normal_grid"]])
        scales = list(itertools.product(p["colour_scale_grid"], p["spatial_scale_grid"]))
        if len(scales) > 1:
            best_j, best = best_of(
                [replace(best, colour_scale=sc, spatial_scale=ss) for sc, ss in scales]
            )
            best_j, best = pairwise(best)
        best_j, best = best_of([replace(best, bias=b) for b in p["bias_grid"]])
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
        return (float(lr.coef_[0, 0]), float(lr.intercept_[0]))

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
        if self.first_stage_ is not None:
            ensembles["first_stage"] = self.first_stage_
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
            "presence_threshold": self.presence_threshold_,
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
        model.presence_threshold_ = unit_number(manifest, "presence_threshold", where)
        parts = load_ensembles(folder, manifest)
        expected = {"unary"} | ({"first_stage"} if params.get("auto_context_folds") else set())
        if set(parts) - {"presence"} != expected:
            raise ModelError(
                f"{where}: model parts {sorted(parts)}; expected {sorted(expected)} and "
                "optionally 'presence'"
            )
        widths = {"unary": model.n_inputs, "first_stage": model.n_first_inputs}
        for part in sorted(expected):
            if parts[part].n_features != widths[part]:
                raise ModelError(
                    f"{where}: {part} ensemble takes {parts[part].n_features} features, the "
                    f"feature config gives {widths[part]}"
                )
        if "presence" in parts and parts["presence"].n_features != len(feature_names) + 4:
            raise ModelError(
                f"{where}: presence ensemble takes {parts['presence'].n_features} features, "
                f"expected {len(feature_names) + 4}"
            )
        model.unary_, model.presence_ = parts["unary"], parts.get("presence")
        model.first_stage_ = parts.get("first_stage")
        metrics = manifest.get("metrics", {})
        model.metrics_ = metrics if isinstance(metrics, dict) else {}
        return model


def _sigmoid(z: np.ndarray) -> np.ndarray:
    """``1 / (1 + exp(-z))``."""
    with np.errstate(over="ignore"):  # exp overflows to inf for a certain 0
        return 1.0 / (1.0 + np.exp(-z))


def _with_auto_context(
    features: FrameFeatures, rows: np.ndarray, decision: np.ndarray
) -> np.ndarray:
    """``rows`` followed by the :func:`~rlseg_core.regions.context.auto_context` of a first-stage
    ``decision``."""
    return np.concatenate([rows, auto_context(features, decision)], axis=1)


def _gated(
    mask: np.ndarray, comp: np.ndarray, presence: np.ndarray, threshold: float
) -> np.ndarray:
    """``mask`` without the components (ids ``comp``, -1 outside) whose presence is below
    ``threshold``."""
    return mask & (presence >= threshold)[np.maximum(comp, 0)]
