"""Feature values rounded to a grid coarser than floating-point rounding noise.

Matrix products and decompositions run through the BLAS and LAPACK kernels of the processor
at hand, whose last bits differ between processors (``benchmarks/fingerprints.py`` finds
where). Rounding the features to :data:`KEPT_BITS` bits of mantissa, with exact integer
arithmetic, makes such differences vanish unless a value lies within them of a rounding
boundary, so a model trained on one processor is, nearly always, the one trained on another.
"""

from __future__ import annotations

import numpy as np

#: Mantissa bits a float32 feature keeps (of 23): a relative step of at most 2**-11.
KEPT_BITS = 11

_DROPPED = 23 - KEPT_BITS
_HALF = np.uint32(1 << (_DROPPED - 1))
_MASK = np.uint32((0xFFFFFFFF >> _DROPPED) << _DROPPED)


def quantised(values: np.ndarray) -> np.ndarray:
    """A float32 copy of finite ``values`` with each mantissa rounded to :data:`KEPT_BITS`
    bits (halves away from zero)."""
    bits = np.array(values, np.float32).view(np.uint32)
    return ((bits + _HALF) & _MASK).view(np.float32)


def on_scale(values: np.ndarray, scale: np.ndarray, bits: int = 20) -> np.ndarray:
    """``values`` rounded to multiples of ``scale * 2**-bits`` (``scale`` broadcast against
    them; 0 where it is not positive): for quantities whose error is relative to another's
    size, such as the small eigenvalues of a covariance, whose error is relative to its
    trace."""
    step = np.asarray(scale, np.float64) * 2.0**-bits
    safe = np.where(step > 0, step, 1.0)
    return np.where(step > 0, np.round(np.asarray(values, np.float64) / safe) * safe, 0.0)
