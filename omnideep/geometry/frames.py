"""Rigid frames of the robot rig (see docs/CONVENTIONS.md).

* robot frame (REP-103 ``base_footprint``): origin on the floor under the wheel-axis centre,
  ``x`` forward, ``y`` left, ``z`` up, metres;
* omni camera frame: origin at the mirror's single effective viewpoint, ``z`` along the
  optical axis pointing *down* to the floor, ``x`` along image columns (robot right), ``y``
  along image rows (robot backward). So in an omni image the robot's forward direction is
  up, its left is left, and azimuth grows counter-clockwise on screen like a map.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch

from omnideep.geometry.camera import CameraModel, check_last_dim, pixel_grid

__all__ = [
    "R_CAMERA_FROM_ROBOT",
    "robot_to_omni_camera",
    "omni_camera_to_robot",
    "azimuth_of_pixel",
    "yaw_matrix",
    "annulus_rays",
]

#: Rotation taking robot-frame vectors to omni-camera-frame vectors (a proper rotation).
R_CAMERA_FROM_ROBOT = torch.tensor(
    [[0.0, -1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, -1.0]], dtype=torch.float64
)


def robot_to_omni_camera(points: torch.Tensor, camera_height: float) -> torch.Tensor:
    """Robot-frame points ``(..., 3)`` (metres) to omni-camera-frame points ``(..., 3)``.

    Args:
        points: points in the robot frame, metres.
        camera_height: height of the effective viewpoint above the floor, metres; the
            viewpoint is on the robot's ``z`` axis.
    """
    check_last_dim(points, 3, "points")
    x, y, z = points.unbind(-1)
    return torch.stack([-y, -x, camera_height - z], dim=-1)


def omni_camera_to_robot(points: torch.Tensor, camera_height: float) -> torch.Tensor:
    """Inverse of :func:`robot_to_omni_camera` (also maps rays if ``camera_height = 0``)."""
    check_last_dim(points, 3, "points")
    xc, yc, zc = points.unbind(-1)
    return torch.stack([-yc, -xc, camera_height - zc], dim=-1)


def azimuth_of_pixel(pixels: torch.Tensor, cx: float, cy: float) -> torch.Tensor:
    """Robot azimuth (radians, 0 = forward, counter-clockwise, in ``(-pi, pi]``) of pixels ``(..., 2)``.

    Exact for any camera whose radial lines through ``(cx, cy)`` are vertical planes (every
    central catadioptric camera aligned with the floor normal).
    """
    check_last_dim(pixels, 2, "pixels")
    du = pixels[..., 0] - cx
    dv = pixels[..., 1] - cy
    return torch.atan2(-du, -dv)


def yaw_matrix(yaw: float) -> torch.Tensor:
    """``(3, 3)`` rotation about ``z`` by ``yaw`` radians (counter-clockwise seen from above)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return torch.tensor([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=torch.float64)


@functools.lru_cache(maxsize=8)
def annulus_rays(camera: CameraModel) -> tuple[np.ndarray, np.ndarray]:
    """Unit rays of every pixel of an omni ``camera`` in the robot frame (cached per camera).

    Returns:
        ``rays (H, W, 3)`` float32 (zeros where invalid) and ``valid (H, W)`` bool: inside the
        camera's annulus with a finite ray.
    """
    pixels = pixel_grid(camera.height, camera.width, dtype=torch.float64)
    valid = camera.valid_pixels(pixels)
    rays = omni_camera_to_robot(camera.unproject(pixels), 0.0).numpy()
    ok = valid.numpy() & np.isfinite(rays).all(axis=-1)
    rays = np.where(ok[..., None], rays, 0.0).astype(np.float32)
    rays.setflags(write=False)
    ok.setflags(write=False)
    return rays, ok
