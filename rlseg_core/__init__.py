"""rlseg: semantic segmentation of indoor RGB-D images by independent binary segmenters
combined sequentially by a (learned) policy.

The framework lives in :mod:`rlseg_core`; the built-in plugins (datasets, superpixelizers,
feature blocks, category segmenters, combination policies) live in :mod:`rlseg_plugins` and
are registered through the ``rlseg`` entry-point group like any third-party plugin.
"""

__version__ = "0.1.0"
