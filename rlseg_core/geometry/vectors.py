"""Arithmetic on images of 3-vectors, ``(..., 3)`` arrays: the same operations as NumPy's
general functions, in the same order (so the same numbers), without their axis handling."""

from __future__ import annotations

import numpy as np


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``np.cross`` of two ``(..., 3)`` arrays, component by component (the same products and
    differences, without its axis handling)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape), np.result_type(a, b))
    np.subtract(a1 * b2, a2 * b1, out=out[..., 0])
    np.subtract(a2 * b0, a0 * b2, out=out[..., 1])
    np.subtract(a0 * b1, a1 * b0, out=out[..., 2])
    return out


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per-item dot product of two ``(..., 3)`` arrays, summed left to right as ``np.sum`` over
    the last axis does."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def transformed(vectors: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``vectors @ matrix.T`` for ``(..., 3)`` vectors and a ``(k, 3)`` matrix, component by
    component (a matrix product would go through the processor's BLAS kernels, whose last bits
    differ between processors): ``(..., k)``."""
    return dot(vectors[..., None, :], np.asarray(matrix))
