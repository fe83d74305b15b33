"""Example rlseg plugin: a segmenter kind for large supporting surfaces that reads only
geometric and colour cues.

It is the boosted-CRF model restricted to plane membership, height above the floor,
orientation to gravity, metric extent, surface shape, vanishing directions and colour,
without the texture and local-pattern histograms, for sensors or label sets where appearance
misleads (on NYUv2 appearance helps: see the measured-choices table). Install it with
``pip install -e examples/geometric_surface`` and give a category ``segmenter:
geometric_surface`` in a registry.
"""

from rlseg_core import hookimpl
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
