"""Where each region lies in the room a frame shows: its gaps to the frame's highest, lowest
and farthest surfaces, and its distance to the nearest wall and how squarely it faces it.

A ceiling is the highest surface seen, a cabinet or a picture stands against a wall and faces
it, a table stands in the room. The region's own height and depth say this only up to where
the frame's floor, ceiling and walls happen to be; these columns say it relative to them. Walls
are the large vertical dominant planes of the variegated superpixels. Everything is computed
from a frame's cached :class:`~rlseg_core.regions.features.FrameFeatures`.
"""

from __future__ import annotations

import numpy as np

from rlseg_core.geometry.gravity import gravity_basis
from rlseg_core.regions.superpixels import PLANE

#: Names of the :func:`room_layout` columns, in order.
LAYOUT_COLUMNS = ("top_gap", "bottom_gap", "back_gap", "wall_distance", "wall_facing")

#: A wall is a dominant plane within this many degrees of vertical ...
WALL_TILT_DEGREES = 30.0
#: ... covering at least this share of the frame's pixels.
WALL_MIN_SHARE = 0.02
#: The distance (metres) and facing given to every region of a frame without a wall.
NO_WALL = (10.0, 0.0)


def room_layout(features, normals: np.ndarray) -> np.ndarray:
    """``(R, 5)`` float64 :data:`LAYOUT_COLUMNS` of every region of ``features``.

    Parameters
    ----------
    features : FrameFeatures
        Supplies the regions' mean 3D positions, pixel counts, kinds and the up direction.
    normals : (R, 3)
        Each region's mean surface normal in the gravity frame (up, forward, lateral), as the
        geometry feature block gives it.

    Returns
    -------
    (R, 5) float64
        Metres below the highest region, above the lowest and in front of the farthest (region
        mean positions), the horizontal distance to the nearest wall's plane and ``|cos|`` of
        the angle between the region's normal and that wall's. A region without
        depth gets 0 gaps, and it and every region of a frame without a wall get
        :data:`NO_WALL`.
    """
    pos = features.xyz_mean.astype(np.float64) @ gravity_basis(features.up).T
    known = np.isfinite(pos).all(axis=1)
    out = np.zeros((features.n_regions, len(LAYOUT_COLUMNS)))
    out[:, 3:] = NO_WALL
    if not known.any():
        return out
    height, forward = pos[known, 0], pos[known, 1]
    out[known, 0] = height.max() - height
    out[known, 1] = height - height.min()
    out[known, 2] = forward.max() - forward
    normals = np.asarray(normals, np.float64)
    share = features.pixel_count / max(int(features.pixel_count.sum()), 1)
    wall = (
        (features.kinds == PLANE)
        & known
        & (np.abs(normals[:, 0]) < np.sin(np.radians(WALL_TILT_DEGREES)))
        & (share >= WALL_MIN_SHARE)
    )
    if wall.any():
        facing = normals[wall, 1:]  # each wall's horizontal unit normal
        facing /= np.maximum(np.linalg.norm(facing, axis=1, keepdims=True), 1e-9)
        # (known regions, walls): horizontal distance of each region's mean to each wall's plane
        gap = np.abs(((pos[known, None, 1:] - pos[None, wall, 1:]) * facing).sum(axis=2))
        nearest = np.argmin(gap, axis=1)
        out[known, 3] = gap[np.arange(len(gap)), nearest]
        out[known, 4] = np.abs((normals[known, 1:] * facing[nearest]).sum(axis=1))
    return np.nan_to_num(out, nan=0.0)
