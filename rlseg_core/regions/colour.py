"""Colour-space conversions shared by superpixelizers and feature blocks, float32."""

import cv2
import numpy as np

#: OpenCV's guard against dividing by zero in its HSV conversion.
_EPSILON = np.float32(np.finfo(np.float32).eps)


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIE Lab of a uint8 RGB image, float32 (L in 0..100)."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """HSV of a uint8 RGB image, float32 with H in 0..360 and S, V in 0..1.

    OpenCV's formula (``COLOR_RGB2HSV`` of a float image), in NumPy's elementwise arithmetic:
    OpenCV's own kernels differ in the last bits between processors, which moves pixels
    between hue bins.
    """
    scaled = rgb.astype(np.float32) / np.float32(255.0)
    r, g, b = scaled[..., 0], scaled[..., 1], scaled[..., 2]
    value = np.maximum(np.maximum(r, g), b)
    spread = value - np.minimum(np.minimum(r, g), b)
    saturation = spread / (np.abs(value) + _EPSILON)
    step = np.float32(60.0) / (spread + _EPSILON)
    hue = np.where(
        value == r,
        (g - b) * step,
        np.where(
            value == g, (b - r) * step + np.float32(120.0), (r - g) * step + np.float32(240.0)
        ),
    )
    hue = np.where(hue < 0, hue + np.float32(360.0), hue)
    return np.stack([hue, saturation, value], axis=-1).astype(np.float32)
