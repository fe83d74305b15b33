"""The room layout context: gaps to the frame's extremes and the nearest wall."""

import numpy as np
import pytest
from helpers import chain_features

from rlseg_core.errors import RlsegError
from rlseg_core.geometry.gravity import gravity_basis
from rlseg_core.regions.context import context_width, design_matrix
from rlseg_core.regions.layout import LAYOUT_COLUMNS, NO_WALL, room_layout
from rlseg_core.regions.superpixels import PLANE
from rlseg_core.segmenter.boosted_crf import BoostedCRFSegmenter


def small_room():
    """Floor, a back wall plane facing the camera 4 m away, a box 0.5 m in front of it, a
    ceiling, a side wall plane 2 m to the right and a region 1 m beyond it (seen through a
    doorway); the camera's up (-y) is the room's up: height = -y, forward = z, lateral = -x."""
    f = chain_features([2, 1, 3, 22, 1, 8])
    f.xyz_mean = np.array(
        [[0, 1.5, 2], [0, 0, 4], [0, 1, 3.5], [0, -1, 3], [2, 0, 3], [3, 1, 2]], np.float32
    )
    f.kinds = np.array([0, PLANE, 0, 0, PLANE, 0], np.uint8)
    normals = np.array(
        [[1, 0, 0], [0, -1, 0], [0, -1, 0], [-1, 0, 0], [0, 0, 1], [0, -1, 0]], np.float64
    )
    return f, normals


def test_gravity_basis_is_up_forward_lateral():
    basis = gravity_basis(np.array([0.0, -1.0, 0.0]))
    assert basis.dtype == np.float32
    assert np.allclose(basis, [[0, -1, 0], [0, 0, 1], [-1, 0, 0]])
    tilted = gravity_basis(np.array([0.0, -0.8, -0.6]))
    assert np.allclose(tilted @ tilted.T, np.eye(3), atol=1e-6)


def test_room_layout_measures_gaps_and_the_nearest_wall():
    f, normals = small_room()
    out = room_layout(f, normals)
    assert out.shape == (6, len(LAYOUT_COLUMNS))
    assert np.allclose(out[:, 0], [2.5, 1, 2, 0, 1, 2])  # below the highest (the ceiling)
    assert np.allclose(out[:, 1], [0, 1.5, 0.5, 2.5, 1.5, 0.5])  # above the lowest (the floor)
    assert np.allclose(out[:, 2], [2, 0, 0.5, 1, 1, 2])  # in front of the farthest (back wall)
    # to the nearest wall's plane (the floor is as far from both: the first wins), on either side
    assert np.allclose(out[:, 3], [2, 0, 0.5, 1, 0, 1])
    # the box faces the back wall; the region beyond the side wall faces the back wall, not it
    assert np.allclose(out[:, 4], [0, 1, 1, 0, 1, 0])


def test_room_layout_needs_a_large_vertical_plane_for_a_wall():
    f, normals = small_room()
    level = normals.copy()
    level[[1, 4]] = [1, 0, 0]  # the planes lie flat: floors, not walls
    assert np.allclose(room_layout(f, level)[:, 3:], NO_WALL)
    f.pixel_count = np.array([1000, 10, 1000, 1000, 10, 1000], np.int32)  # under 2% each
    assert np.allclose(room_layout(f, normals)[:, 3:], NO_WALL)


def test_room_layout_without_depth():
    f, normals = small_room()
    f.xyz_mean[2] = np.nan  # the box has no depth: no gaps, no wall; the others are unchanged
    out = room_layout(f, normals)
    assert np.isfinite(out).all() and np.allclose(out[2], [0, 0, 0, *NO_WALL])
    assert np.allclose(out[[0, 1, 3], 0], [2.5, 1.0, 0.0])
    assert np.allclose(out[[0, 1, 3, 4, 5], 3], [2, 0, 1, 0, 1])
    f.xyz_mean[:] = np.nan
    out = room_layout(f, normals)
    assert np.array_equal(out[:, :3], np.zeros((6, 3))) and np.allclose(out[:, 3:], NO_WALL)


def test_design_matrix_appends_the_room_layout():
    f, normals = small_room()
    f.X = np.column_stack([np.arange(6.0), normals]).astype(np.float32)
    own, ctx = np.ones(4, bool), np.array([True, False, False, False])
    rows = design_matrix(f, own, ctx, ["vertical", "room"], normals=[1, 2, 3])
    assert rows.shape == (6, 4 + context_width(["vertical", "room"], 1)) == (6, 11)
    assert np.allclose(rows[:, -5:], room_layout(f, normals))
    assert np.array_equal(design_matrix(f, own, ctx, ["room", "vertical"], [1, 2, 3]), rows)
    with pytest.raises(RlsegError, match="room context needs the 3 normal columns"):
        design_matrix(f, own, ctx, ["room"])


def test_room_context_needs_the_geometry_normals(registry):
    with pytest.raises(RlsegError, match="category 'chair': the room context needs"):
        BoostedCRFSegmenter(registry.category("chair"), ["colour.h0"], context=["room"])
