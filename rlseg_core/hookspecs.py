"""The hooks through which plugins extend rlseg.

Every hook receives a ``register`` callback; a plugin calls it once per thing it provides.
A plugin module implements any subset of these functions, decorated with :data:`hookimpl`,
and is found through the ``rlseg`` entry-point group (or passed to
:class:`rlseg_core.plugins.PluginHost` directly)::

    from rlseg_core.hookspecs import hookimpl
    from rlseg_core.registry import Category

    @hookimpl
    def rlseg_register_categories(register, config):
        register(Category(name="whiteboard", class_id=30, segmenter="boosted_crf"))
"""

import pluggy

PROJECT = "rlseg"

hookspec = pluggy.HookspecMarker(PROJECT)
hookimpl = pluggy.HookimplMarker(PROJECT)


@hookspec
def rlseg_register_datasets(register):
    """Register dataset readers: ``register(name, cls)``.

    ``cls`` subclasses :class:`rlseg_core.dataset.Dataset` and implements ``can_open(path)``.
    """


@hookspec
def rlseg_register_superpixelizers(register):
    """Register superpixelizers: ``register(name, cls)``.

    ``cls(**params)`` has ``segment(frame, geometry) -> Superpixels`` and a ``config`` dict.
    """


@hookspec
def rlseg_register_feature_blocks(register):
    """Register per-region feature blocks: ``register(name, cls)``.

    ``cls(**params)`` has ``names`` (feature names) and ``compute(context) -> (R, D) array``.
    """


@hookspec
def rlseg_register_segmenters(register):
    """Register binary segmenter kinds: ``register(name, cls)``.

    ``cls`` implements :class:`rlseg_core.segmenter.BinarySegmenter`.
    """


@hookspec
def rlseg_register_categories(register, config):
    """Register categories: ``register(Category(...))``.

    ``config`` is the loaded :class:`rlseg_core.registry.RegistryConfig`, so a plugin can
    register the categories it lists as well as its own.
    """


@hookspec
def rlseg_register_combiners(register):
    """Register combination policies: ``register(name, cls)``.

    ``cls`` implements :class:`rlseg_core.policy.Policy`.
    """
