"""Omni image <-> polar panorama (azimuth x elevation band), for any camera model.

Panorama axes (docs/CONVENTIONS.md): an ``(H_p, W_p)`` panorama's column ``j`` looks at robot
azimuth ``phi_j = pi - 2 pi (j + 0.5) / W_p`` (behind the robot at both edges, forward in the
middle, the robot's left left of the middle) and row ``i`` at elevation
``e_i = e_max - (e_max - e_min) (i + 0.5) / H_p`` (top row highest). Rays are built in the robot
frame and turned into the omni camera frame with :mod:`omnideep.geometry.frames`, so the
panorama needs only ray directions: it does not depend on the camera height.

The grid functions are differentiable (a camera whose parameters are tensors gives maps with
gradients); the modules hold constant maps as buffers.
"""

from __future__ import annotations

import math

import torch

from omnideep.geometry.camera import CameraModel, pixel_grid
from omnideep.geometry.frames import omni_camera_to_robot, robot_to_omni_camera
from omnideep.geometry.sampling import GridWarp

__all__ = [
    "PanoramaToOmniWarp",
    "PolarPanoramaWarp",
    "omni_from_panorama_grid",
    "panorama_angles",
    "panorama_grid",
    "panorama_pixel_of_angles",
]


def panorama_angles(
    *,
    height: int,
    width: int,
    elevation_min: float,
    elevation_max: float,
    dtype: torch.dtype = torch.float64,
    device: torch.device | None = None,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Azimuth and elevation of every panorama cell centre.

    Args:
        height, width: panorama size ``(H_p, W_p)`` in cells.
        elevation_min, elevation_max: elevation band, radians, ``-pi/2 <= min < max <= pi/2``.

    Returns:
        ``azimuth (H_p, W_p)`` and ``elevation (H_p, W_p)``, radians.
    """
    _check_band(height, width, elevation_min, elevation_max)
    j = torch.arange(width, dtype=dtype, device=device)
    i = torch.arange(height, dtype=dtype, device=device)
    azimuth = math.pi - 2.0 * math.pi * (j + 0.5) / width
    elevation = elevation_max - (elevation_max - elevation_min) * (i + 0.5) / height
    elevation, azimuth = torch.meshgrid(elevation, azimuth, indexing="ij")
    return azimuth, elevation


def panorama_pixel_of_angles(
    azimuth: torch.Tensor,
    elevation: torch.Tensor,
    *,
    height: int,
    width: int,
    elevation_min: float,
    elevation_max: float,
) -> torch.Tensor:
    """Panorama pixel ``(u, v) = (column, row)`` ``(..., 2)`` of robot azimuth/elevation ``(...)``.

    The inverse of :func:`panorama_angles`; azimuth is wrapped, so ``u`` lies in ``[-0.5, W_p - 0.5)``.
    """
    _check_band(height, width, elevation_min, elevation_max)
    # Wrap pi - azimuth into [0, 2 pi) so that u covers the panorama once.
    turn = torch.remainder(math.pi - azimuth, 2.0 * math.pi)
    u = turn * width / (2.0 * math.pi) - 0.5
    v = (elevation_max - elevation) * height / (elevation_max - elevation_min) - 0.5
    return torch.stack([u, v], dim=-1)


def panorama_grid(
    camera: CameraModel,
    *,
    height: int,
    width: int,
    elevation_min: float,
    elevation_max: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Omni pixels to sample for each panorama cell.

    Steps: (1) cell -> robot azimuth ``phi`` and elevation ``e``; (2) the robot-frame unit ray
    ``(cos e cos phi, cos e sin phi, sin e)``; (3) to the omni camera frame (a rotation:
    :func:`~omnideep.geometry.frames.robot_to_omni_camera` with zero height); (4)
    ``camera.project``.

    Args:
        camera: any camera model (UnifiedCamera, ScaramuzzaCamera, ...).
        height, width: panorama size ``(H_p, W_p)``.
        elevation_min, elevation_max: elevation band, radians (negative looks at the floor).

    Returns:
        ``map_uv (H_p, W_p, 2)`` omni pixels ``(u, v)`` (float64) and ``valid (H_p, W_p)``:
        the ray projects into the camera's useful annulus.
    """
    azimuth, elevation = panorama_angles(
        height=height, width=width, elevation_min=elevation_min, elevation_max=elevation_max
    )
    ce = torch.cos(elevation)
    rays_robot = torch.stack(
        [ce * torch.cos(azimuth), ce * torch.sin(azimuth), torch.sin(elevation)], dim=-1
    )
    rays_camera = robot_to_omni_camera(rays_robot, camera_height=0.0)
    return camera.project(rays_camera)


def omni_from_panorama_grid(
    camera: CameraModel,
    *,
    height: int,
    width: int,
    elevation_min: float,
    elevation_max: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Panorama pixels to sample for each omni pixel (the inverse warp).

    Steps: (1) omni pixel centres -> ``camera.unproject`` rays; (2) to the robot frame; (3) azimuth
    ``atan2(y, x)`` and elevation ``atan2(z, hypot(x, y))``; (4) panorama pixel by
    :func:`panorama_pixel_of_angles`.

    Args:
        camera: any camera model; the output has its size ``(camera.height, camera.width)``.
        height, width: panorama size ``(H_p, W_p)`` that will be sampled.
        elevation_min, elevation_max: the panorama's elevation band, radians.

    Returns:
        ``map_uv (H, W, 2)`` panorama pixels (float64; columns wrap, sample with
        ``wrap_columns=True``) and ``valid (H, W)``: the omni pixel is in the useful annulus and its
        elevation is inside the band.
    """
    pixels = pixel_grid(camera.height, camera.width, dtype=torch.float64)
    rays = omni_camera_to_robot(camera.unproject(pixels), camera_height=0.0)
    x, y, z = rays.unbind(-1)
    azimuth = torch.atan2(y, x)
    elevation = torch.atan2(z, torch.hypot(x, y))
    map_uv = panorama_pixel_of_angles(
        azimuth,
        elevation,
        height=height,
        width=width,
        elevation_min=elevation_min,
        elevation_max=elevation_max,
    )
    in_band = (elevation >= elevation_min) & (elevation <= elevation_max)
    return map_uv, camera.valid_pixels(pixels) & in_band


class PolarPanoramaWarp(GridWarp):
    """Omni image ``(B, C, H, W)`` -> polar panorama ``(B, C, H_p, W_p)``.

    Args:
        camera: the omni camera; inputs must be ``(camera.height, camera.width)``.
        height, width: panorama size.
        elevation_min, elevation_max: elevation band, radians.

    Buffers:
        grid ``(H_p, W_p, 2)`` (normalised omni positions; ``map_uv`` gives them in pixels);
        valid ``(H_p, W_p)`` (cells outside the annulus are 0).
    """

    def __init__(
        self,
        camera: CameraModel,
        *,
        height: int,
        width: int,
        elevation_min: float,
        elevation_max: float,
    ) -> None:
        map_uv, valid = panorama_grid(
            camera,
            height=height,
            width=width,
            elevation_min=elevation_min,
            elevation_max=elevation_max,
        )
        super().__init__(map_uv, valid, input_size=(camera.height, camera.width))


class PanoramaToOmniWarp(GridWarp):
    """Polar panorama ``(B, C, H_p, W_p)`` -> omni image ``(B, C, camera.height, camera.width)``.

    Columns wrap around (azimuth is periodic), so pixels behind the robot blend the panorama's
    first and last columns. Omni pixels outside the annulus or the elevation band are 0.

    Args:
        camera: the omni camera (gives the output size).
        height, width: size of the input panorama.
        elevation_min, elevation_max: its elevation band, radians.
    """

    def __init__(
        self,
        camera: CameraModel,
        *,
        height: int,
        width: int,
        elevation_min: float,
        elevation_max: float,
    ) -> None:
        map_uv, valid = omni_from_panorama_grid(
            camera,
            height=height,
            width=width,
            elevation_min=elevation_min,
            elevation_max=elevation_max,
        )
        super().__init__(map_uv, valid, input_size=(height, width), wrap_columns=True)


def _check_band(height: int, width: int, elevation_min: float, elevation_max: float) -> None:
    for name, value in (("height", height), ("width", width)):
        if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
            raise ValueError(f"panorama {name} must be a positive int, got {value!r}")
    half = math.pi / 2 + 1e-9
    if not -half <= elevation_min < elevation_max <= half:
        raise ValueError(
            "panorama elevation band must satisfy -pi/2 <= elevation_min < elevation_max <= pi/2 "
            f"(radians), got elevation_min={elevation_min}, elevation_max={elevation_max}"
        )
