"""Fields of a stored category model's manifest, each read and checked before use, so that a
malformed or foreign model folder is refused with a :class:`~rlseg_core.errors.ModelError`
naming its file and key."""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from rlseg_core.config.parameters import MAX_MAGNITUDE, is_finite_number
from rlseg_core.config.parameters import is_bounded_number as bounded
from rlseg_core.config.registry import Category
from rlseg_core.errors import ModelError
from rlseg_core.segmenter import crf


def check_identity(
    manifest: dict, where: Path, category: Category, segmenter: str, feature_hash: str
) -> None:
    """Refuse a model of another category, segmenter kind or feature configuration."""
    if manifest.get("category") != category.name or manifest.get("class_id") != category.class_id:
        raise ModelError(
            f"{where}: model of category '{manifest.get('category')}' (class "
            f"{manifest.get('class_id')}), expected '{category.name}' (class "
            f"{category.class_id})"
        )
    if manifest.get("segmenter") != segmenter:
        raise ModelError(
            f"{where}: model of segmenter '{manifest.get('segmenter')}', expected '{segmenter}'"
        )
    if manifest.get("feature_hash") != feature_hash:
        raise ModelError(
            f"{where}: trained on feature config {manifest.get('feature_hash')}, but the "
            f"current config is {feature_hash}; retrain or use the matching feature settings"
        )


def finite_numbers(manifest: dict, key: str, n: int, where: Path) -> tuple[float, ...]:
    """``manifest[key]`` as ``n`` finite floats of magnitude at most ``MAX_MAGNITUDE``."""
    value = manifest.get(key)
    if not isinstance(value, list) or len(value) != n or not all(bounded(v) for v in value):
        raise ModelError(
            f"{where}: key '{key}' must be a list of {n} numbers within +-{MAX_MAGNITUDE:g}, "
            f"got {value!r:.80}"
        )
    return tuple(float(v) for v in value)


def unit_number(manifest: dict, key: str, where: Path) -> float:
    """``manifest[key]`` as a float in [0, 1]."""
    value = manifest.get(key)
    if not is_finite_number(value) or not 0 <= value <= 1:
        raise ModelError(f"{where}: key '{key}' must be a number in [0, 1], got {value!r:.40}")
    return float(value)


#: Keys of earlier versions' CRF weights: the surface-normal term, removed (its weight must
#: be 0, the term off; its scale is then unused).
RETIRED_CRF_KEYS = ("normal", "normal_scale")


def crf_weights(manifest: dict, where: Path) -> crf.CRFWeights:
    """``manifest["crf_weights"]``: known keys, numbers within ``+-MAX_MAGNITUDE``,
    non-negative terms, scales of at least ``1 / MAX_MAGNITUDE``."""
    value = manifest.get("crf_weights")
    known = {f.name for f in fields(crf.CRFWeights)}
    if not isinstance(value, dict) or set(value) - known - set(RETIRED_CRF_KEYS):
        raise ModelError(
            f"{where}: key 'crf_weights' must be an object with keys among {sorted(known)}"
        )
    if not all(bounded(v) for v in value.values()):
        raise ModelError(f"{where}: key 'crf_weights' must hold numbers within +-{MAX_MAGNITUDE:g}")
    if value.get("normal", 0) != 0:
        raise ModelError(
            f"{where}: key 'crf_weights' gives the removed surface-normal term weight "
            f"{value['normal']}; only 0 (the term off) is accepted"
        )
    weights = crf.CRFWeights(**{k: float(v) for k, v in value.items() if k not in RETIRED_CRF_KEYS})
    if (
        min(weights.unary, weights.colour, weights.spatial) < 0
        or min(weights.colour_scale, weights.spatial_scale) < 1 / MAX_MAGNITUDE
    ):
        raise ModelError(
            f"{where}: key 'crf_weights' needs non-negative weights and scales of at least "
            f"{1 / MAX_MAGNITUDE:g}, got {value}"
        )
    return weights
