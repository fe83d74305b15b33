"""rlseg: semantic segmentation of indoor RGB-D images by independent binary segmenters
combined sequentially by a (learned) policy.

The framework lives in :mod:`rlseg_core`; the built-in plugins (datasets, superpixelizers,
feature blocks, category segmenters, combination policies) live in :mod:`rlseg_plugins` and
are registered through the ``rlseg`` entry-point group like any third-party plugin.
"""

__version__ = "0.1.0"

from .api import Segmentation, Segmenter  # noqa: E402 - the version above is read by the modules below
from .errors import DatasetError, FrameError, ModelError, PluginError, RegistryError, RlsegError  # noqa: E402
from .frame import Intrinsics, RGBDFrame  # noqa: E402
from .hookspecs import hookimpl  # noqa: E402
from .policy import Policy  # noqa: E402
from .registry import Category, Registry  # noqa: E402

__all__ = [
    "Category", "DatasetError", "FrameError", "Intrinsics", "ModelError", "PluginError", "Policy", "RGBDFrame",
    "Registry", "RegistryError", "RlsegError", "Segmentation", "Segmenter", "hookimpl", "__version__",
]
