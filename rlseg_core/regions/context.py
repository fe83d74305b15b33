"""Region context for the unary classifiers: what surrounds a region and the frame it lies in.

A region's own features say little about a pillow or a bed on their own; the regions around
it and the frame as a whole say more. :func:`design_matrix` appends, to a region's own
feature columns, the boundary-length-weighted mean of its neighbours' context columns
(``"neighbours"``), the same means over the neighbours above it and over those below it in 3D
(``"vertical"``: a pillow lies above a bed, a counter below cabinets), the same two means
over the regions two steps away in the region graph, each weighted by its pixel count
(``"vertical_ring"``), and over those three steps away (``"vertical_ring3"``), the pixel-weighted
mean over the whole frame (``"frame"``) and the region's place in the room: its gaps to the
highest, lowest and farthest surfaces and its distance to the nearest wall
(``"room"``, :func:`~rlseg_core.regions.layout.room_layout`). It reads
only a frame's cached :class:`~rlseg_core.regions.features.FrameFeatures`, so it costs no feature
recomputation and keeps every category independent.
"""

from __future__ import annotations

import hashlib
import weakref
from collections.abc import Sequence
from functools import partial

import numpy as np

from rlseg_core.errors import ParameterError
from rlseg_core.regions.layout import LAYOUT_COLUMNS, room_layout
from rlseg_core.regions.precision import quantised
from rlseg_core.regions.reductions import (
    neighbour_mean,
    ring_vertical_means,
    vertical_neighbour_means,
)

#: The kinds of context a segmenter may ask for, with the copies of the context columns each
#: appends.
CONTEXT_COPIES = {
    "neighbours": 1,
    "vertical": 2,
    "vertical_ring": 2,
    "vertical_ring3": 2,
    "frame": 1,
    "room": 0,
}
CONTEXT_KINDS = tuple(CONTEXT_COPIES)
#: Columns a kind appends whatever the context columns are.
CONTEXT_FIXED = {"room": len(LAYOUT_COLUMNS)}


def context_width(kinds: Sequence[str], n_columns: int) -> int:
    """Columns the context ``kinds`` of ``n_columns`` context columns append."""
    return sum(CONTEXT_COPIES[k] * n_columns + CONTEXT_FIXED.get(k, 0) for k in kinds)


def check_context(kinds: Sequence[str], where: str) -> list[str]:
    """``kinds`` as a list, refusing unknown ones with a message naming ``where``."""
    kinds = list(kinds or [])
    unknown = [k for k in kinds if k not in CONTEXT_KINDS]
    if unknown:
        raise ParameterError(
            f"{where}: unknown context {unknown}; expected a subset of {list(CONTEXT_KINDS)}",
            "context",
        )
    return kinds


def design_matrix(
    features,
    own: np.ndarray,
    context: np.ndarray,
    kinds: Sequence[str],
    normals: Sequence[int] = (),
) -> np.ndarray:
    """``(R, D)`` float32, read-only: the ``own`` feature columns, then each context kind of the
    ``context`` columns.

    Computed once for repeated requests of the same frame, features, columns and kinds, so the
    categories segmenting one frame share their rows (see :func:`_frame_memo`); a frame that
    carries these rows already (a training-frame store's, under their :func:`design_key`)
    gives them as they are.

    Parameters
    ----------
    features : FrameFeatures
    own, context : (D,) bool
        Masks of the feature columns used as they are and as context.
    kinds : sequence of str
        Context kinds, each one of :data:`CONTEXT_KINDS`.
    normals : sequence of 3 int
        The columns of the regions' mean normals in the gravity frame (up, forward, lateral);
        needed by ``"room"``.
    """
    if "room" in kinds and len(normals) != 3:
        raise ParameterError(
            "the room context needs the 3 normal columns of the geometry features "
            f"(up, forward, lateral); got {len(normals)}"
        )
    stored = getattr(features, "design_rows", None)  # hashed only for frames carrying rows
    if stored:
        rows = stored.get(design_key(own, context, kinds, normals))
        if rows is not None:
            return rows
    memo = _frame_memo(features)
    key = ("design", own.tobytes(), context.tobytes(), tuple(kinds), tuple(normals))
    if key not in memo:
        X = features.X
        parts = [X if own.all() else X[:, own]]  # every column: no copy
        parts += [
            room_layout(features, X[:, list(normals)])
            if k == "room"
            else _context(features, context, k)
            for k in CONTEXT_KINDS
            if k in kinds
        ]
        rows = np.concatenate(parts, axis=1) if len(parts) > 1 else parts[0]
        # a view of the features themselves, so that locking it leaves them writeable
        rows = rows.view() if rows is X else quantised(rows)  # the context's sums, rounded
        rows.flags.writeable = False
        memo[key] = rows
    return memo[key]


