"""A segmenter kind for the large supporting surfaces (wall, floor, ceiling).

It is the boosted-CRF model restricted to the cues that separate surfaces in indoor scenes:
plane membership, height above the floor, orientation to gravity, metric extent, vanishing
directions and colour, without the texture histograms (which mostly describe objects): these
categories are large and well separated by geometry. Its classifier and example settings
come, as for every category, from the registry's ``defaults.segmenter_params``.
"""

from rlseg_core.plugin.spec import hookimpl
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter


class GeometricSurfaceSegmenter(BoostedCRFSegmenter):
    """Boosted-CRF segmenter on the geometry, perspective and colour blocks only."""

    name = "geometric_surface"

    def __init__(
        self,
        category,
        feature_names,
        feature_blocks=("geometry", "perspective", "colour"),
        **params,
    ):
        super().__init__(category, feature_names, feature_blocks=feature_blocks, **params)


@hookimpl
def rlseg_register_segmenters(register):
    register(GeometricSurfaceSegmenter.name, GeometricSurfaceSegmenter)
