"""Colour-space conversions shared by superpixelizers and feature blocks (OpenCV, float32)."""

import cv2
import numpy as np


def to_lab(rgb: np.ndarray) -> np.ndarray:
    """CIE Lab of a uint8 RGB image, float32 (L in 0..100)."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2Lab)


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """HSV of a uint8 RGB image, float32 with H in 0..360 and S, V in 0..1."""
    return cv2.cvtColor(rgb.astype(np.float32) / 255.0, cv2.COLOR_RGB2HSV)
