"""Omni image <-> metric bird's-eye view of the ground plane, for any camera model.

Bird's-eye axes (docs/CONVENTIONS.md): an ``(H_b, W_b)`` view with ``resolution`` metres per
cell, robot-centred, forward up and left left (the omni image's orientation). Cell centre
``(row, col)`` is the floor point (robot frame, metres)::

    x = ((H_b - 1) / 2 - row) * resolution,   y = ((W_b - 1) / 2 - col) * resolution,   z = 0

The forward grid maps each cell to the omni pixel that sees that floor point
(robot frame -> omni camera frame with :func:`~omnideep.geometry.frames.robot_to_omni_camera`,
then ``camera.project``); the inverse grid intersects each omni pixel's ray with the floor.

The thesis's bird's-eye (eqs. 5.3.3-5.3.6) is the forward grid for the paraboloid camera
(:func:`~omnideep.geometry.catadioptric.paraboloid_camera`, unified model with ``xi = 1``,
``fx = fy = h``): a bird's-eye point ``(x_be, y_be)`` on a plane at distance ``z`` from the
viewpoint has ``theta = arccos(z / |(x_be, y_be, z)|)`` (5.3.3) and azimuth ``phi`` (5.3.4), and
lands at omni radius ``rho sin(theta) = h sin(theta) / (1 + cos(theta)) = h tan(theta / 2)``
(5.3.5-5.3.6) -- exactly ``camera.project`` of the camera-frame point ``(x_be, y_be, z)``. The thesis
gives ``z`` and the bird's-eye coordinates in *pixels*; only the ratio of plane distance to
cell size matters, so :func:`birdseye_grid_px` (plane distance ``z`` px, one pixel per cell) is
:func:`birdseye_grid` with ``camera_height = z`` and ``resolution = 1``, and a metric view of a
camera at ``H`` metres with ``r`` metres per cell equals the pixel-unit view with
``z = H / r`` pixels.
"""

from __future__ import annotations

import math

import torch

from omnideep.geometry.camera import CameraModel, pixel_grid
from omnideep.geometry.frames import omni_camera_to_robot, robot_to_omni_camera
from omnideep.geometry.sampling import GridWarp

__all__ = [
    "BirdsEyeToOmniWarp",
    "BirdsEyeWarp",
    "birdseye_cell_of_points",
    "birdseye_grid",
    "birdseye_grid_px",
    "birdseye_points",
    "omni_from_birdseye_grid",
]

#: Smallest downward component of a unit ray (omni camera frame) that counts as hitting the floor.
_MIN_DOWN = 1e-6


def birdseye_points(
    *,
    size: tuple[int, int],
    resolution: float,
    dtype: torch.dtype = torch.float64,
    device: torch.device | None = None,
) -> torch.Tensor:
    """Robot-frame floor points ``(H_b, W_b, 3)`` (metres, ``z = 0``) of the bird's-eye cell centres."""
    rows, cols = _check_view(size, resolution)
    r = torch.arange(rows, dtype=dtype, device=device)
    c = torch.arange(cols, dtype=dtype, device=device)
    r, c = torch.meshgrid(r, c, indexing="ij")
    x = ((rows - 1) / 2.0 - r) * resolution
    y = ((cols - 1) / 2.0 - c) * resolution
    return torch.stack([x, y, torch.zeros_like(x)], dim=-1)


def birdseye_cell_of_points(
    points: torch.Tensor, *, size: tuple[int, int], resolution: float
) -> torch.Tensor:
    """Bird's-eye pixel ``(u, v) = (col, row)`` ``(..., 2)`` of robot-frame points ``(..., 3)`` (``z`` ignored)."""
    rows, cols = _check_view(size, resolution)
    col = (cols - 1) / 2.0 - points[..., 1] / resolution
    row = (rows - 1) / 2.0 - points[..., 0] / resolution
    return torch.stack([col, row], dim=-1)


