"""Fixed-width sliding windows over the polar panorama (thesis 7.5).

The omni image is unwarped into a polar panorama (:class:`~omnideep.geometry.panorama.PolarPanoramaWarp`)
so that doors, whose bounding box is upright there, can be searched with a non-rotation-
invariant descriptor; a window of fixed width slides over every column (azimuth wraps), and
window ``j`` is centred on panorama column ``j``.

:func:`window_hog_pyramids` computes the three-level spatial-pyramid HOG of every window at
once: the same numbers as
:func:`~omnideep.baselines.features.gradient.hog_pyramid` on each window cut out.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["omni_to_panorama", "window_hog_pyramids", "window_slices", "PanoramaConfig"]


class PanoramaConfig:
    """Panorama size and elevation band of the door detector.

    Args:
        height, width: panorama size, cells (``width`` = azimuth bins of the output).
        elevation_min_deg, elevation_max_deg: elevation band, degrees.
    """

    def __init__(self, height: int = 64, width: int = 256, elevation_min_deg: float = -40.0, elevation_max_deg: float = 25.0) -> None:
        if height < 4 or width < 8:
            raise ValueError(f"panorama must be at least 4 x 8 cells, got {height} x {width}")
        self.height, self.width = int(height), int(width)
        self.elevation_min_deg, self.elevation_max_deg = float(elevation_min_deg), float(elevation_max_deg)

    def warp(self, camera: dict):
        from omnideep.geometry.camera import camera_from_dict
        from omnideep.geometry.panorama import PolarPanoramaWarp

        return PolarPanoramaWarp(
            camera_from_dict(camera), height=self.height, width=self.width,
            elevation_min=math.radians(self.elevation_min_deg), elevation_max=math.radians(self.elevation_max_deg),
        )


def omni_to_panorama(rgb: np.ndarray, warp) -> np.ndarray:
    """``(H_p, W_p, 3)`` uint8 panorama of an ``(H, W, 3)`` uint8 omni image."""
    import torch

    x = torch.from_numpy(np.ascontiguousarray(rgb)).permute(2, 0, 1)[None].float()
    with torch.no_grad():
        p = warp(x)[0].permute(1, 2, 0).clamp(0, 255).round().to(torch.uint8).numpy()
    return p


def window_slices(width: int, window: int) -> np.ndarray:
    """``(W_p, window)`` panorama columns of each window (centred, wrapping)."""
    start = np.arange(width) - window // 2
    return (start[:, None] + np.arange(window)[None, :]) % width


def window_hog_pyramids(gray: np.ndarray, *, window: int, levels: int = 3, bins: int = 9) -> np.ndarray:
    """Spatial-pyramid HOG of every window of a panorama.

    Args:
        gray: ``(H_p, W_p)`` grey panorama.
        window: window width, columns (a multiple of ``2^(levels-1)``).

    Returns:
        ``(W_p, bins * sum(4^l))`` float64: row ``j`` is
        ``hog_pyramid(window centred on column j)``.
    """
    g = np.asarray(gray, np.float64)
    h, w = g.shape
    n_max = 2 ** (levels - 1)
    if window % n_max or window > w:
        raise ValueError(f"window {window} must be a multiple of {n_max} and <= panorama width {w}")
    cols = window_slices(w, window)
    # Each window's gradients from its own cut-out (edges replicated), as hog_pyramid does.
    stacked = g[:, cols]  # (H, W_p, window)
    p = np.pad(stacked, ((1, 1), (0, 0), (1, 1)), mode="edge")
    gx = p[1:-1, :, 2:] - p[1:-1, :, :-2]
    gy = p[2:, :, 1:-1] - p[:-2, :, 1:-1]
    mag = np.hypot(gx, gy)
    b = np.minimum((np.mod(np.arctan2(gy, gx), math.pi) / math.pi * bins).astype(np.int64), bins - 1)
    onehot = np.zeros(mag.shape + (bins,))
    np.put_along_axis(onehot, b[..., None], mag[..., None], axis=-1)
    parts = []
    for level in range(levels):
        n = 2**level
        ri = np.minimum(np.arange(h) * n // h, n - 1)
        ci = np.minimum(np.arange(window) * n // window, n - 1)
        hist = np.zeros((w, n, n, bins))
        for r in range(n):
            band = onehot[ri == r].sum(axis=0)  # (W_p, window, bins)
            for c in range(n):
                hist[:, r, c] = band[:, ci == c].sum(axis=1)
        hist = hist.reshape(w, n * n, bins)
        hist = hist / np.sqrt((hist**2).sum(axis=2, keepdims=True) + 1e-12)
        parts.append(hist.reshape(w, -1))
    return np.concatenate(parts, axis=1)

