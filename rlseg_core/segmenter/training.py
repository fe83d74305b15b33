"""Training, loading and evaluating category segmenters, one model folder per category."""

from __future__ import annotations

import hashlib
import inspect
import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.config.registry import Registry
from rlseg_core.errors import MissingModelError, ModelError, ParameterError, RlsegError
from rlseg_core.io.shared_path import check_reachable
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.parallel import parallel_map
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.regions.features import FrameFeatures, with_mirrors
from rlseg_core.regions.frame_store import FrameStore
from rlseg_core.segmenter.examples import cooccurrence, presence_matrix
from rlseg_core.segmenter.label_space import record_label_space, registry_with_label_space
from rlseg_core.segmenter.model_store import (
    category_folder,
    check_models_destination,
    read_manifest,
)
from rlseg_core.segmenter.pack import read_pack


def training_fingerprint(frames: Sequence[FrameFeatures]) -> str:
    """Hash of the training frames' contents and feature config: what a model was trained on."""
    return keys_fingerprint(
        [f.content_key for f in frames], frames[0].config_hash if frames else ""
    )


def keys_fingerprint(content_keys: Sequence[str], config_hash: str) -> str:
    """:func:`training_fingerprint` of the frames with these content keys and feature config."""
    text = ",".join(sorted(content_keys)) + "|" + config_hash
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def make_segmenter(registry: Registry, name: str, feature_names: Sequence[str]):
    """A fresh segmenter instance for category ``name``: its registered kind, with the registry's
    ``defaults.segmenter_params`` overridden by the category's own ``params``."""
    category = registry.category(name)
    cls = registry.host.get("segmenters", category.segmenter)
    params = {
        "seed": registry.config.defaults["seed"],
        **registry.config.defaults["segmenter_params"],
        **category.params,
    }
    try:
        return cls(category, feature_names, **params)
    except ParameterError as exc:
        own = exc.parameter in category.params
        prefix = ("categories", name, "params") if own else ("defaults", "segmenter_params")
        raise registry.config.locate(exc, *prefix) from None
    except TypeError as exc:
        raise ParameterError(
            f"category '{name}': segmenter '{category.segmenter}' refused its parameters "
            f"(defaults.segmenter_params with the category's params): {exc}"
        ) from None


class _TrainOne:
    """Picklable job: fit one (unfitted) segmenter with at most ``threads`` native threads
    (BLAS, OpenMP) and write its folder; with ``stages``, a progress bar names each stage of
    a segmenter whose ``fit`` takes a ``progress`` callback."""

    def __init__(self, models_dir, frames, cooc, feature_hash, threads: int, stages: bool):
        self.models_dir, self.frames, self.cooc = Path(models_dir), frames, cooc
        self.feature_hash, self.threads, self.stages = feature_hash, threads, stages

    def __call__(self, model) -> dict:
        from threadpoolctl import threadpool_limits
        from tqdm.auto import tqdm

        check_reachable(self.models_dir, "models folder", writable=True)
        staged = self.stages and "progress" in inspect.signature(model.fit).parameters
        with (
            threadpool_limits(limits=self.threads),
            tqdm(desc=model.category.name, unit="stage", disable=not staged, leave=False) as bar,
        ):

            def report(stage: str) -> None:
                bar.set_postfix_str(stage)
                bar.update()

            model.fit(self.frames, self.cooc, **({"progress": report} if staged else {}))
        model.save(
            category_folder(self.models_dir, model.category.name),
            self.feature_hash,
            training_fingerprint(self.frames),
        )
        return {"category": model.category.name, **model.metrics_}


def is_current(folder: Path, model, feature_hash: str, fingerprint: str) -> bool:
    """Whether ``folder`` already holds this model trained on the same frames and features."""
    try:
        manifest = read_manifest(folder)
    except ModelError:
        return False
    return (
        manifest.get("segmenter") == model.name
        and _same_params(model, manifest.get("params"))
        and manifest.get("feature_hash") == feature_hash
        and manifest.get("training_fingerprint") == fingerprint
        and manifest.get("class_id") == model.category.class_id
    )


def _same_params(model, stored) -> bool:
    """Whether a model file's ``stored`` parameters are ``model``'s (a parameter the segmenter
    gained after the file was written counts at its default)."""
    if not isinstance(stored, dict):
        return False
    try:
        return type(model)(model.category, model.feature_names, **stored).params == model.params
    except (RlsegError, TypeError, ValueError):
        return False


