"""Labelled robot-frame points into the omni image: projection and dense splatting.

:func:`project_to_omni` maps robot-frame points through the rig's frames
(:func:`omnideep.geometry.frames.robot_to_omni_camera`) and the omni camera model;
:func:`splat` turns the sparse projected labels into dense per-pixel labels: every omni
pixel within ``radius_px`` of projected points takes the label of the nearest one among the
points in front (a z-buffer on the range from the omni viewpoint, so a near surface hides a
far one that lands on the same pixels); pixels without a point stay unknown (``IGNORE``).
"""

from __future__ import annotations

import numpy as np
import torch

from omnideep.classes import IGNORE
from omnideep.geometry.camera import CameraModel
from omnideep.geometry.frames import robot_to_omni_camera

__all__ = ["project_to_omni", "omni_range", "splat"]


def _check_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points_robot must have shape (N, 3), got {points.shape}")
    return points


def project_to_omni(
    points_robot: np.ndarray, camera: CameraModel, camera_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Project robot-frame points into the omni image.

    Args:
        points_robot: ``(N, 3)`` metres, robot frame.
        camera: the omni camera model.
        camera_height: height of the omni viewpoint above the floor, metres.

    Returns:
        ``pixels`` ``(N, 2)`` float64 ``(u, v)`` and ``valid`` ``(N,)`` bool (the camera
        images the point inside its annulus).
    """
    points = torch.from_numpy(_check_points(points_robot))
    pixels, valid = camera.project(robot_to_omni_camera(points, camera_height))
    return pixels.numpy(), valid.numpy().astype(bool)


def omni_range(points_robot: np.ndarray, camera_height: float) -> np.ndarray:
    """``(N,)`` distance in metres of robot-frame points from the omni viewpoint."""
    points = _check_points(points_robot)
    return np.linalg.norm(points - np.array([0.0, 0.0, camera_height]), axis=1)


def splat(
    pixels: np.ndarray,
    values: np.ndarray,
    confidence: np.ndarray,
    shape: tuple[int, int],
    *,
    radius_px: float = 1.0,
    ranges: np.ndarray | None = None,
    range_tolerance: float = 0.05,
    range_tolerance_rel: float = 0.05,
    fill: int = IGNORE,
) -> tuple[np.ndarray, np.ndarray]:
    """Dense labels from labelled points projected into an image.

    Steps: (1) each point offers its label to the pixels whose centres lie within
    ``radius_px`` of it; (2) z-buffer: at each pixel only the offers from points within
    ``range_tolerance + range_tolerance_rel * r_min`` of the nearest offer's range ``r_min``
    survive (the surface in front; the tolerance absorbs the depth noise along one surface);
    (3) the surviving offer nearest to the pixel centre gives the pixel its labels and
    confidence.

    Args:
        pixels: ``(N, 2)`` ``(u, v)`` of the points (only valid ones: filter first).
        values: ``(N,)`` or ``(N, C)`` integer labels of the points (``IGNORE`` points are
            splatted too: an unknown near surface still hides what is behind it).
        confidence: ``(N,)`` float in ``[0, 1]``.
        shape: ``(H, W)`` of the image.
        radius_px: splat radius, pixels (>= 0.5 covers the pixel under each point).
        ranges: ``(N,)`` distance of each point from the viewpoint, metres; ``None``
            disables the z-buffer.
        range_tolerance, range_tolerance_rel: the z-buffer's tolerance, metres and a fraction.
        fill: label of pixels without a point.

    Returns:
        ``labels`` ``(H, W)`` or ``(H, W, C)`` uint8 (``fill`` where no point lands) and
        ``confidence`` ``(H, W)`` float32 (0 there, and wherever the label is ``IGNORE``
        in the first channel).
    """
    pixels = np.asarray(pixels, np.float64)
    values = np.asarray(values)
    confidence = np.asarray(confidence, np.float32)
    n = len(pixels)
    if pixels.ndim != 2 or pixels.shape[1] != 2:
        raise ValueError(f"pixels must have shape (N, 2), got {pixels.shape}")
    squeeze = values.ndim == 1
    values2 = values[:, None] if squeeze else values
    if values2.ndim != 2 or len(values2) != n:
        raise ValueError(f"values must have shape ({n},) or ({n}, C), got {values.shape}")
    if confidence.shape != (n,):
        raise ValueError(f"confidence must have shape ({n},), got {confidence.shape}")
    if ranges is not None and np.shape(ranges) != (n,):
        raise ValueError(f"ranges must have shape ({n},), got {np.shape(ranges)}")
    if radius_px < 0:
        raise ValueError(f"radius_px must be >= 0, got {radius_px}")
    h, w = shape
    c = values2.shape[1]
    out = np.full((h * w, c), fill, np.uint8)
    conf = np.zeros(h * w, np.float32)
    if n:
        # Step 1: offers to the pixels within the radius.
        r = int(np.ceil(radius_px))
        du, dv = np.meshgrid(np.arange(-r, r + 1), np.arange(-r, r + 1))
        base_u, base_v = (
            np.rint(pixels[:, 0]).astype(np.int64),
            np.rint(pixels[:, 1]).astype(np.int64),
        )
        tu = (base_u[:, None] + du.reshape(1, -1)).reshape(-1)
        tv = (base_v[:, None] + dv.reshape(1, -1)).reshape(-1)
        src = np.repeat(np.arange(n), du.size)
        d2 = (tu - pixels[src, 0]) ** 2 + (tv - pixels[src, 1]) ** 2
        keep = (d2 <= radius_px**2) & (tu >= 0) & (tu < w) & (tv >= 0) & (tv < h)
        src, d2, lin = src[keep], d2[keep], (tv * w + tu)[keep]
        # Step 2: z-buffer on the range.
        if ranges is not None and len(src):
            rng_ = np.asarray(ranges, np.float64)[src]
            order = np.lexsort((rng_, lin))
            first = np.r_[True, lin[order][1:] != lin[order][:-1]]
            rmin_at = np.empty(h * w)
            rmin_at[lin[order][first]] = rng_[order][first]
            front = rng_ <= rmin_at[lin] * (1 + range_tolerance_rel) + range_tolerance
            src, d2, lin = src[front], d2[front], lin[front]
        # Step 3: the nearest surviving offer wins.
        order = np.lexsort((d2, lin))
        first = np.r_[True, lin[order][1:] != lin[order][:-1]] if len(order) else np.zeros(0, bool)
        win_pix, win_src = lin[order][first], src[order][first]
        out[win_pix] = values2[win_src]
        conf[win_pix] = confidence[win_src]
        conf[out[:, 0] == IGNORE] = 0.0
    labels = out.reshape(h, w, c)
    return (labels[..., 0] if squeeze else labels), conf.reshape(h, w)
