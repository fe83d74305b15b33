"""3D geometry of a frame: back-projection, normals, the up (gravity) direction, heights."""

from __future__ import annotations

import logging
import warnings
from dataclasses import dataclass

import cv2
import numpy as np

from rlseg_core.geometry.vectors import cross, dot
from rlseg_core.io.frame import Intrinsics, RGBDFrame

log = logging.getLogger(__name__)

#: The camera's own up axis (image y points down), the fallback gravity estimate.
CAMERA_UP = np.array([0.0, -1.0, 0.0])


def gravity_basis(up: np.ndarray) -> np.ndarray:
    """``(3, 3)`` float32 rows up, forward, lateral: ``up``, the camera's viewing axis made
    horizontal, and their cross product (the axes of the geometry features)."""
    up = np.asarray(up).astype(np.float32)
    fwd = np.array([0, 0, 1], np.float32) - up * up[2]
    fwd /= np.linalg.norm(fwd)
    return np.stack([up, fwd, np.cross(up, fwd)])


@dataclass
class Geometry:
    """Per-pixel 3D quantities of a frame, in the camera frame (x right, y down, z forward).

    Attributes
    ----------
    points : (H, W, 3) float32, NaN where depth is missing.
    normals : (H, W, 3) float32 unit normals facing the camera, NaN where unknown.
    valid : (H, W) bool, pixels with depth and a normal.
    up : (3,) float64 unit up vector (opposite to gravity).
    up_source : str, ``"surfaces"`` or ``"camera"`` (fallback).
    height : (H, W) float32 height above the floor in metres (NaN where missing).
    """

    points: np.ndarray
    normals: np.ndarray
    valid: np.ndarray
    up: np.ndarray
    up_source: str
    height: np.ndarray


def backproject(depth: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """``(H, W, 3)`` camera-frame points of a depth map (metres); NaN depth gives NaN points."""
    h, w = depth.shape
    u = (np.arange(w, dtype=np.float32) - intrinsics.cx) / intrinsics.fx
    v = (np.arange(h, dtype=np.float32) - intrinsics.cy) / intrinsics.fy
    z = depth.astype(np.float32)
    return np.stack([u[None, :] * z, v[:, None] * z, z], axis=-1)


def estimate_normals(points: np.ndarray, radius: int = 3) -> np.ndarray:
    """Unit normals from central differences of box-smoothed points.

    ``radius`` sets both the smoothing window (``2 * radius + 1``) and the difference step;
    a few pixels are needed to average out depth quantisation.
    """
    valid = np.isfinite(points[..., 2])
    zeroed = np.where(valid[..., None], points, 0)
    filled = zeroed.astype(np.float32, copy=False)
    k = 2 * radius + 1
    weight = cv2.boxFilter(
        valid.astype(np.float32), -1, (k, k), normalize=True, borderType=cv2.BORDER_REPLICATE
    )
    smooth = cv2.boxFilter(filled, -1, (k, k), normalize=True, borderType=cv2.BORDER_REPLICATE)
    smooth = smooth / np.maximum(weight, 1e-6)[..., None]
    pad = np.pad(smooth, ((radius, radius), (radius, radius), (0, 0)), mode="edge")
    du = pad[radius:-radius, 2 * radius :] - pad[radius:-radius, : -2 * radius]
    dv = pad[2 * radius :, radius:-radius] - pad[: -2 * radius, radius:-radius]
    n = cross(du, dv)
    norm = np.sqrt(dot(n, n))[..., None]
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    facing = dot(n, zeroed) > 0
    np.negative(n, out=n, where=facing[..., None])
    bad = ~valid | (norm[..., 0] < 1e-9) | (weight < 0.5)
    n[bad] = np.nan
    return n.astype(np.float32)


def estimate_up(
    normals: np.ndarray,
    valid: np.ndarray,
    step: int = 3,
    min_fraction: float = 0.05,
    where: str = "<arrays>",
) -> tuple[np.ndarray, str]:
    """Estimate the up direction from surface normals (Gupta et al.'s iterative scheme).

    Normals nearly parallel to the current estimate (floors, ceilings, table tops) should align
    with it and normals nearly perpendicular (walls) should be orthogonal to it; the new
    estimate is the eigenvector of ``sum(perp n n^T) - sum(par n n^T)`` with the smallest
    eigenvalue. Starts from the camera's up axis, with a 45 then 15 degree tolerance.

    Returns
    -------
    up : (3,) unit vector
    source : ``"surfaces"``, or ``"camera"`` when too few aligned surfaces were found (a
        warning naming the frame ``where`` is issued).
    """
    n = normals[::step, ::step][valid[::step, ::step]].astype(np.float64)
    up, refined = CAMERA_UP.copy(), False
    for tol in (45.0, 15.0) if len(n) >= 50 else ():
        cos = dot(n, up)
        par = np.abs(cos) > np.cos(np.radians(tol))
        perp = np.abs(cos) < np.sin(np.radians(tol))
        if par.mean() < min_fraction or perp.sum() < 10:
            break
        scatter = np.einsum("ni,nj->ij", n[perp], n[perp])  # not BLAS: the same bits anywhere
        _, vectors = np.linalg.eigh(scatter - np.einsum("ni,nj->ij", n[par], n[par]))
        cand = vectors[:, 0] * (1.0 if vectors[:, 0] @ CAMERA_UP >= 0 else -1.0)
        if cand @ CAMERA_UP < np.cos(np.radians(60)):
            break
        up, refined = cand / np.linalg.norm(cand), True
    if refined:
        return up, "surfaces"
    warnings.warn(
        f"{where}: no floor or wall surfaces found to estimate gravity; using the camera's up axis",
        RuntimeWarning,
        stacklevel=2,
    )
    return CAMERA_UP.copy(), "camera"


def compute_geometry(
    frame: RGBDFrame, normal_radius: int = 3, floor_percentile: float = 1.0
) -> Geometry:
    """Points, normals, up direction and heights above the floor of ``frame``.

    The floor height is the ``floor_percentile`` of the points' heights along ``up``.
    """
    points = backproject(frame.depth, frame.intrinsics)
    normals = estimate_normals(points, normal_radius)
    valid = np.isfinite(normals[..., 0])
    up, source = estimate_up(normals, valid, where=frame.source)
    h = dot(points, up.astype(np.float32))
    finite = np.isfinite(h)
    floor = np.percentile(h[finite], floor_percentile) if finite.any() else 0.0
    return Geometry(points, normals, valid, up, source, (h - floor).astype(np.float32))
