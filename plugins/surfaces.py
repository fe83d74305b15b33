"""A segmenter kind for large supporting surfaces that reads only geometric and colour cues.

It is the boosted-CRF model restricted to plane membership, height above the floor,
orientation to gravity, metric extent, surface shape, vanishing directions and colour,
without the texture and local-pattern histograms, for sensors or label sets where appearance
misleads. On NYUv2 appearance helps the surfaces too (2-fold validation on the train frames:
wall 63.0 vs 59.3, ceiling 62.0 vs 55.0, floor 82.4 vs 81.4 with every feature block), so the
registry segments wall, floor and ceiling with ``boosted_crf``. Its classifier and example
settings come, as for every category, from the registry's ``defaults.segmenter_params``.
"""

from rlseg_core.plugin.spec import hookimpl
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter


class GeometricSurfaceSegmenter(BoostedCRFSegmenter):
    """Boosted-CRF segmenter on the geometry, surface-shape, perspective and colour blocks
    only."""

    name = "geometric_surface"

    def __init__(
        self,
        category,
        feature_names,
        feature_blocks=("geometry", "surface_shape", "perspective", "colour"),
        **params,
    ):
        super().__init__(category, feature_names, feature_blocks=feature_blocks, **params)


@hookimpl
def rlseg_register_segmenters(register):
    register(GeometricSurfaceSegmenter.name, GeometricSurfaceSegmenter)