def train_categories(
    registry: Registry,
    cache: FeatureCache,
    train_frames: Sequence[FrameFeatures],
    names: Sequence[str],
    models_dir: str | Path,
    *,
    jobs: int = 1,
    progress: bool = True,
    reuse: bool = False,
    read_only: bool = False,
    threads: int | None = None,
) -> list[dict]:
    """Train each category in ``names`` on ``train_frames`` and store it under
    ``models_dir/<name>``.

    Categories are independent jobs (joblib, so ``parallel_config`` can send them to a Dask
    cluster), each with at most ``threads`` native threads (default: the cores shared out
    among the jobs, :func:`training_threads`), so that boosting never oversubscribes them;
    with one job, a progress bar follows the stages of each category's training. Folders of
    categories not named are never touched. With ``reuse``, a category
    whose folder already holds the same model trained on the same frames and features is
    skipped. With ``read_only`` (and ``reuse``), nothing is written: a category that would be
    trained is an error.
    """
    if not train_frames:
        raise RlsegError("no training frames: the dataset selection is empty")
    unlabelled = [f.frame_id for f in train_frames if f.label_hist is None]
    if unlabelled:
        shown = ", ".join(unlabelled[:5]) + (", ..." if len(unlabelled) > 5 else "")
        raise RlsegError(
            f"{len(unlabelled)} of the {len(train_frames)} training frames have no labels "
            f"({shown}); every training frame needs a label map"
        )
    if Path(models_dir).is_dir():  # a label space recorded there must agree with the registry's
        registry_with_label_space(registry, models_dir)
    models = [make_segmenter(registry, name, cache.extractor.feature_names) for name in names]
    fingerprint = training_fingerprint(train_frames)
    if reuse:
        skipped = [
            m
            for m in models
            if is_current(
                category_folder(models_dir, m.category.name),
                m,
                cache.extractor.feature_hash,
                fingerprint,
            )
        ]
        models = [m for m in models if m not in skipped]
    else:
        skipped = []
    if read_only and models:
        raise ModelError(
            f"{models_dir}: would retrain {', '.join(m.category.name for m in models)} (the "
            "stored models differ from the registry's segmenter parameters, the features or the "
            "training frames), but this folder is not to be written; give a models folder of "
            "your own"
        )
    cooc = cooccurrence(train_frames, len(registry.class_names))
    check_models_destination(models_dir)
    Path(models_dir).mkdir(parents=True, exist_ok=True)
    # every job maps the same files instead of receiving a copy of the frames
    shared = shared_input_rows(models)
    with FrameStore.temporary(train_frames, cache.folder, shared, progress) as store:
        job = _TrainOne(
            models_dir,
            store,
            cooc,
            cache.extractor.feature_hash,
            threads or training_threads(jobs),
            progress and jobs == 1,
        )
        rows = parallel_map(job, models, jobs=jobs, desc="categories", progress=progress)
    if models:
        record_label_space(models_dir, registry, [m.category.name for m in models])
    return rows + [
        {
            "category": m.category.name,
            "reused": True,
            **read_manifest(Path(models_dir) / m.category.name).get("metrics", {}),
        }
        for m in skipped
    ]


def training_threads(jobs: int) -> int:
    """Native threads per category job when ``jobs`` run at once: the cores this process may
    use shared out among them (``benchmarks/train_one_category.py`` measures one thread against
    every core's), at most ``OMP_NUM_THREADS`` where that is set (on a machine shared with
    other work, threads that outnumber the free cores spin against each other), at least one."""
    from joblib import cpu_count

    threads = cpu_count() // max(1, jobs)
    cap = os.environ.get("OMP_NUM_THREADS", "")
    if cap.isdigit() and int(cap) > 0:
        threads = min(threads, int(cap))
    return max(1, threads)


def shared_input_rows(models: Sequence) -> dict:
    """``{name: rows}`` of the input rows (a segmenter's optional ``input_rows``, see
    :class:`~rlseg_core.plugin.protocols.CategorySegmenter`) that at least two of ``models``
    read."""
    named = [m.input_rows for m in models if hasattr(m, "input_rows")]
    readers = Counter(name for name, _ in named)
    return {name: rows for name, rows in named if readers[name] > 1}


def trainable_categories(
    registry: Registry,
    frames: Sequence[FrameFeatures],
    names: Sequence[str],
    feature_names: Sequence[str],
) -> tuple[list[str], list[str]]:
    """``names`` split into those that ``frames`` can train and those they cannot.

    A category is untrainable when its class is never labelled in ``frames`` or, for a segmenter
    with a ``can_fit(frames)`` method, when that says no (the built-in one needs a region mostly
    of the class).
    """
    present = presence_matrix(frames, len(registry.class_names)).any(axis=0)
    trainable = []
    for n in names:
        if not present[registry.category(n).class_id]:
            continue
        can_fit = getattr(make_segmenter(registry, n, feature_names), "can_fit", None)
        if can_fit is None or can_fit(frames):
            trainable.append(n)
    return trainable, [n for n in names if n not in trainable]


