"""Line features of the omni view (thesis 2.3.2, "Segmentation Based on Lines").

Named steps:

1. **edges**: Canny (OpenCV) on the grey image, inside the annulus;
2. **contours**: edge linking by contour following (``cv2.findContours``);
3. **split**: each contour approximated by straight segments, recursively split at the
   point of largest deviation (Douglas-Peucker, ``cv2.approxPolyDP``);
4. **classify**: a segment whose direction is within ``radial_tol`` of the radial direction
   through its midpoint is *vertical* (vertical world lines are radial in the omni image),
   one within ``radial_tol`` of the tangential direction is *horizontal*; other and short
   segments are discarded;
5. **features** per pixel, on a polar grid of ``azimuth_bins`` around the mirror centre:
   (a) *behind a horizontal line*: a horizontal line crosses the pixel's azimuth closer to
   the centre than the pixel; (b) *horizontal line present*: one crosses the pixel's
   azimuth at all (the line from the image centre through the pixel meets one); (c) *behind
   a vertical line*: a vertical line at the pixel's azimuth starts closer to the centre;
   (d) *transversal distance to the closest vertical line*: arc length in pixels at the
   pixel's radius to the nearest azimuth bin holding a vertical line (capped).
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

__all__ = ["LineConfig", "Segments", "line_segments", "line_features", "LINE_FEATURES"]

#: Names of the four line features (columns of :func:`line_features`).
LINE_FEATURES = ("behind_horizontal", "horizontal_present", "behind_vertical", "vertical_distance")


@dataclass(frozen=True)
class LineConfig:
    """Settings of the line features.

    Attributes:
        canny_low, canny_high: Canny hysteresis thresholds (grey levels).
        epsilon_px: split tolerance of the line fit, pixels.
        min_length_px: shorter segments are discarded, pixels.
        radial_tol_deg: angle to the radial (vertical) or tangential (horizontal) direction
            within which a segment is classified, degrees.
        azimuth_bins: polar resolution of the features.
        max_distance_px: cap of feature (d), pixels.
    """

    canny_low: int = 50
    canny_high: int = 130
    epsilon_px: float = 2.0
    min_length_px: float = 8.0
    radial_tol_deg: float = 15.0
    azimuth_bins: int = 360
    max_distance_px: float = 40.0


@dataclass
class Segments:
    """Classified segments: ``(N, 4)`` float rows ``(u0, v0, u1, v1)``."""

    vertical: np.ndarray
    horizontal: np.ndarray


def line_segments(rgb: np.ndarray, valid: np.ndarray, cx: float, cy: float, config: LineConfig = LineConfig()) -> Segments:
    """Steps 1-4: vertical and horizontal segments of an ``(H, W, 3)`` uint8 image."""
    grey = cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2GRAY)
    edges = cv2.Canny(grey, config.canny_low, config.canny_high)
    # Drop the annulus rims themselves (image border of the mirror is a strong edge).
    inner = cv2.erode(valid.astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
    edges[~inner] = 0
    contours, _ = cv2.findContours(edges, cv2.RETR_LIST, cv2.CHAIN_APPROX_NONE)
    vertical, horizontal = [], []
    cos_tol = np.cos(np.radians(config.radial_tol_deg))
    for contour in contours:
        if len(contour) < config.min_length_px:
            continue
        poly = cv2.approxPolyDP(contour, config.epsilon_px, False)[:, 0, :].astype(np.float64)
        for p0, p1 in zip(poly[:-1], poly[1:], strict=True):
            d = p1 - p0
            length = float(np.hypot(*d))
            if length < config.min_length_px:
                continue
            mid = (p0 + p1) / 2 - (cx, cy)
            rn = float(np.hypot(*mid))
            if rn < 1e-6:
                continue
            c = abs(float(d @ mid)) / (length * rn)  # |cos| of the angle to the radial direction
            if c >= cos_tol:
                vertical.append((*p0, *p1))
            elif np.sqrt(max(0.0, 1 - c * c)) >= cos_tol:
                horizontal.append((*p0, *p1))
    as_array = lambda rows: np.asarray(rows, np.float64).reshape(-1, 4)  # noqa: E731
    return Segments(vertical=as_array(vertical), horizontal=as_array(horizontal))


def _polar_min_radius(segments: np.ndarray, cx: float, cy: float, bins: int) -> np.ndarray:
    """Per azimuth bin the smallest radius of any segment point there (``inf`` if none)."""
    out = np.full(bins, np.inf)
    for u0, v0, u1, v1 in segments:
        n = int(max(2, np.ceil(np.hypot(u1 - u0, v1 - v0))) + 1)
        t = np.linspace(0, 1, n)
        du = u0 + t * (u1 - u0) - cx
        dv = v0 + t * (v1 - v0) - cy
        a = ((np.arctan2(-du, -dv) + np.pi) / (2 * np.pi) * bins).astype(np.int64) % bins
        np.minimum.at(out, a, np.hypot(du, dv))
    return out


def line_features(
    segments: Segments, radius: np.ndarray, cx: float, cy: float, config: LineConfig = LineConfig()
) -> np.ndarray:
    """Step 5: the four line features of every pixel.

    Args:
        segments: :func:`line_segments`.
        radius: ``(H, W)`` pixel radius about ``(cx, cy)``.

    Returns:
        ``(H, W, 4)`` float32 in the order of :data:`LINE_FEATURES` ((a)-(c) are 0/1).
    """
    h, w = radius.shape
    bins = config.azimuth_bins
    vv, uu = np.mgrid[0:h, 0:w]
    pix_bin = ((np.arctan2(-(uu - cx), -(vv - cy)) + np.pi) / (2 * np.pi) * bins).astype(np.int64) % bins
    hmin = _polar_min_radius(segments.horizontal, cx, cy, bins)
    vmin = _polar_min_radius(segments.vertical, cx, cy, bins)
    feats = np.zeros((h, w, 4), np.float32)
    feats[..., 0] = radius > hmin[pix_bin]
    feats[..., 1] = np.isfinite(hmin)[pix_bin]
    feats[..., 2] = radius >= vmin[pix_bin]
    # Angular distance (bins) to the nearest bin with a vertical line, on the circle.
    has = np.flatnonzero(np.isfinite(vmin))
    if has.size:
        k = np.arange(bins)
        diff = np.abs(k[:, None] - has[None, :])
        dist_bins = np.minimum(diff, bins - diff).min(axis=1)
        arc = dist_bins[pix_bin] * (2 * np.pi / bins) * radius
        feats[..., 3] = np.minimum(arc, config.max_distance_px)
    else:
        feats[..., 3] = config.max_distance_px
    return feats