def design_key(
    own: np.ndarray, context: np.ndarray, kinds: Sequence[str], normals: Sequence[int] = ()
) -> str:
    """The name of the rows :func:`design_matrix` makes of these arguments: equal names, equal
    rows of every frame."""
    digest = hashlib.sha256()
    for mask in (own, context):
        mask = np.asarray(mask, bool)
        digest.update(f"{mask.size}:".encode() + np.packbits(mask).tobytes())
    digest.update(repr((list(kinds), [int(n) for n in normals])).encode())
    return digest.hexdigest()[:16]


#: How many frames :func:`_frame_memo` keeps values of: two, so that a frame and its mirror
#: (flip averaging reads both for every category in turn) do not push each other out.
MEMO_FRAMES = 2
#: ``(frame, its features X, {key: value})`` of the frames last seen by :func:`_frame_memo`,
#: newest last, the frame and X by weak reference.
_recent_frames: list[tuple] = []


def _frame_memo(features) -> dict:
    """The store of values computed from the frame ``features``; a frame that is not among the
    last :data:`MEMO_FRAMES` seen, or that has new features (a new ``X``), starts empty."""
    for frame, X, values in _recent_frames:
        if frame() is features and X() is features.X:
            return values
    values: dict = {}
    _recent_frames.append((weakref.ref(features), weakref.ref(features.X), values))
    del _recent_frames[:-MEMO_FRAMES]
    return values


def _context(features, context: np.ndarray, kind: str) -> np.ndarray:
    """The ``kind`` context of the ``context`` columns of ``features``: their neighbours' means
    (``"neighbours"``: ``(R, C)``; ``"vertical"``, and ``"vertical_ring"`` and
    ``"vertical_ring3"`` over the regions two and three steps away: above, then below,
    ``(R, 2C)``) or their frame mean (``"frame"``, ``(R, C)``)."""
    C = features.X[:, context].astype(np.float64)
    if kind in _ABOVE_AND_BELOW:
        means, weights = _ABOVE_AND_BELOW[kind]
        above_below = means(features.edges, getattr(features, weights), C, _heights(features))
        return np.concatenate(above_below, axis=1)
    if kind == "neighbours":
        return neighbour_mean(features.edges, features.boundary, C)
    w = features.pixel_count.astype(np.float64)
    return np.broadcast_to(w @ C / max(w.sum(), 1.0), C.shape)


#: The kinds that split regions above and below: their means and the features' weights for them
#: (the neighbours by shared boundary, the regions two or three steps away by pixel count).
_ABOVE_AND_BELOW = {
    "vertical": (vertical_neighbour_means, "boundary"),
    "vertical_ring": (partial(ring_vertical_means, steps=2), "pixel_count"),
    "vertical_ring3": (partial(ring_vertical_means, steps=3), "pixel_count"),
}


def _heights(features) -> np.ndarray:
    """``(R,)`` each region's mean 3D position along the up direction."""
    return features.xyz_mean.astype(np.float64) @ np.asarray(features.up, np.float64)