def load_segmenter(registry: Registry, models_dir: str | Path, name: str, extractor):
    """Load the trained model of category ``name``; a missing folder is a clear error."""
    category = registry.category(name)
    folder = category_folder(models_dir, name)
    if not folder.is_dir():
        pack = read_pack(models_dir)
        if pack is not None and name in pack.untrainable:
            raise MissingModelError(
                f"{folder}: the pack has no model of category '{name}': its training frames "
                "have no labelled pixel of the class; leave it out of the labels"
            )
        raise MissingModelError(
            f"{folder}: category '{name}' has no trained model (run `rlseg train ... --labels "
            f"{name}`)"
        )
    cls = registry.host.get("segmenters", category.segmenter)
    return cls.load(folder, category, extractor.feature_names, extractor.feature_hash)


def trained_categories(models_dir: str | Path, required: bool = False) -> list[str]:
    """Names of the category folders under ``models_dir`` that hold a manifest (of any kind of
    file: reading one that is no regular file refuses it); with ``required``, a folder without
    any is a :class:`MissingModelError` saying what it lacks."""
    folder = Path(models_dir)
    if not folder.is_dir():
        raise MissingModelError(f"{folder}: models folder not found")
    names = sorted(
        p.name
        for p in folder.iterdir()
        if not p.name.startswith(".") and os.path.lexists(p / "manifest.json")
    )
    if required and not names:
        raise MissingModelError(
            f"{folder}: no category models (a models folder holds one folder per category, "
            "each with its manifest.json: `rlseg train --models DIR` writes them)"
        )
    return names


def load_models(
    registry: Registry, models_dir: str | Path, names: Sequence[str], extractor
) -> dict:
    """Trained segmenters of ``names`` (each refused if missing or of another feature config)."""
    return {n: load_segmenter(registry, models_dir, n, extractor) for n in names}


def segment_frame(
    name: str, model, features: FrameFeatures, mirror: FrameFeatures | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(mask, prob)`` of category ``name``'s ``model`` on a frame, flip-averaged with the
    frame's ``mirror`` if given (refused for a segmenter whose ``segment()`` takes no
    ``mirror=``)."""
    if mirror is None:
        return model.segment(features)
    if "mirror" not in inspect.signature(model.segment).parameters:
        raise ParameterError(
            f"category '{name}': its segmenter '{model.name}' cannot average a frame with "
            "its mirror (its segment() takes no mirror=); segment without flip averaging"
        )
    return model.segment(features, mirror=mirror)


def binary_masks(
    models: dict,
    frames: Sequence[FrameFeatures],
    mirrors: Sequence[FrameFeatures] | None = None,
) -> dict:
    """``{name: (unary_masks, crf_masks)}``: each category's region masks of ``frames``, the
    unary's (``p > 0.5``) and the CRF's; with ``mirrors`` (the features of each frame's
    left-right mirror, in the same order), of flip-averaged unaries."""
    paired = with_mirrors(frames, mirrors)
    out = {}
    for name, model in models.items():
        cut = [segment_frame(name, model, f, m) for f, m in paired]
        out[name] = ([prob > 0.5 for _, prob in cut], [mask for mask, _ in cut])
    return out


def evaluate_binary(
    models: dict,
    frames: Sequence[FrameFeatures],
    masks: dict | None = None,
    mirrors: Sequence[FrameFeatures] | None = None,
) -> list[dict]:
    """Pooled Jaccard of each category, unary only (``p > 0.5``) and with the CRF, on ``frames``
    (of ``masks`` from :func:`binary_masks` if given, else of the models' masks, flip-averaged
    with ``mirrors``)."""
    masks = binary_masks(models, frames, mirrors) if masks is None else masks
    rows = []
    for name, (unary, crf_masks) in masks.items():
        cid = models[name].category.class_id
        rows.append(
            {
                "category": name,
                "class_id": cid,
                "frames_with_class": int(sum(f.label_hist[:, cid].sum() > 0 for f in frames)),
                "jaccard_unary": pooled_jaccard(frames, unary, cid),
                "jaccard_crf": pooled_jaccard(frames, crf_masks, cid),
            }
        )
    return rows


def mean_row(rows: Sequence[dict]) -> dict:
    """Mean of the Jaccard columns over rows."""
    return {
        "category": "mean",
        "jaccard_unary": float(np.mean([r["jaccard_unary"] for r in rows])),
        "jaccard_crf": float(np.mean([r["jaccard_crf"] for r in rows])),
    }
