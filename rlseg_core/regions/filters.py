"""Image filters whose results do not depend on the processor.

OpenCV picks its filter kernels by the instruction sets of the processor at run time (SSE,
AVX2, FMA, AVX-512), and their float32 results differ in the last bits between processors;
a region's histogram of the responses then moves a pixel between bins, and the models trained
on the features differ (``benchmarks/fingerprints.py`` finds this). These filters compute in
float64 with :mod:`scipy.ndimage`, whose loops are the same on every x86-64 processor, and
match OpenCV's ``GaussianBlur(image, (0, 0), sigma)`` and ``Sobel(image, CV_32F, dx, dy, 3)``
(kernel size and mirrored border) up to rounding.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

#: Border handling of OpenCV's default (``BORDER_REFLECT_101``: ``dcb|abcd|cba``).
BORDER = "mirror"


def gaussian_radius(sigma: float) -> int:
    """The half-width of OpenCV's Gaussian kernel for ``sigma`` (its ``ksize`` of a float
    image: ``round(8 sigma + 1)``, made odd)."""
    return (int(np.floor(8.0 * sigma + 1.5)) | 1) // 2


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """``image`` (``(H, W)`` or ``(H, W, C)``) smoothed by a Gaussian of ``sigma`` pixels over
    its two image axes, float32."""
    sigmas = (sigma, sigma) + (0.0,) * (image.ndim - 2)
    blurred = ndimage.gaussian_filter(
        np.asarray(image, np.float64), sigmas, mode=BORDER, radius=gaussian_radius(sigma)
    )
    return blurred.astype(np.float32)


def sobel(image: np.ndarray, axis: int) -> np.ndarray:
    """The 3x3 Sobel derivative of an ``(H, W)`` image along ``axis`` (1: x, 0: y), float32."""
    return ndimage.sobel(np.asarray(image, np.float64), axis=axis, mode=BORDER).astype(np.float32)
