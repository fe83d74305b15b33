"""The generic boosted-CRF segmenter kind, and every category listed in ``registry.yaml``."""

from rlseg_core.plugin.spec import hookimpl
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter


@hookimpl
def rlseg_register_segmenters(register):
    register(BoostedCRFSegmenter.name, BoostedCRFSegmenter)


@hookimpl
def rlseg_register_categories(register, config):
    for category in config.categories.values():
        register(category)
