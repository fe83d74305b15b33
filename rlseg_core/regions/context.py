"""Region context for the unary classifiers: what surrounds a region and the frame it lies in.

A region's own features say little about a pillow or a bed on their own; the regions around
it and the frame as a whole say more. :func:`design_matrix` appends, to a region's own
feature columns, the boundary-length-weighted mean of its neighbours' context columns
(``"neighbours"``) and the pixel-weighted mean over the whole frame (``"frame"``). It reads
only a frame's cached :class:`~rlseg_core.regions.features.FrameFeatures`, so it costs no feature
recomputation and keeps every category independent.

:func:`auto_context` is the second kind: what a category's own first-stage classifier says of a
region, of its neighbours and of the frame (Tu's auto-context, with one category's decision
values only, so categories stay independent).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np

from rlseg_core.errors import ParameterError
from rlseg_core.regions.reductions import neighbour_mean

#: The kinds of context a segmenter may ask for.
CONTEXT_KINDS = ("neighbours", "frame")


def check_context(kinds: Sequence[str], where: str) -> list[str]:
    """``kinds`` as a list, refusing unknown ones with a message naming ``where``."""
    kinds = list(kinds or [])
    unknown = [k for k in kinds if k not in CONTEXT_KINDS]
    if unknown:
        raise ParameterError(
            f"{where}: unknown context {unknown}; expected a subset of {list(CONTEXT_KINDS)}"
        )
    return kinds


def design_matrix(
    features, own: np.ndarray, context: np.ndarray, kinds: Sequence[str]
) -> np.ndarray:
    """``(R, D)`` float32: the ``own`` feature columns, then each context kind of the ``context``
    columns.

    Parameters
    ----------
    features : FrameFeatures
    own, context : (D,) bool
        Masks of the feature columns used as they are and as context.
    kinds : sequence of {"neighbours", "frame"}
    """
    X = features.X
    parts = [X if own.all() else X[:, own]]  # every column: no copy
    if kinds:
        if "neighbours" in kinds:
            parts.append(_neighbour_context(features, context))
        if "frame" in kinds:
            C = X[:, context].astype(np.float64)
            w = features.pixel_count.astype(np.float64)
            parts.append(np.broadcast_to(w @ C / max(w.sum(), 1.0), C.shape))
    return (
        np.concatenate(parts, axis=1).astype(np.float32, copy=False)
        if len(parts) > 1
        else parts[0].astype(np.float32, copy=False)
    )


#: ``(frame, its features X, column mask, value)`` of the last :func:`_neighbour_context`, the
#: frame and X by weak reference: the categories segmenting one frame share its neighbours'
#: means.
_last_neighbour_context: tuple = (lambda: None, lambda: None, b"", None)


def _neighbour_context(features, context: np.ndarray) -> np.ndarray:
    """The neighbours' means of the ``context`` columns of ``features``, computed once for
    consecutive requests of the same frame, features and columns (read-only)."""
    global _last_neighbour_context
    frame, X, key, value = _last_neighbour_context
    if frame() is not features or X() is not features.X or key != context.tobytes():
        C = features.X[:, context].astype(np.float64)
        value = neighbour_mean(features.edges, features.boundary, C)
        value.flags.writeable = False
        _last_neighbour_context = (
            weakref.ref(features),
            weakref.ref(features.X),
            context.tobytes(),
            value,
        )
    return value


#: Columns :func:`auto_context` appends.
AUTO_CONTEXT_COLUMNS = 4


def auto_context(features, decision: np.ndarray) -> np.ndarray:
    """``(R, 4)`` float32 context from a first-stage decision value per region: the region's
    own value, the boundary-weighted mean of its neighbours', and the pixel-weighted mean and
    the maximum over the frame."""
    d = np.asarray(decision, np.float64)
    w = features.pixel_count.astype(np.float64)
    return np.column_stack(
        [
            d,
            neighbour_mean(features.edges, features.boundary, d),
            np.full_like(d, w @ d / max(w.sum(), 1.0)),
            np.full_like(d, d.max() if d.size else 0.0),
        ]
    ).astype(np.float32)
