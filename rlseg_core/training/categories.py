"""Training category segmenters, one model folder per category, and scoring them as
binary segmenters."""

from __future__ import annotations

import inspect
import os
from collections import Counter
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.config.registry import Registry
from rlseg_core.errors import ModelError, RlsegError
from rlseg_core.io.shared_path import check_reachable
from rlseg_core.metrics import pooled_jaccard
from rlseg_core.parallel import parallel_map
from rlseg_core.regions.cache import FeatureCache
from rlseg_core.regions.features import FrameFeatures
from rlseg_core.regions.frame_store import FrameStore
from rlseg_core.segmenter.examples import cooccurrence, presence_matrix
from rlseg_core.segmenter.label_space import record_label_space, registry_with_label_space
from rlseg_core.segmenter.loading import binary_masks, make_segmenter, training_fingerprint
from rlseg_core.segmenter.model_store import (
    category_folder,
    check_models_destination,
    read_manifest,
)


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