def birdseye_grid(
    camera: CameraModel,
    *,
    camera_height: float,
    size: tuple[int, int],
    resolution: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Omni pixels to sample for each bird's-eye floor cell.

    Steps: (1) cell centre -> robot-frame floor point (:func:`birdseye_points`); (2) to the omni
    camera frame, whose origin is ``camera_height`` above the floor; (3) ``camera.project``.

    Args:
        camera: any camera model.
        camera_height: height of the mirror's effective viewpoint above the floor, metres.
        size: ``(rows, cols)`` of the view, cells.
        resolution: metres per cell.

    Returns:
        ``map_uv (rows, cols, 2)`` omni pixels (float64) and ``valid (rows, cols)``: the floor point
        projects into the useful annulus.
    """
    _check_height(camera_height)
    points = birdseye_points(size=size, resolution=resolution)
    return camera.project(robot_to_omni_camera(points, camera_height))


def birdseye_grid_px(
    camera: CameraModel, *, plane_distance_px: float, size: tuple[int, int]
) -> tuple[torch.Tensor, torch.Tensor]:
    """The thesis's pixel-unit bird's-eye (eqs. 5.3.3-5.3.6): projection plane ``z`` pixels away.

    Equal to :func:`birdseye_grid` with ``camera_height = plane_distance_px`` and
    ``resolution = 1``: a metric view at ``H`` metres and ``r`` metres per cell is this view with
    ``plane_distance_px = H / r`` (see the module docstring). Thesis Fig. 5.3 uses ``z = 50`` and
    ``37`` px with the paraboloid camera.

    Args:
        camera: any camera model (the thesis uses :func:`~omnideep.geometry.catadioptric.paraboloid_camera`).
        plane_distance_px: distance ``z`` from the viewpoint to the projection plane, bird's-eye pixels.
        size: ``(rows, cols)`` of the view, pixels.

    Returns:
        As :func:`birdseye_grid`.
    """
    if not (
        isinstance(plane_distance_px, int | float)
        and math.isfinite(plane_distance_px)
        and plane_distance_px > 0
    ):
        raise ValueError(
            f"plane_distance_px must be a positive number of pixels, got {plane_distance_px!r}"
        )
    return birdseye_grid(camera, camera_height=float(plane_distance_px), size=size, resolution=1.0)


def omni_from_birdseye_grid(
    camera: CameraModel,
    *,
    camera_height: float,
    size: tuple[int, int],
    resolution: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Bird's-eye pixels to sample for each omni pixel (the inverse warp).

    Steps: (1) omni pixel centres -> ``camera.unproject`` unit rays (camera frame, ``z`` down);
    (2) rays pointing down (``z > 0``) meet the floor at ``ray * camera_height / z``; (3) to the
    robot frame; (4) bird's-eye pixel by :func:`birdseye_cell_of_points`.

    Args:
        camera: any camera model; the output has its size ``(camera.height, camera.width)``.
        camera_height: viewpoint height above the floor, metres.
        size: ``(rows, cols)`` of the bird's-eye view that will be sampled.
        resolution: its metres per cell.

    Returns:
        ``map_uv (H, W, 2)`` bird's-eye pixels (float64) and ``valid (H, W)``: the omni pixel is in the
        annulus, its ray hits the floor, and the hit lies inside the view's extent.
    """
    _check_height(camera_height)
    rows, cols = _check_view(size, resolution)
    pixels = pixel_grid(camera.height, camera.width, dtype=torch.float64)
    rays = camera.unproject(pixels)
    down = rays[..., 2]
    hits = down > _MIN_DOWN
    scale = camera_height / torch.where(hits, down, torch.ones_like(down))
    floor = omni_camera_to_robot(rays * scale.unsqueeze(-1), camera_height)
    map_uv = birdseye_cell_of_points(floor, size=size, resolution=resolution)
    inside = (
        (map_uv[..., 0] >= -0.5)
        & (map_uv[..., 0] <= cols - 0.5)
        & (map_uv[..., 1] >= -0.5)
        & (map_uv[..., 1] <= rows - 0.5)
    )
    return map_uv, camera.valid_pixels(pixels) & hits & inside


class BirdsEyeWarp(GridWarp):
    """Omni image ``(B, C, H, W)`` -> metric bird's-eye view ``(B, C, rows, cols)``.

    Args:
        camera: the omni camera; inputs must be ``(camera.height, camera.width)``.
        camera_height: viewpoint height above the floor, metres.
        size: ``(rows, cols)`` of the view.
        resolution: metres per cell.

    Buffers:
        grid ``(rows, cols, 2)`` (normalised omni positions; ``map_uv`` gives them in pixels);
        valid ``(rows, cols)``.
    """

    def __init__(
        self, camera: CameraModel, *, camera_height: float, size: tuple[int, int], resolution: float
    ) -> None:
        map_uv, valid = birdseye_grid(
            camera, camera_height=camera_height, size=size, resolution=resolution
        )
        super().__init__(map_uv, valid, input_size=(camera.height, camera.width))


class BirdsEyeToOmniWarp(GridWarp):
    """Bird's-eye view ``(B, C, rows, cols)`` -> omni image ``(B, C, camera.height, camera.width)``.

    Omni pixels whose ray misses the floor or leaves the view's extent are 0.

    Args:
        camera: the omni camera (gives the output size).
        camera_height: viewpoint height above the floor, metres.
        size: ``(rows, cols)`` of the input view.
        resolution: its metres per cell.
    """

    def __init__(
        self, camera: CameraModel, *, camera_height: float, size: tuple[int, int], resolution: float
    ) -> None:
        map_uv, valid = omni_from_birdseye_grid(
            camera, camera_height=camera_height, size=size, resolution=resolution
        )
        super().__init__(map_uv, valid, input_size=_check_view(size, resolution))


def _check_view(size: tuple[int, int], resolution: float) -> tuple[int, int]:
    ok = (
        isinstance(size, tuple | list)
        and len(size) == 2
        and all(isinstance(s, int) and not isinstance(s, bool) and s > 0 for s in size)
    )
    if not ok:
        raise ValueError(f"bird's-eye size must be (rows, cols) of positive ints, got {size!r}")
    if not (isinstance(resolution, int | float) and math.isfinite(resolution) and resolution > 0):
        raise ValueError(
            f"bird's-eye resolution must be positive metres per cell, got {resolution!r}"
        )
    return int(size[0]), int(size[1])


def _check_height(camera_height: float) -> None:
    if not (
        isinstance(camera_height, int | float)
        and math.isfinite(camera_height)
        and camera_height > 0
    ):
        raise ValueError(f"camera_height must be positive metres, got {camera_height!r}")
