"""Building a model pack from a dataset: every trainable category trained on the train split,
and a policy per scene learned on the same frames (see :mod:`rlseg_core.segmenter.pack`).

Train frames carry no scene type in NYUv2, so each scene's policy is learned on every train
frame with that scene's objects as its actions, each frame as models trained on the other
folds of the train frames see it (:mod:`~rlseg_core.training.cross_fit`, the choice of
validation on the train frames); the test frames are never read.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from rlseg_core.combine.policy import make_policy, save_policy
from rlseg_core.combine.scenario import scenario_for
from rlseg_core.io.atomic import write_json
from rlseg_core.io.dataset import shown_path
from rlseg_core.pipeline.run import feature_cache
from rlseg_core.segmenter.examples import presence_matrix
from rlseg_core.segmenter.loading import training_fingerprint
from rlseg_core.segmenter.model_store import check_models_destination
from rlseg_core.segmenter.pack import PACK_FILE, PACK_FORMAT, POLICY_FOLDER
from rlseg_core.training.categories import train_categories, trainable_categories
from rlseg_core.training.cross_fit import (
    CROSS_FIT_FOLDS,
    cross_fitted_observations,
    kfold_frames,
    observing_all,
)
from rlseg_core.version import __version__

log = logging.getLogger(__name__)


def build_pack(
    registry,
    dataset,
    out: str | Path,
    *,
    cache_dir=None,
    fold_models_dir=None,
    policy: str = "lspi",
    folds: int = CROSS_FIT_FOLDS,
    jobs: int = 1,
) -> dict:
    """Train every category and a policy per scene on ``dataset``'s train split into ``out``.

    The policies learn from cross-fitted observations, whose ``folds`` models go to
    ``fold_models_dir`` (default ``OUT/.fold-models``, not part of the pack). Up-to-date
    category folders already there are kept. A scene none of whose train frames every fold
    could observe gets no policy (its runs take the ``fixed`` order), and a policy file an
    earlier build left for such a scene is removed. Returns the pack manifest, which is
    written last (``pack.json``), so a pack without one is incomplete.
    """
    out = Path(out)
    check_models_destination(out)
    cache = feature_cache(registry, cache_dir or out / ".cache")
    frames = cache.load_all(dataset.subset("train"), jobs=jobs)
    names, untrainable = trainable_categories(
        registry, frames, list(registry.categories), cache.extractor.feature_names
    )
    rows = train_categories(registry, cache, frames, names, out, jobs=jobs, reuse=True)
    observations = cross_fitted_observations(
        registry,
        cache,
        kfold_frames(frames, folds, registry.config.defaults["seed"]),
        names,
        fold_models_dir or out / ".fold-models",
        jobs=jobs,
    )
    policies = {}
    for scene in registry.config.scenes:
        scenario = scenario_for(registry, [n for n in registry.choose(scene=scene) if n in names])
        learn_from = observing_all(observations, scenario.names)
        if not learn_from:
            log.warning("no policy for %s: no train frame observed all of its categories", scene)
            continue
        learned = make_policy(registry, policy, scenario).fit(learn_from)
        save_policy(out / POLICY_FOLDER / f"{scene}.json", learned, scene=scene)
        policies[scene] = f"{POLICY_FOLDER}/{scene}.json"
        log.info("policy for %s: %s", scene, scenario.actions)
    for stale in sorted((out / POLICY_FOLDER).glob("*.json")):
        if f"{POLICY_FOLDER}/{stale.name}" not in policies.values():
            stale.unlink()  # a scene left out of this build must not keep an older policy
    present = presence_matrix(frames, len(registry.class_names)).sum(axis=0)
    metrics = {r["category"]: r for r in rows}
    manifest = {
        "format": PACK_FORMAT,
        "rlseg": __version__,
        "data": _data_name(dataset.source),
        "data_fingerprint": training_fingerprint(frames),
        "train_frames": len(frames),
        "train_frame_keys": sorted(f.content_key for f in frames),
        "feature_hash": cache.extractor.feature_hash,
        "feature_config": cache.extractor.config,
        "categories": {
            n: {
                "class_id": registry.category(n).class_id,
                "frames_with_class": int(present[registry.category(n).class_id]),
                **_scores(metrics.get(n, {})),
            }
            for n in names
        },
        "untrainable": untrainable,
        "policies": policies,
        "policy_frames": "cross-fitted",
        "cross_fit_folds": folds,
    }
    write_json(out / PACK_FILE, manifest)
    return manifest


def _data_name(source: str) -> str:
    """How the pack names its data: as a report shows it, without a machine's absolute path."""
    shown = shown_path(source)
    return Path(shown).name if Path(shown).is_absolute() else shown


def _scores(row: dict) -> dict:
    """The held-out Jaccards (percent) of a training row."""
    return {
        k: float(np.round(100 * row[k], 2))
        for k in ("holdout_jaccard_unary", "holdout_jaccard_crf")
        if k in row
    }
