"""Orientation maps of vertical structures from the bird's-eye view (thesis 5.3.2-5.3.3).

Under the thesis's assumptions (central camera, optical axis along the floor normal, a
Manhattan world) lines on the floor plane (floor-wall boundaries, skirtings, wall bases) are
straight in the bird's-eye view, and the wall above a boundary line faces the direction
perpendicular to it. The steps:

1. ``birdseye``: the omni image (or the floor mask) resampled on the floor plane
   (:func:`omnideep.geometry.birdseye.birdseye_grid`);
2. ``segments``: Canny edges and straight segments (OpenCV's probabilistic Hough transform
   stands in for contour following + split-and-merge);
3. ``dominant_directions``: RANSAC for the two orthogonal horizontal vanishing directions
   (the vanishing points at infinity of the floor plane): a hypothesis is one segment's
   direction together with its orthogonal, its support the length of segments within
   ``tolerance`` of either; each inlier is snapped to its family's direction;
4. ``radial_extension``: each snapped segment is sampled and extended along the rays from
   the robot at a fixed angular resolution: the azimuth bin gets the layout class of the wall
   the nearest segment belongs to (plane-x if the wall's normal is closer to the robot's x
   axis, plane-y otherwise);
5. ``fill``: bins without a segment take the class of the nearest labelled bin around the
   circle (the marker-based flooding of the thesis in one dimension: azimuth), and the map
   is averaged over superpixels by the caller.

Azimuths follow docs/CONVENTIONS.md: 0 forward, counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "BirdsEye",
    "segments",
    "dominant_directions",
    "segment_classes",
    "radial_extension",
    "fill_circular",
    "pixel_azimuth_bins",
]

PLANE_X, PLANE_Y = 0, 1
_NONE = -1


class BirdsEye:
    """The bird's-eye resampling of omni images (numpy / OpenCV, no torch at run time).

    Args:
        camera: omni camera dict (``camera_from_dict``).
        camera_height: mirror viewpoint height above the floor, metres.
        size: ``(rows, cols)`` cells.
        resolution: metres per cell.
    """

    def __init__(self, camera: dict, camera_height: float, *, size: tuple[int, int] = (128, 128), resolution: float = 0.05) -> None:
        from omnideep.geometry.birdseye import birdseye_grid
        from omnideep.geometry.camera import camera_from_dict

        map_uv, valid = birdseye_grid(camera_from_dict(camera), camera_height=float(camera_height), size=size, resolution=resolution)
        self.map_u = map_uv[..., 0].numpy().astype(np.float32)
        self.map_v = map_uv[..., 1].numpy().astype(np.float32)
        self.valid = valid.numpy()
        self.size, self.resolution = (int(size[0]), int(size[1])), float(resolution)

    def warp(self, image: np.ndarray, *, nearest: bool = False) -> np.ndarray:
        """``image (H, W[, C])`` resampled on the floor grid; 0 where the floor is not seen."""
        import cv2

        out = cv2.remap(image, self.map_u, self.map_v, cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR, borderValue=0)
        out[~self.valid] = 0
        return out

    def robot_xy(self, rows: np.ndarray, cols: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Robot-frame floor coordinates (metres) of bird's-eye cell positions."""
        h, w = self.size
        return ((h - 1) / 2 - rows) * self.resolution, ((w - 1) / 2 - cols) * self.resolution


def segments(edges: np.ndarray, *, min_length: int = 12, max_gap: int = 3, threshold: int = 15) -> np.ndarray:
    """Straight segments ``(N, 4)`` ``(col0, row0, col1, row1)`` float64 of a binary edge image."""
    import cv2

    lines = cv2.HoughLinesP(edges.astype(np.uint8) * 255 if edges.dtype == bool else edges, 1, np.pi / 180, threshold,
                            minLineLength=min_length, maxLineGap=max_gap)
    return np.zeros((0, 4)) if lines is None else lines.reshape(-1, 4).astype(np.float64)


