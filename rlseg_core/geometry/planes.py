"""Dominant planes of a depth map by vectorised RANSAC on 3D point triplets."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from rlseg_core.config.parameters import dataclass_table, integer, number
from rlseg_core.geometry.gravity import Geometry
from rlseg_core.geometry.vectors import dot, transformed


@dataclass(frozen=True)
class PlaneParams:
    """RANSAC settings.

    The inlier distance grows with depth, ``threshold + threshold_z2 * z**2`` metres: a
    constant term covers the depth quantisation (about 39 mm steps in the shared NYUv2 data,
    so up to about 20 mm of error) and the quadratic term the Kinect's disparity noise.
    Triplets are local: the second and third points lie within ``neighbourhood`` grid cells
    of the first, so most triplets fall on one surface.
    """

    max_planes: int = 6
    """Planes found at most."""
    hypotheses: int = 160
    """Triplets drawn per round."""
    sample_step: int = 5
    """Points are sampled every ``sample_step`` pixels in each direction."""
    neighbourhood: int = 12
    """Second and third points of a triplet lie this many grid cells from the first at most."""
    threshold: float = 0.03
    """Inlier distance at zero depth (metres)."""
    threshold_z2: float = 0.004
    """Growth of the inlier distance with squared depth (metres per square metre)."""
    max_normal_angle: float = 30.0
    """An inlier's normal lies within this angle of the plane's (degrees)."""
    min_area: float = 0.02
    """A plane's connected part must cover this fraction of the frame."""
    max_failures: int = 2
    """Rounds that find no large part before the search stops."""


#: What each :class:`PlaneParams` setting accepts.
PLANE_RULES = {
    "max_planes": integer(0),
    "hypotheses": integer(1),
    "sample_step": integer(1),
    "neighbourhood": integer(1),
    "threshold": number(0, low_open=True),
    "threshold_z2": number(0),
    "max_normal_angle": number(0, 90, low_open=True),
    "min_area": number(0, 1),
    "max_failures": integer(1),
}

#: Every :class:`PlaneParams` setting with its default and what it accepts.
PLANE_SETTINGS = dataclass_table(PlaneParams, PLANE_RULES)


def _inliers(points, normals, tolerance, plane, params: PlaneParams):
    """Pixels within ``tolerance`` (per pixel) of ``plane`` whose normal is aligned with it."""
    dist = np.abs(dot(points, plane[:3]) + plane[3])
    aligned = np.abs(dot(normals, plane[:3])) > np.cos(np.radians(params.max_normal_angle))
    return (dist < tolerance) & aligned


def _refine(points: np.ndarray) -> np.ndarray:
    centre = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centre, full_matrices=False)
    n = vt[-1]
    return np.append(n, -n @ centre)


def find_planes(
    geometry: Geometry, rng: np.random.Generator, params: PlaneParams = PlaneParams()
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Find up to ``params.max_planes`` large planar regions.

    Each round draws ``hypotheses`` point triplets from the unassigned pixels (on a grid of
    ``sample_step``), scores all planes at once against the grid points (distance under the
    depth-dependent threshold and a normal within ``max_normal_angle``), refines the best by
    least squares, then keeps the connected parts of its full-resolution inliers that cover
    at least ``min_area`` of the image.

    Returns
    -------
    list of (plane, mask)
        ``plane`` is ``(a, b, c, d)`` with ``a x + b y + c z + d = 0`` and unit normal;
        ``mask`` an (H, W) bool region. Masks are disjoint.
    """
    h, w = geometry.valid.shape
    free = geometry.valid.copy()
    points = np.where(geometry.valid[..., None], geometry.points, 0).astype(np.float32)
    normals = np.where(geometry.valid[..., None], geometry.normals, 0).astype(np.float32)
    tolerance = params.threshold + params.threshold_z2 * points[..., 2] ** 2
    min_pixels = params.min_area * h * w
    step = params.sample_step
    grid_points, grid_normals = points[::step, ::step], normals[::step, ::step]
    out: list[tuple[np.ndarray, np.ndarray]] = []
    failures = 0
    while len(out) < params.max_planes and failures < params.max_failures:
        grid = free[::step, ::step]
        gy, gx = np.nonzero(grid)
        if len(gy) * step * step < min_pixels or len(gy) < 3:
            break
        plane = _best_plane(grid, grid_points, grid_normals, gy, gx, rng, params)
        if plane is None:
            failures += 1
            continue
        mask = _inliers(points, normals, tolerance, plane, params) & free
        mask = cv2.morphologyEx(mask.astype(np.uint8), cv2.MORPH_OPEN, np.ones((3, 3), np.uint8))
        parts = _large_parts(mask, min_pixels)
        if not parts:
            failures += 1
            free &= ~(mask.astype(bool))  # do not propose the same small support again
            continue
        for region in parts:
            out.append((plane, region))
            free &= ~region
            if len(out) == params.max_planes:
                break
    return out


def _best_plane(grid, grid_points, grid_normals, gy, gx, rng, params: PlaneParams):
    """One RANSAC round on the free grid points: the hypothesis with the most inliers, refined by
    least squares on them; None when no triplet spans a plane."""
    gh, gw = grid_points.shape[:2]
    r = params.neighbourhood
    first = rng.integers(0, len(gy), size=params.hypotheses)
    y0, x0 = gy[first], gx[first]
    y12 = np.clip(y0[:, None] + rng.integers(-r, r + 1, size=(params.hypotheses, 2)), 0, gh - 1)
    x12 = np.clip(x0[:, None] + rng.integers(-r, r + 1, size=(params.hypotheses, 2)), 0, gw - 1)
    usable = grid[y12[:, 0], x12[:, 0]] & grid[y12[:, 1], x12[:, 1]]
    p0 = grid_points[y0, x0]
    p1, p2 = grid_points[y12[:, 0], x12[:, 0]], grid_points[y12[:, 1], x12[:, 1]]
    n = np.cross(p1 - p0, p2 - p0)
    norm = np.linalg.norm(n, axis=1)
    ok = usable & (norm > 1e-6)
    if not ok.any():
        return None
    n = n[ok] / norm[ok, None]
    d = -np.sum(n * p0[ok], axis=1)
    gp, gn = grid_points[gy, gx], grid_normals[gy, gx]
    dist = np.abs(transformed(gp, n) + d)
    tol = params.threshold + params.threshold_z2 * gp[:, 2:3] ** 2
    aligned = np.abs(transformed(gn, n)) > np.float32(np.cos(np.radians(params.max_normal_angle)))
    best = int(np.argmax(((dist < tol) & aligned).sum(axis=0)))
    support = (dist[:, best] < tol[:, 0]) & aligned[:, best]
    if support.sum() >= 3:
        return _refine(gp[support].astype(np.float64))
    return np.append(n[best], d[best])


def _large_parts(mask: np.ndarray, min_pixels: float) -> list[np.ndarray]:
    """The 4-connected parts of a uint8 ``mask`` of at least ``min_pixels`` pixels."""
    count, comp, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=4)
    return [comp == k for k in range(1, count) if stats[k, cv2.CC_STAT_AREA] >= min_pixels]
