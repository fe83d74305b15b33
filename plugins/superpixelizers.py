"""Superpixelizers: variegated (RANSAC planes + SLIC on the rest) and plain SLIC."""

from __future__ import annotations

import warnings
from dataclasses import asdict

import numpy as np

from rlseg_core.config.parameters import checked_parameters, integer, number
from rlseg_core.errors import FrameError
from rlseg_core.geometry.gravity import Geometry
from rlseg_core.geometry.planes import PLANE_SETTINGS, PlaneParams, find_planes
from rlseg_core.io.frame import RGBDFrame
from rlseg_core.plugin.spec import hookimpl
from rlseg_core.regions.features import RegionContext
from rlseg_core.regions.reductions import connected_groups
from rlseg_core.regions.superpixels import PLANE, Superpixels


def _check_size(frame: RGBDFrame, n_segments: int) -> None:
    h, w = frame.shape
    if h * w < 4 * n_segments or min(h, w) < 8:
        raise FrameError(
            f"{frame.source}: frame of {w}x{h} pixels is too small for {n_segments} SLIC segments "
            f"(need at least {4 * n_segments} pixels and 8 per side)"
        )


def _slic(rgb: np.ndarray, n_segments: int, compactness: float, iterations: int) -> np.ndarray:
    from skimage.segmentation import slic  # imported when first needed, not when plugins load

    return slic(
        rgb,
        n_segments=max(int(n_segments), 1),
        compactness=compactness,
        max_num_iter=iterations,
        start_label=1,
        enforce_connectivity=True,
        convert2lab=True,
    )


class SlicSuperpixels:
    """SLIC superpixels on the colour image alone (``skimage.segmentation.slic``).

    Parameters
    ----------
    n_segments : int
        Target number of regions for the whole frame.
    compactness : float
        SLIC's colour/space trade-off (Lab units).
    slic_iterations : int
        SLIC's k-means iterations.
    """

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "n_segments": (400, integer(1)),
        "compactness": (10.0, number(0, low_open=True)),
        "slic_iterations": (5, integer(1)),
    }

    def __init__(self, **params):
        p = checked_parameters("superpixelizer 'slic'", params, self.PARAMETERS)
        self.n_segments, self.compactness = p["n_segments"], p["compactness"]
        self.slic_iterations = p["slic_iterations"]

    @property
    def config(self) -> dict:
        return {
            "name": "slic",
            "n_segments": self.n_segments,
            "compactness": self.compactness,
            "slic_iterations": self.slic_iterations,
        }

    def segment(
        self, frame: RGBDFrame, geometry: Geometry, rng: np.random.Generator
    ) -> Superpixels:
        _check_size(frame, self.n_segments)
        return Superpixels.from_labels(
            _slic(frame.rgb, self.n_segments, self.compactness, self.slic_iterations)
        )