def _robot_directions(segs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Angle (radians, robot frame, folded to [0, pi/2)) and length (cells) of segments."""
    d_col, d_row = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
    dx, dy = -d_row, -d_col  # rows grow backwards, columns grow to the right
    return np.mod(np.arctan2(dy, dx), math.pi / 2), np.hypot(dx, dy)


def _fold_diff(a: np.ndarray, b: float) -> np.ndarray:
    d = np.mod(a - b, math.pi / 2)
    return np.minimum(d, math.pi / 2 - d)


def dominant_directions(segs: np.ndarray, *, tolerance_deg: float = 5.0, iterations: int = 50, seed: int = 0) -> tuple[float | None, np.ndarray]:
    """Orthogonal dominant directions by RANSAC (step 3 of the module docstring).

    Returns:
        ``(alpha, inliers)``: the direction of one family in ``[0, pi/2)`` radians, robot frame
        (the other is ``alpha + pi/2``), or ``None`` without segments; ``inliers (N,)`` bool.
    """
    if len(segs) == 0:
        return None, np.zeros(0, bool)
    angle, length = _robot_directions(segs)
    tol = math.radians(tolerance_deg)
    rng = np.random.default_rng(seed)
    candidates = rng.choice(len(segs), min(iterations, len(segs)), replace=False)
    support = [float(length[_fold_diff(angle, angle[k]) < tol].sum()) for k in candidates]
    best = int(candidates[int(np.argmax(support))])
    inliers = _fold_diff(angle, angle[best]) < tol
    # Refine: length-weighted circular mean of the inliers' folded angles (period pi/2).
    z = (length[inliers] * np.exp(4j * angle[inliers])).sum()
    alpha = float(np.mod(np.angle(z) / 4, math.pi / 2))
    return alpha, _fold_diff(angle, alpha) < tol


def segment_classes(segs: np.ndarray, alpha: float) -> np.ndarray:
    """Layout class of the wall behind each segment after snapping it to ``alpha`` or
    ``alpha + pi/2``: plane-x (0) if the wall normal is nearer the robot's x axis, else plane-y (1)."""
    d_col, d_row = segs[:, 2] - segs[:, 0], segs[:, 3] - segs[:, 1]
    theta = np.arctan2(-d_col, -d_row)  # robot-frame direction angle
    snapped = alpha + np.round((theta - alpha) / (math.pi / 2)) * (math.pi / 2)
    # Direction d = (cos, sin); the normal is perpendicular: |n_x| = |sin|, |n_y| = |cos|.
    return np.where(np.abs(np.sin(snapped)) >= np.abs(np.cos(snapped)), PLANE_X, PLANE_Y).astype(np.int64)


def radial_extension(segs: np.ndarray, classes: np.ndarray, birdseye: BirdsEye, *, bins: int = 360) -> np.ndarray:
    """``(bins,)`` class of the nearest segment along each azimuth bin (-1 where none).

    Segments are sampled every half cell; bin ``b`` covers azimuths
    ``[-pi + 2 pi b / bins, -pi + 2 pi (b + 1) / bins)``.
    """
    out = np.full(bins, _NONE, np.int64)
    if len(segs) == 0:
        return out
    rows, cols, cls = [], [], []
    for (c0, r0, c1, r1), c in zip(segs, classes, strict=True):
        t = np.linspace(0.0, 1.0, max(int(2 * math.hypot(c1 - c0, r1 - r0)), 2))
        rows.append(r0 + t * (r1 - r0))
        cols.append(c0 + t * (c1 - c0))
        cls.append(np.full(len(t), c))
    x, y = birdseye.robot_xy(np.concatenate(rows), np.concatenate(cols))
    b = np.minimum(((np.arctan2(y, x) + math.pi) / (2 * math.pi) * bins).astype(np.int64), bins - 1)
    order = np.lexsort((np.hypot(x, y), b))  # by bin, nearest first
    first = np.r_[True, b[order][1:] != b[order][:-1]]
    out[b[order][first]] = np.concatenate(cls)[order][first]
    return out


def fill_circular(labels: np.ndarray) -> np.ndarray:
    """Bins of ``-1`` take the label of the circularly nearest labelled bin (all stay -1 if none)."""
    labels = np.asarray(labels)
    known = np.flatnonzero(labels >= 0)
    if len(known) == 0:
        return labels.copy()
    n = len(labels)
    idx = np.arange(n)
    d = np.abs(idx[:, None] - known[None, :])
    d = np.minimum(d, n - d)
    return labels[known[np.argmin(d, axis=1)]]


def pixel_azimuth_bins(shape: tuple[int, int], cx: float, cy: float, bins: int = 360) -> np.ndarray:
    """``(H, W)`` azimuth bin of every omni pixel (``phi = atan2(-(u - cx), -(v - cy))``)."""
    v, u = np.mgrid[0 : shape[0], 0 : shape[1]]
    phi = np.arctan2(-(u - cx), -(v - cy))
    return np.minimum(((phi + math.pi) / (2 * math.pi) * bins).astype(np.int64), bins - 1)
