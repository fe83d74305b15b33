"""Built-in per-region feature blocks: colour, texture, local patterns, geometry, surface shape,
perspective.

Each block is a class with ``names`` (its feature names), ``config`` (what determines its
output) and ``compute(ctx) -> (R, len(names))`` over a
:class:`rlseg_core.regions.features.RegionContext`. Everything is whole-image filtering followed by
``bincount`` reductions per region; nothing loops over pixels.
"""

from __future__ import annotations

import cv2
import numpy as np

from rlseg_core.config.parameters import checked_parameters, grid, integer, number
from rlseg_core.geometry.gravity import gravity_basis
from rlseg_core.geometry.vectors import dot, transformed
from rlseg_core.plugin.spec import hookimpl
from rlseg_core.regions.features import RegionContext
from rlseg_core.regions.filters import gaussian_blur, sobel
from rlseg_core.regions.precision import on_scale
from rlseg_core.regions.superpixels import PLANE


def _binned(values: np.ndarray, lo: float, hi: float, n_bins: int) -> np.ndarray:
    return np.clip(((values - lo) / (hi - lo) * n_bins).astype(np.int64), 0, n_bins - 1)


def _bin_index(edges: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Bin of each finite value between sorted ``edges``: how many edges lie below it, as
    ``np.searchsorted(edges, values)`` gives, but by one comparison per edge (a few edges, many
    values), in float64 as the search compares; counted in a narrow integer type."""
    wide = values.astype(np.float64, copy=False)
    out = np.zeros(values.shape, np.int16 if len(edges) < 1 << 14 else np.intp)
    for e in edges:
        out += wide > e
    return out


def _unit_steps(counts: np.ndarray) -> np.ndarray:
    """``np.concatenate([np.linspace(0, 1, k) for k in counts])`` for counts of at least 2, in one
    pass: ``i / (k - 1)`` computed as linspace does (``i`` times the step, the last exactly 1)."""
    starts = np.cumsum(counts) - counts
    owner = np.repeat(np.arange(len(counts)), counts)
    out = (np.arange(counts.sum()) - starts[owner]).astype(np.float64) * (1.0 / (counts - 1))[owner]
    out[starts + counts - 1] = 1.0
    return out


class ColourBlock:
    """HSV histograms (hue, saturation, value separately) and Lab mean and spread."""

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "hue_bins": (12, integer(1)),
        "sat_bins": (6, integer(1)),
        "val_bins": (6, integer(1)),
    }

    def __init__(self, **params):
        p = checked_parameters("feature block 'colour'", params, self.PARAMETERS)
        self.bins = (p["hue_bins"], p["sat_bins"], p["val_bins"])

    @property
    def config(self) -> dict:
        return {"bins": list(self.bins)}

    @property
    def names(self) -> list[str]:
        h, s, v = self.bins
        return (
            [f"hue{i}" for i in range(h)]
            + [f"sat{i}" for i in range(s)]
            + [f"val{i}" for i in range(v)]
            + ["L", "a", "b", "L_std", "a_std", "b_std"]
        )

    def compute(self, ctx: RegionContext) -> np.ndarray:
        hsv, lab = ctx.hsv, ctx.lab
        (hb, sb, vb) = self.bins
        parts = [
            ctx.histogram(_binned(hsv[..., 0], 0, 360, hb), hb),
            ctx.histogram(_binned(hsv[..., 1], 0, 1, sb), sb),
            ctx.histogram(_binned(hsv[..., 2], 0, 1, vb), vb),
        ]
        mean = ctx.mean(lab)
        var = np.maximum(ctx.mean(lab**2) - mean**2, 0)
        return np.hstack(parts + [mean, np.sqrt(var)])


class TextureBlock:
    """Histograms of oriented first Gaussian derivatives, per Lab channel and orientation.

    The derivative at orientation ``theta`` is steered from the x and y derivatives of the
    Gaussian-smoothed channel, ``cos(theta) Gx + sin(theta) Gy``; each response gets a
    histogram with fixed, symmetric bin edges (``n_orient * 3 * n_bins`` features; the paper's
    240 with the defaults). Lab replaces the paper's HSV because hue is circular and has no
    meaningful derivative. Histograms are taken on every ``stride``-th pixel (filtering is at
    full resolution).
    """

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "n_orientations": (8, integer(1)),
        "n_bins": (10, integer(1)),
        "sigma": (1.0, number(0, low_open=True)),
        "stride": (2, integer(1)),
    }

    def __init__(self, **params):
        p = checked_parameters("feature block 'texture'", params, self.PARAMETERS)
        self.n_orientations, self.n_bins = p["n_orientations"], p["n_bins"]
        self.sigma, self.stride = p["sigma"], p["stride"]

    @property
    def config(self) -> dict:
        return {
            "n_orientations": self.n_orientations,
            "n_bins": self.n_bins,
            "sigma": self.sigma,
            "stride": self.stride,
        }

    @property
    def names(self) -> list[str]:
        return [
            f"{c}_o{o}_b{b}"
            for c in "Lab"
            for o in range(self.n_orientations)
            for b in range(self.n_bins)
        ]

    def _edges(self, scale: float) -> np.ndarray:
        half = self.n_bins // 2
        pos = scale * np.geomspace(0.25, 8.0, half)
        return (
            np.concatenate([-pos[::-1], pos[1:]])
            if self.n_bins % 2 == 0
            else np.concatenate([-pos[::-1], pos])
        )

    def compute(self, ctx: RegionContext) -> np.ndarray:
        lab = ctx.lab
        thetas = np.arange(self.n_orientations) * np.pi / self.n_orientations
        out = []
        for c, scale in zip(range(3), (1.0, 0.5, 0.5), strict=True):
            smooth = gaussian_blur(lab[..., c], self.sigma)
            gx = (sobel(smooth, axis=1) / 8.0)[:: self.stride, :: self.stride]
            gy = (sobel(smooth, axis=0) / 8.0)[:: self.stride, :: self.stride]
            edges = self._edges(scale)
            for t in thetas:
                response = np.cos(t) * gx + np.sin(t) * gy
                out.append(ctx.histogram(_bin_index(edges, response), self.n_bins, self.stride))
        return np.hstack(out)


def _uniform_pattern_table(n_neighbours: int) -> np.ndarray:
    """Rotation-invariant uniform code of every ``n_neighbours``-bit pattern: its number of set
    bits when it has at most two 0/1 transitions around the circle, else ``n_neighbours + 1``."""
    codes = np.arange(2**n_neighbours)
    bits = (codes[:, None] >> np.arange(n_neighbours)) & 1
    transitions = (bits != np.roll(bits, 1, axis=1)).sum(axis=1)
    return np.where(transitions <= 2, bits.sum(axis=1), n_neighbours + 1).astype(np.int64)


class LocalPatternBlock:
    """Histograms of rotation-invariant uniform local binary patterns of the lightness.

    At each radius ``r`` a pixel's 8 neighbours ``r`` pixels away (the corners of the square of
    side ``2r + 1`` and the midpoints of its sides) are compared with the pixel; the uniform
    rotation-invariant code (Ojala et al., 2002) has 10 values (flat, edge, corner, spot ...
    patterns and one for all non-uniform ones), histogrammed per region (``10 * len(radii)``
    features). Comparisons are made on the Lab lightness smoothed by ``sigma``, with a margin of
    ``tolerance`` lightness units, so sensor noise on flat surfaces reads as flat.
    """

    _OFFSETS = ((-1, -1), (-1, 0), (-1, 1), (0, 1), (1, 1), (1, 0), (1, -1), (0, -1))

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "radii": ((1, 3), grid(integer(1))),
        "sigma": (0.8, number(0)),
        "tolerance": (1.0, number(0)),
    }

    def __init__(self, **params):
        p = checked_parameters("feature block 'local_pattern'", params, self.PARAMETERS)
        self.radii, self.sigma, self.tolerance = tuple(p["radii"]), p["sigma"], p["tolerance"]
        self._table = _uniform_pattern_table(len(self._OFFSETS))

    @property
    def config(self) -> dict:
        return {"radii": list(self.radii), "sigma": self.sigma, "tolerance": self.tolerance}

    @property
    def n_codes(self) -> int:
        """Uniform codes per radius: 0..8 set bits, and one for every non-uniform pattern."""
        return len(self._OFFSETS) + 2

    @property
    def names(self) -> list[str]:
        return [f"r{r}_u{u}" for r in self.radii for u in range(self.n_codes)]

    def codes(self, lightness: np.ndarray, radius: int) -> np.ndarray:
        """``(H, W)`` uniform pattern code (0..9) of every pixel at ``radius`` (edge-padded)."""
        h, w = lightness.shape
        padded = np.pad(lightness, radius, mode="edge")
        brighter = lightness + self.tolerance
        pattern = np.zeros((h, w), np.uint8)  # one bit per neighbour
        for bit, (dy, dx) in enumerate(self._OFFSETS):
            y0, x0 = radius + dy * radius, radius + dx * radius
            neighbour = padded[y0 : y0 + h, x0 : x0 + w]
            pattern |= (neighbour >= brighter).view(np.uint8) << bit
        return self._table[pattern]

    def compute(self, ctx: RegionContext) -> np.ndarray:
        lightness = gaussian_blur(ctx.lab[..., 0], self.sigma)
        return np.hstack(
            [ctx.histogram(self.codes(lightness, r), self.n_codes) for r in self.radii]
        )


class GeometryBlock:
    """3D shape and placement of each region, in a gravity-aligned frame.

    Mean position (height above the floor, forward depth, lateral offset), height range,
    mean normal in the gravity frame and its angle to gravity, planarity and extents from the
    eigenvalues of the point covariance, metric area (and its horizontal and vertical parts),
    depth relative to the neighbours, image position and size, image-border clipping, region
    kind (plane or SLIC) and the fraction of missing depth.
    """

    names = [
        "height",
        "forward",
        "lateral",
        "height_min",
        "height_max",
        "normal_up",
        "normal_fwd",
        "normal_lat",
        "angle_to_up",
        "pixel_angle_mean",
        "horizontal_frac",
        "vertical_frac",
        "extent1",
        "extent2",
        "extent3",
        "planarity",
        "linearity",
        "area_m2",
        "area_horizontal_m2",
        "area_vertical_m2",
        "rel_depth",
        "rel_depth_abs",
        "rel_height",
        "x_centre",
        "y_centre",
        "x_min",
        "x_max",
        "y_min",
        "y_max",
        "size_frac",
        "clip_left",
        "clip_right",
        "clip_top",
        "clip_bottom",
        "is_plane",
        "missing_depth",
    ]

    @property
    def config(self) -> dict:
        return {"version": 1}

    def compute(self, ctx: RegionContext) -> np.ndarray:
        g, sp, frame = ctx.geometry, ctx.superpixels, ctx.frame
        h, w = frame.shape
        basis = gravity_basis(g.up)
        pts = transformed(g.points, basis)
        pts[..., 0] = g.height
        nrm = transformed(g.normals, basis)
        mean_p = ctx.mean(pts, valid_only=True)
        sub = pts[::2, ::2]
        second = ctx.mean(
            np.einsum("hwi,hwj->hwij", sub, sub).reshape(*sub.shape[:2], 9),
            valid_only=True,
            stride=2,
        ).reshape(-1, 3, 3)
        mean_p2 = ctx.mean(pts, valid_only=True, stride=2)
        cov = second - np.einsum("ri,rj->rij", mean_p2, mean_p2)
        trace = cov[:, 0, 0] + cov[:, 1, 1] + cov[:, 2, 2]
        eig = np.clip(on_scale(np.linalg.eigvalsh(cov)[:, ::-1], trace[:, None]), 0, None)
        total = eig.sum(axis=1) + 1e-12
        mean_n = ctx.mean(nrm, valid_only=True)
        mean_n_unit = mean_n / np.maximum(np.linalg.norm(mean_n, axis=1, keepdims=True), 1e-9)
        cos_up = np.abs(nrm[..., 0])
        horizontal = (cos_up > np.cos(np.radians(30))).astype(np.float32)
        vertical = (cos_up < np.sin(np.radians(30))).astype(np.float32)
        z = np.nan_to_num(frame.depth, nan=0.0)
        pixel_area = z**2 / (frame.intrinsics.fx * frame.intrinsics.fy)
        ray = g.points / np.maximum(np.sqrt(dot(g.points, g.points)), 1e-9)[..., None]
        incidence = np.maximum(np.abs(dot(ray, g.normals)), 0.2)
        area = np.nan_to_num(pixel_area / incidence, nan=0.0)
        cnt = ctx.count
        area_sum = ctx.mean(area) * cnt
        depth_mean = mean_p[:, 1]
        height_mean = mean_p[:, 0]
        labels2d = sp.labels
        from scipy import ndimage  # imported when first needed, not when plugins load

        hts = np.where(g.valid, g.height, np.nan)
        hmin = ctx.extreme(np.nan_to_num(hts, nan=np.inf))
        hmax = ctx.extreme(np.nan_to_num(hts, nan=-np.inf), largest=True)
        hmin = np.where(np.isfinite(hmin), hmin, height_mean)
        hmax = np.where(np.isfinite(hmax), hmax, height_mean)
        objs = ndimage.find_objects(labels2d + 1, max_label=sp.n_regions)
        box = np.array(
            [[s[1].start, s[1].stop, s[0].start, s[0].stop] if s else [0, 0, 0, 0] for s in objs],
            np.float64,
        )
        # pixels on the left, right, top and bottom image border, as a mean times the count
        edges = (labels2d[:, 0], labels2d[:, -1], labels2d[0], labels2d[-1])
        on_border = np.stack([np.bincount(e, minlength=sp.n_regions) for e in edges], axis=1)
        perimeter = np.sqrt(cnt)
        border_share = on_border / np.maximum(cnt, 1)[:, None]
        clip = border_share * cnt[:, None] / np.maximum(perimeter, 1)[:, None]
        rel_depth = depth_mean - ctx.neighbour_mean(depth_mean)
        return np.column_stack(
            [
                height_mean,
                depth_mean,
                mean_p[:, 2],
                hmin,
                hmax,
                mean_n_unit,
                np.degrees(np.arccos(np.clip(np.abs(mean_n_unit[:, 0]), 0, 1))),
                ctx.mean(cos_up, valid_only=True),
                ctx.mean(horizontal, valid_only=True),
                ctx.mean(vertical, valid_only=True),
                np.sqrt(eig),
                eig[:, 2] / total,
                (eig[:, 0] - eig[:, 1]) / total,
                area_sum,
                ctx.mean(area * horizontal) * cnt,
                ctx.mean(area * vertical) * cnt,
                rel_depth,
                np.abs(rel_depth),
                height_mean - ctx.neighbour_mean(height_mean),
                ctx.mean(np.broadcast_to(np.arange(w, dtype=np.float32), (h, w))) / w,
                ctx.mean(np.broadcast_to(np.arange(h, dtype=np.float32)[:, None], (h, w))) / h,
                box[:, 0] / w,
                box[:, 1] / w,
                box[:, 2] / h,
                box[:, 3] / h,
                cnt / (h * w),
                clip,
                (sp.kinds == PLANE).astype(np.float64),
                1 - ctx.valid_count / np.maximum(cnt, 1),
            ]
        )


class SurfaceShapeBlock:
    """Distributions of 3D shape inside each region, over its pixels with geometry.

    Three histograms: the orientation of the surface normal to gravity (``|n . up|`` in
    ``orientation_bins`` equal bins: walls, slopes, tops), the height above the floor (bins with
    edges ``height_edges`` metres) and the bending of the surface, ``1 - n . m`` for the region's
    mean normal ``m`` (edges ``bend_edges``: flat panels, folded cloth, round objects). Where
    the region's mean features say *where* and *which way*, these say *how it is shaped*. Each
    histogram is normalised over the region's pixels with geometry (zeros without any); taken on
    every ``stride``-th pixel.
    """

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "orientation_bins": (6, integer(1)),
        "height_edges": ((0.1, 0.3, 0.5, 0.7, 0.9, 1.2, 1.6, 2.0), grid(number(), increasing=True)),
        "bend_edges": ((0.002, 0.01, 0.03, 0.1, 0.3), grid(number(), increasing=True)),
        "stride": (2, integer(1)),
    }

    def __init__(self, **params):
        p = checked_parameters("feature block 'surface_shape'", params, self.PARAMETERS)
        self.orientation_bins, self.stride = p["orientation_bins"], p["stride"]
        self.height_edges, self.bend_edges = tuple(p["height_edges"]), tuple(p["bend_edges"])

    @property
    def config(self) -> dict:
        return {
            "orientation_bins": self.orientation_bins,
            "height_edges": list(self.height_edges),
            "bend_edges": list(self.bend_edges),
            "stride": self.stride,
        }

    @property
    def names(self) -> list[str]:
        return (
            [f"orient{i}" for i in range(self.orientation_bins)]
            + [f"height{i}" for i in range(len(self.height_edges) + 1)]
            + [f"bend{i}" for i in range(len(self.bend_edges) + 1)]
        )

    def _valid_histogram(self, ctx, bins, n_bins, valid) -> np.ndarray:
        """Per-region histogram of ``bins`` over the ``valid`` pixels (normalised over them)."""
        hist = ctx.histogram(np.where(valid, bins, n_bins), n_bins + 1, self.stride)[:, :n_bins]
        total = hist.sum(axis=1, keepdims=True)
        return np.divide(hist, total, out=np.zeros_like(hist), where=total > 0)

    def compute(self, ctx: RegionContext) -> np.ndarray:
        g, s = ctx.geometry, self.stride
        valid = g.valid[::s, ::s]
        normals = np.nan_to_num(g.normals[::s, ::s])
        cos_up = np.abs(normals @ g.up.astype(np.float32))
        mean = ctx.mean(normals, valid_only=True, stride=s)
        mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-9)
        labels = ctx.superpixels.labels[::s, ::s]
        bend = 1.0 - np.einsum("hwc,hwc->hw", normals, mean[labels].astype(np.float32))
        height = np.nan_to_num(g.height[::s, ::s])
        return np.hstack(
            [
                self._valid_histogram(
                    ctx, _binned(cos_up, 0, 1, self.orientation_bins), self.orientation_bins, valid
                ),
                self._valid_histogram(
                    ctx,
                    _bin_index(self.height_edges, height),
                    len(self.height_edges) + 1,
                    valid,
                ),
                self._valid_histogram(
                    ctx, _bin_index(self.bend_edges, bend), len(self.bend_edges) + 1, valid
                ),
            ]
        )


class PerspectiveBlock:
    """Straight lines and their alignment with the scene's three vanishing directions.

    Line segments come from OpenCV's LSD. The vanishing directions are the up direction and
    the two horizontal Manhattan directions given by the dominant azimuth of the vertical
    surfaces' normals; each is projected to a vanishing point with the intrinsics. A segment
    is aligned with a direction when the line towards that vanishing point from its midpoint
    is within ``max_angle`` degrees of it. Samples along each segment, on both sides, credit
    the regions they fall in. Per region: line length per pixel, fraction of line length
    aligned with each direction and with none, the entropy of those fractions, and a
    4-bin histogram of image orientations.
    """

    names = [
        "line_density",
        "vp_up",
        "vp_h1",
        "vp_h2",
        "vp_none",
        "vp_entropy",
        "orient0",
        "orient45",
        "orient90",
        "orient135",
    ]

    #: Every parameter with its default and what it accepts.
    PARAMETERS = {
        "max_angle": (4.0, number(0, 90, low_open=True)),
        "min_length": (8.0, number(0)),
    }

    def __init__(self, **params):
        p = checked_parameters("feature block 'perspective'", params, self.PARAMETERS)
        self.max_angle, self.min_length = p["max_angle"], p["min_length"]

    @property
    def config(self) -> dict:
        return {"max_angle": self.max_angle, "min_length": self.min_length}

    def vanishing_points(self, ctx: RegionContext) -> np.ndarray:
        """``(3, 3)`` homogeneous vanishing points of up, horizontal 1 and horizontal 2."""
        g, K = ctx.geometry, ctx.frame.intrinsics
        up = g.up
        e1 = np.cross(up, [0.0, 0.0, 1.0])
        e1 = e1 / max(np.linalg.norm(e1), 1e-9)
        e2 = np.cross(up, e1)
        n = g.normals[::3, ::3][g.valid[::3, ::3]]
        vertical = n[np.abs(n @ up) < 0.3]
        phi0 = 0.0
        if len(vertical) > 20:
            phi = np.arctan2(vertical @ e2, vertical @ e1)
            phi0 = np.angle(np.mean(np.exp(4j * phi))) / 4  # 90-degree symmetric mean direction
        d1 = np.cos(phi0) * e1 + np.sin(phi0) * e2
        dirs = np.stack([up, d1, np.cross(up, d1)])
        Km = np.array([[K.fx, 0, K.cx], [0, K.fy, K.cy], [0, 0, 1.0]])
        return dirs @ Km.T

    def compute(self, ctx: RegionContext) -> np.ndarray:
        h, w = ctx.frame.shape
        gray = cv2.cvtColor(ctx.frame.rgb, cv2.COLOR_RGB2GRAY)
        lines = cv2.createLineSegmentDetector().detect(gray)[0]
        out = np.zeros((ctx.n, len(self.names)))
        if lines is None:
            out[:, 4] = 1.0
            return out
        seg = lines.reshape(-1, 4).astype(np.float64)
        d = seg[:, 2:] - seg[:, :2]
        length = np.linalg.norm(d, axis=1)
        keep = length >= self.min_length
        seg, d, length = seg[keep], d[keep], length[keep]
        if len(seg) == 0:
            out[:, 4] = 1.0
            return out
        t = d / length[:, None]
        mid = (seg[:, :2] + seg[:, 2:]) / 2
        vps = self.vanishing_points(ctx)
        to_vp = vps[None, :, :2] - mid[:, None, :] * vps[None, :, 2:3]
        to_vp /= np.maximum(np.linalg.norm(to_vp, axis=2, keepdims=True), 1e-12)
        sin = np.abs(t[:, None, 0] * to_vp[..., 1] - t[:, None, 1] * to_vp[..., 0])
        best = np.argmin(sin, axis=1)
        aligned = sin[np.arange(len(seg)), best] < np.sin(np.radians(self.max_angle))
        category = np.where(aligned, best, 3)
        orient = (np.round((np.degrees(np.arctan2(t[:, 1], t[:, 0])) % 180) / 45).astype(int)) % 4
        # sample each segment every pixel, offset by +-1.5 px on both sides of the line
        n_samples = np.ceil(length).astype(int) + 1
        owner = np.repeat(np.arange(len(seg)), n_samples)
        frac = _unit_steps(n_samples)
        base = seg[owner, :2] + frac[:, None] * d[owner]
        normal = np.stack([-t[owner, 1], t[owner, 0]], axis=1)
        samples = np.concatenate([base + 1.5 * normal, base - 1.5 * normal])
        owner = np.concatenate([owner, owner])
        x = np.clip(np.round(samples[:, 0]).astype(int), 0, w - 1)
        y = np.clip(np.round(samples[:, 1]).astype(int), 0, h - 1)
        region = ctx.superpixels.labels[y, x]
        per_cat = (
            np.bincount(region * 4 + category[owner], minlength=ctx.n * 4).reshape(ctx.n, 4) / 2.0
        )
        per_orient = (
            np.bincount(region * 4 + orient[owner], minlength=ctx.n * 4).reshape(ctx.n, 4) / 2.0
        )
        total = per_cat.sum(axis=1)
        frac_cat = np.where(
            total[:, None] > 0, per_cat / np.maximum(total, 1e-9)[:, None], np.array([0, 0, 0, 1.0])
        )
        with np.errstate(divide="ignore", invalid="ignore"):
            entropy = -np.nansum(np.where(frac_cat > 0, frac_cat * np.log(frac_cat), 0), axis=1)
        out[:, 0] = total / np.maximum(ctx.count, 1)
        out[:, 1:5] = frac_cat
        out[:, 5] = entropy
        out[:, 6:10] = per_orient / np.maximum(total, 1e-9)[:, None]
        return out


@hookimpl
def rlseg_register_feature_blocks(register):
    register("colour", ColourBlock)
    register("texture", TextureBlock)
    register("local_pattern", LocalPatternBlock)
    register("geometry", GeometryBlock)
    register("surface_shape", SurfaceShapeBlock)
    register("perspective", PerspectiveBlock)
