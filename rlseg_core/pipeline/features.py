"""The feature extractor a registry describes: its superpixelizer and feature blocks, built
from the installed plugins with the registry's parameters. The one place an extractor is made."""

from __future__ import annotations

from rlseg_core.errors import ParameterError, RlsegError
from rlseg_core.regions.features import FeatureExtractor
from rlseg_core.regions.superpixels import Superpixels


def make_extractor(
    registry,
    *,
    superpixelizer: str | None = None,
    superpixelizer_params: dict | None = None,
    blocks: list[str] | None = None,
    seed: int | None = None,
) -> FeatureExtractor:
    """The :class:`FeatureExtractor` a registry's defaults describe (each part overridable)."""
    defaults = registry.config.defaults
    sp_name = superpixelizer or defaults["superpixelizer"]
    params = (
        defaults["superpixelizer_params"]
        if superpixelizer_params is None
        else superpixelizer_params
    )
    sp = _configured(
        registry,
        f"superpixelizer '{sp_name}'",
        registry.host.get("superpixelizers", sp_name),
        params,
        ("defaults", "superpixelizer_params") if superpixelizer_params is None else None,
    )
    made = []
    for name in blocks or defaults["feature_blocks"]:
        given = defaults["feature_block_params"]
        block = _configured(
            registry,
            f"feature block '{name}'",
            registry.host.get("feature_blocks", name),
            given.get(name, {}),
            ("defaults", "feature_block_params", name) if name in given else None,
        )
        made.append((name, block))
    return FeatureExtractor(
        sp, made, len(registry.class_names), defaults["seed"] if seed is None else seed
    )


def frame_superpixels(registry, frame, *, superpixelizer: str | None = None) -> Superpixels:
    """``frame``'s superpixels as the registry's feature stage makes them (its superpixelizer,
    or the one named, with the frame's seed), for showing and labelling regions."""
    return make_extractor(registry, superpixelizer=superpixelizer).superpixels(frame)[1]


def _configured(registry, what: str, cls, params: dict, key: tuple | None):
    """``cls(**params)``. A refusal is a :class:`ParameterError` naming ``what`` and, where the
    registry file gave ``params`` (``key``: where), the key and line."""
    try:
        return cls(**params)
    except ParameterError as exc:
        error = exc
    except RlsegError:
        raise
    except (TypeError, ValueError) as exc:
        error = ParameterError(f"{what}: bad parameters {params}: {exc}")
    raise (error if key is None else registry.config.locate(error, *key)) from None
