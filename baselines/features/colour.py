"""Colour features: joint colour histograms (thesis 6.4.3) and hue-saturation backprojection (4.4.2).

Colour spaces are OpenCV's 8-bit conversions of RGB input: HSV with hue 0..179 and
saturation/value 0..255; L*a*b* with every channel scaled to 0..255.
"""

from __future__ import annotations

import numpy as np

__all__ = ["COLOUR_HISTOGRAMS", "colour_histogram", "to_space", "hs_model", "hs_backprojection"]

#: Bins per channel of the thesis's joint histograms: RGB 8x8x8, HSV 10x10x5, L*a*b* 5x10x10.
COLOUR_HISTOGRAMS: dict[str, tuple[int, int, int]] = {
    "rgb": (8, 8, 8),
    "hsv": (10, 10, 5),
    "lab": (5, 10, 10),
}
_RANGES = {"rgb": (256, 256, 256), "hsv": (180, 256, 256), "lab": (256, 256, 256)}
_HS_BINS = (30, 32)


def to_space(rgb: np.ndarray, space: str) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB image in ``space`` (``rgb``, ``hsv`` or ``lab``), uint8."""
    import cv2

    rgb = np.ascontiguousarray(rgb, np.uint8)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got shape {rgb.shape}")
    if space == "rgb":
        return rgb
    if space == "hsv":
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    if space == "lab":
        return cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    raise ValueError(f"unknown colour space {space!r} (known: {sorted(COLOUR_HISTOGRAMS)})")


def colour_histogram(rgb: np.ndarray, mask: np.ndarray | None = None, *, space: str = "rgb") -> np.ndarray:
    """Joint colour histogram of the pixels in ``mask``, normalised to sum 1.

    Returns:
        ``(prod(COLOUR_HISTOGRAMS[space]),)`` float64.
    """
    if space not in COLOUR_HISTOGRAMS:
        raise ValueError(f"unknown colour space {space!r} (known: {sorted(COLOUR_HISTOGRAMS)})")
    img = to_space(rgb, space).reshape(-1, 3).astype(np.int64)
    if mask is not None:
        img = img[np.asarray(mask, bool).ravel()]
    bins = COLOUR_HISTOGRAMS[space]
    idx = np.zeros(len(img), np.int64)
    for c in range(3):
        idx = idx * bins[c] + np.minimum(img[:, c] * bins[c] // _RANGES[space][c], bins[c] - 1)
    h = np.bincount(idx, minlength=int(np.prod(bins))).astype(np.float64)
    return h / max(h.sum(), 1.0)


def hs_model(hsv: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """2D hue-saturation histogram ``(30, 32)`` float32 of the pixels in ``mask``, max 1."""
    import cv2

    hist = cv2.calcHist([hsv], [0, 1], mask.astype(np.uint8), list(_HS_BINS), [0, 180, 0, 256])
    return hist / max(float(hist.max()), 1e-9)


def hs_backprojection(hsv: np.ndarray, model: np.ndarray) -> np.ndarray:
    """Similarity ``(H, W)`` float32 in [0, 1] of every pixel's hue-saturation to ``model``."""
    import cv2

    return cv2.calcBackProject([hsv], [0, 1], model.astype(np.float32), [0, 180, 0, 256], scale=1.0)
