"""rlseg: semantic segmentation of indoor RGB-D images by independent binary segmenters
combined sequentially by a (learned) policy.

The framework lives in :mod:`rlseg_core`, in subpackages that follow the data flow:
:mod:`~rlseg_core.io` (frames, datasets, caches, model folders), :mod:`~rlseg_core.geometry`,
:mod:`~rlseg_core.regions` (superpixels and features), :mod:`~rlseg_core.segmenter` (one binary
segmenter per category), :mod:`~rlseg_core.combine` (policies that lay the masks),
:mod:`~rlseg_core.pipeline` (the one place a run is assembled), :mod:`~rlseg_core.experiments`
and :mod:`~rlseg_core.cli`; :mod:`~rlseg_core.plugin` and :mod:`~rlseg_core.config` tie them
together. The built-in plugins (datasets, superpixelizers, feature blocks, category
segmenters, policies) live in :mod:`rlseg_plugins` and are registered in code; the ``rlseg``
entry-point group is for third-party plugins.
"""

from rlseg_core.combine.policy import Policy
from rlseg_core.config.registry import Category, Registry
from rlseg_core.errors import (
    CacheError,
    DatasetError,
    FrameError,
    MissingFileError,
    ModelError,
    ParameterError,
    PluginError,
    RegistryError,
    RlsegError,
    UnknownNameError,
    UnknownPluginError,
)
from rlseg_core.io.frame import Intrinsics, RGBDFrame
from rlseg_core.pipeline import (
    RunOptions,
    Scores,
    Segmentation,
    Segmenter,
    evaluate,
    prepare_run,
    segment_dataset,
)
from rlseg_core.plugin.spec import hookimpl
from rlseg_core.version import __version__

__all__ = [
    "CacheError",
    "Category",
    "DatasetError",
    "FrameError",
    "Intrinsics",
    "MissingFileError",
    "ModelError",
    "ParameterError",
    "PluginError",
    "Policy",
    "RGBDFrame",
    "Registry",
    "RegistryError",
    "RlsegError",
    "RunOptions",
    "Scores",
    "Segmentation",
    "Segmenter",
    "UnknownNameError",
    "UnknownPluginError",
    "__version__",
    "evaluate",
    "hookimpl",
    "prepare_run",
    "segment_dataset",
]
