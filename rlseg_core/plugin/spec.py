"""The hooks through which plugins extend rlseg.

Every hook receives a ``register`` callback; a plugin calls it once per thing it provides.
A plugin module implements any subset of these functions, decorated with :data:`hookimpl`,
and is found through the ``rlseg`` entry-point group (or passed to
:class:`rlseg_core.plugin.manager.PluginHost` directly)::

    from rlseg_core import Category, hookimpl

    @hookimpl
    def rlseg_register_categories(register, config):
        register(Category(name="whiteboard", class_id=30, segmenter="boosted_crf"))

Hooks are called through pluggy, so ``@hookimpl(tryfirst=True)``, ``trylast`` and
``wrapper=True`` work as pluggy documents: implementations run last-registered first unless
marked, and a wrapper runs around the others. What each registers must follow the matching
contract in :mod:`rlseg_core.plugin.protocols`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

import pluggy

if TYPE_CHECKING:
    from rlseg_core.config.registry import Category, RegistryConfig

PROJECT = "rlseg"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)

#: ``register(name, cls)``: what most hooks receive.
RegisterClass = Callable[[str, type], None]


@hookspec
def rlseg_register_datasets(register: RegisterClass) -> None:
    """Register dataset readers.

    Parameters
    ----------
    register : callable
        ``register(name, cls)`` with ``cls`` a :class:`~rlseg_core.plugin.protocols.DatasetReader`
        (subclass :class:`rlseg_core.io.dataset.Dataset`). A path is opened by the first reader,
        in hook call order, whose ``can_open(path)`` is true.
    """


@hookspec
def rlseg_register_superpixelizers(register: RegisterClass) -> None:
    """Register superpixelizers.

    Parameters
    ----------
    register : callable
        ``register(name, cls)`` with ``cls(**params)`` a
        :class:`~rlseg_core.plugin.protocols.Superpixelizer`: ``segment(frame, geometry, rng)``
        returns :class:`~rlseg_core.regions.superpixels.Superpixels`, ``config`` a dict.
    """


@hookspec
def rlseg_register_feature_blocks(register: RegisterClass) -> None:
    """Register per-region feature blocks.

    Parameters
    ----------
    register : callable
        ``register(name, cls)`` with ``cls()`` a
        :class:`~rlseg_core.plugin.protocols.FeatureBlock`: ``names`` (feature names),
        ``config`` and ``compute(context) -> (R, len(names)) array``.
    """


@hookspec
def rlseg_register_segmenters(register: RegisterClass) -> None:
    """Register binary segmenter kinds, which categories name in their ``segmenter`` field.

    Parameters
    ----------
    register : callable
        ``register(name, cls)``; ``cls`` follows
        :class:`~rlseg_core.plugin.protocols.CategorySegmenter`. Subclassing
        :class:`rlseg_core.segmenter.boosted_crf.BoostedCRFSegmenter` gives the paper's model
        with other defaults (as ``examples/geometric_surface`` does).
    """


@hookspec
def rlseg_register_categories(register: Callable[[Category], None], config: RegistryConfig) -> None:
    """Register categories.

    Parameters
    ----------
    register : callable
        ``register(Category(...))``, once per category.
    config : RegistryConfig
        The loaded registry, so a plugin can register the categories it lists as well as its own.
        Categories listed in ``registry.yaml`` keep its order; others follow in hook call order.
    """


@hookspec
def rlseg_register_policies(register: RegisterClass) -> None:
    """Register combination policies.

    Parameters
    ----------
    register : callable
        ``register(name, cls)`` with ``cls`` a
        :class:`~rlseg_core.plugin.protocols.CombinationPolicy` (subclass
        :class:`rlseg_core.combine.policy.Policy`).
    """
