"""Segmenters of a registry's categories: made fresh, loaded from a models folder, run on
frames."""

from __future__ import annotations

import hashlib
import inspect
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from rlseg_core.config.registry import Registry
from rlseg_core.errors import MissingModelError, ParameterError
from rlseg_core.regions.features import FrameFeatures, with_mirrors
from rlseg_core.segmenter.model_store import (
    category_folder,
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