class VariegatedSuperpixels(SlicSuperpixels):
    """The paper's variegated superpixels: planar regions from RANSAC planes, SLIC elsewhere.

    One SLIC over-segmentation of the whole frame is intersected with the dominant planes;
    inside each plane, adjacent pieces whose mean Lab colours differ by less than
    ``merge_colour`` are merged, so a plane becomes a few large regions while objects flush
    with it (pictures, doors, windows, rugs) keep their own boundaries. Slivers under
    ``min_region_px`` are merged into the neighbour they share most boundary with.

    Parameters
    ----------
    n_segments : int
        SLIC target for the whole frame.
    compactness : float
        SLIC compactness (Lab units).
    slic_iterations : int
        SLIC's k-means iterations.
    merge_colour : float
        Lab distance under which adjacent pieces of one plane merge (0: no merging, i.e.
        SLIC cut along plane borders).
    min_region_px : int
        Regions smaller than this are merged into a neighbour.
    **plane_params
        Fields of :class:`rlseg_core.geometry.planes.PlaneParams`.

    When the frame has too little depth for any plane, it falls back to SLIC alone with a
    warning.
    """

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        **SlicSuperpixels.PARAMETERS,
        "merge_colour": (3.5, number(0)),
        "min_region_px": (20, integer(0)),
        **PLANE_SETTINGS,
    }

    def __init__(self, **params):
        p = checked_parameters("superpixelizer 'variegated'", params, self.PARAMETERS)
        super().__init__(**{k: p[k] for k in SlicSuperpixels.PARAMETERS})
        self.merge_colour, self.min_region_px = p["merge_colour"], p["min_region_px"]
        self.plane_params = PlaneParams(**{k: p[k] for k in PLANE_SETTINGS})

    @property
    def config(self) -> dict:
        return {
            **super().config,
            "name": "variegated",
            "merge_colour": self.merge_colour,
            "min_region_px": self.min_region_px,
            **asdict(self.plane_params),
        }

    def segment(
        self, frame: RGBDFrame, geometry: Geometry, rng: np.random.Generator
    ) -> Superpixels:
        _check_size(frame, self.n_segments)
        pieces = _slic(frame.rgb, self.n_segments, self.compactness, self.slic_iterations)
        if geometry.valid.mean() < self.plane_params.min_area:
            warnings.warn(
                f"{frame.source}: too little valid depth for planes; using SLIC only",
                RuntimeWarning,
                stacklevel=2,
            )
            return Superpixels.from_labels(pieces)
        planes = find_planes(geometry, rng, self.plane_params)
        plane_of_pixel = np.zeros(frame.shape, np.int64)
        for k, (_, mask) in enumerate(planes, start=1):
            plane_of_pixel[mask] = k
        n_keys = len(planes) + 1
        keys = pieces.astype(np.int64) * n_keys + plane_of_pixel
        sp = Superpixels.from_labels(keys)
        region_plane = _region_values(sp.labels, keys, sp.n_regions) % n_keys
        pieces_context = RegionContext(frame, geometry, sp)
        mean_lab, counts = pieces_context.mean(pieces_context.lab), pieces_context.count
        i, j = sp.edges[:, 0], sp.edges[:, 1]
        merge = (region_plane[i] == region_plane[j]) & (region_plane[i] > 0)
        merge &= np.linalg.norm(mean_lab[i] - mean_lab[j], axis=1) < self.merge_colour
        small = counts < self.min_region_px
        merge |= _edges_to_best_neighbour(sp, small)
        group = connected_groups(sp.n_regions, sp.edges[merge])
        kinds = np.zeros(group.max() + 1, np.uint8)
        kinds[group[region_plane > 0]] = PLANE
        return sp.merged(group, kinds)


def _region_values(labels: np.ndarray, values: np.ndarray, n_regions: int) -> np.ndarray:
    """The value of ``values`` in each region (constant per region by construction)."""
    out = np.zeros(n_regions, values.dtype)
    out[labels.ravel()] = values.ravel()
    return out


def _edges_to_best_neighbour(sp: Superpixels, small: np.ndarray) -> np.ndarray:
    """Mark, for each small region, its edge of longest shared boundary."""
    mark = np.zeros(len(sp.edges), bool)
    if not small.any() or len(sp.edges) == 0:
        return mark
    ends = np.concatenate([sp.edges[:, 0], sp.edges[:, 1]])
    edge_ids = np.concatenate([np.arange(len(sp.edges))] * 2)
    keep = small[ends]
    ends, edge_ids = ends[keep], edge_ids[keep]
    order = np.lexsort((-sp.boundary[edge_ids], ends))
    first = np.ones(order.size, bool)
    first[1:] = ends[order][1:] != ends[order][:-1]
    mark[edge_ids[order][first]] = True
    return mark


@hookimpl
def rlseg_register_superpixelizers(register):
    register("variegated", VariegatedSuperpixels)
    register("slic", SlicSuperpixels)
