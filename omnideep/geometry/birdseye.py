"""Omni image <-> metric bird's-eye view of the ground plane, for any camera model.

Bird's-eye axes (docs/CONVENTIONS.md): an ``(H_b, W_b)`` view with ``resolution`` metres per
cell, robot-centred, forward up and left left (the omni image's orientation). Cell centre
``(row, col)`` is the floor point (robot frame, metres)::

    x = ((H_b - 1) / 2 - row) * resolution,   y = ((W_b - 1) / 2 - col) * resolution,   z = 0

The forward grid maps each cell to the omni pixel that sees that floor point (the point in the
omni camera frame, as :func:`~omnideep.geometry.frames.robot_to_omni_camera` gives it, then
``camera.project``); the inverse grid intersects each omni pixel's ray with the floor. Both are
the floor case of the grids on any plane below.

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

Grids on an arbitrary plane (:func:`plane_grid`): a plane is given by its frame's pose in the
omni camera frame, ``camera_from_plane = (R, t)`` (or the ``4 x 4`` matrix ``[[R, t], [0, 1]]``),
so a plane point ``p = (x, y, 0)`` (metres) is the camera-frame point ``R p + t``. This is the
convention of a calibration's per-view board pose (:mod:`omnideep.geometry.calibration`:
``X_cam = R X_board + t``). A metric grid on the plane has ``resolution`` metres per cell;
columns run along the plane's ``x``, rows along its ``y``, and ``origin = (x0, y0)`` is the
plane point at the centre of cell ``(0, 0)``::

    x = x0 + col * resolution,   y = y0 + row * resolution,   z = 0

The bird's-eye view is the grid on the floor plane with ``R = I``, ``t = (0, 0, camera_height)``
(the floor frame's axes are the omni camera's: ``x`` to the robot's right, ``y`` backward, ``z``
down) and ``origin = (-(W_b - 1) / 2, -(H_b - 1) / 2) * resolution``: :func:`birdseye_grid` and
:func:`omni_from_birdseye_grid` are :func:`plane_grid` and :func:`plane_points_of_pixels` on that
plane.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence

import numpy as np
import torch

from omnideep.geometry.camera import CameraModel, check_last_dim, pixel_grid
from omnideep.geometry.sampling import GridWarp

__all__ = [
    "BirdsEyeToOmniWarp",
    "BirdsEyeWarp",
    "PlaneWarp",
    "birdseye_cell_of_points",
    "birdseye_grid",
    "birdseye_grid_px",
    "birdseye_points",
    "floor_plane",
    "omni_from_birdseye_grid",
    "plane_cell_of_points",
    "plane_grid",
    "plane_points",
    "plane_points_of_pixels",
    "rigid_transform",
]

#: Smallest component of a unit ray along the plane normal, towards the plane, that counts as
#: hitting the plane (the floor: the ray's downward component).
_MIN_DOWN = 1e-6
#: Largest deviation of ``R^T R`` from the identity accepted for a rotation matrix.
_ROTATION_TOLERANCE = 1e-6


# --------------------------------------------------------------------------- any plane


def rigid_transform(
    camera_from_plane: torch.Tensor | np.ndarray | Sequence[object],
) -> tuple[torch.Tensor, torch.Tensor]:
    """``(R (3, 3), t (3,))`` float64 of a plane's pose given as a ``4 x 4`` matrix or ``(R, t)``.

    Args:
        camera_from_plane: the plane frame's pose in the camera frame, ``X_cam = R X_plane + t``
            (metres): a ``(4, 4)`` tensor or array ``[[R, t], [0, 0, 0, 1]]``, or a pair
            ``(R (3, 3), t (3,))`` of tensors, arrays or nested lists.

    Raises:
        ValueError: the shapes are wrong, a value is not finite, ``R`` is not a rotation
            (``|R^T R - I| > 1e-6`` or ``det R < 0``) or the last row of the matrix is not
            ``(0, 0, 0, 1)``.
    """
    if isinstance(camera_from_plane, tuple | list) and len(camera_from_plane) == 2:
        rot = _float64(camera_from_plane[0], "camera_from_plane rotation R")
        trans = _float64(camera_from_plane[1], "camera_from_plane translation t")
        if tuple(rot.shape) != (3, 3) or tuple(trans.shape) != (3,):
            raise ValueError(
                "camera_from_plane (R, t) must have shapes (3, 3) and (3,), got "
                f"{tuple(rot.shape)} and {tuple(trans.shape)}"
            )
    else:
        mat = _float64(camera_from_plane, "camera_from_plane")
        if tuple(mat.shape) != (4, 4):
            raise ValueError(
                f"camera_from_plane must be a (4, 4) matrix or a pair (R (3, 3), t (3,)), "
                f"got shape {tuple(mat.shape)}"
            )
        bottom = torch.tensor([0.0, 0.0, 0.0, 1.0], dtype=torch.float64, device=mat.device)
        if not torch.equal(mat[3], bottom):
            raise ValueError(
                f"camera_from_plane's last row must be (0, 0, 0, 1), got {mat[3].tolist()}"
            )
        rot, trans = mat[:3, :3], mat[:3, 3]
    if not (torch.isfinite(rot).all() and torch.isfinite(trans).all()):
        raise ValueError("camera_from_plane has non-finite values")
    eye = torch.eye(3, dtype=torch.float64, device=rot.device)
    error = float((rot.T @ rot - eye).abs().max())
    if error > _ROTATION_TOLERANCE or float(torch.linalg.det(rot)) < 0:
        raise ValueError(
            f"camera_from_plane's R must be a rotation matrix (R^T R = I within "
            f"{_ROTATION_TOLERANCE:g}, det R = +1), got |R^T R - I| = {error:.3g}, "
            f"det R = {float(torch.linalg.det(rot)):.6g}"
        )
    return rot, trans


def plane_points(
    *,
    size: tuple[int, int],
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
    dtype: torch.dtype = torch.float64,
    device: torch.device | None = None,
) -> torch.Tensor:
    """Plane-frame points ``(rows, cols, 3)`` (metres, ``z = 0``) of a metric grid's cell centres.

    Cell ``(row, col)`` is ``(x0 + col * resolution, y0 + row * resolution, 0)``.

    Args:
        size: ``(rows, cols)`` of the grid, cells.
        resolution: metres per cell.
        origin: ``(x0, y0)``, the plane point at the centre of cell ``(0, 0)``, metres.
        dtype, device: of the result.
    """
    rows, cols = _check_view(size, resolution)
    x0, y0 = _check_origin(origin)
    r = torch.arange(rows, dtype=dtype, device=device)
    c = torch.arange(cols, dtype=dtype, device=device)
    r, c = torch.meshgrid(r, c, indexing="ij")
    x = x0 + c * resolution
    y = y0 + r * resolution
    return torch.stack([x, y, torch.zeros_like(x)], dim=-1)


def plane_cell_of_points(
    points: torch.Tensor, *, resolution: float, origin: tuple[float, float] = (0.0, 0.0)
) -> torch.Tensor:
    """Grid pixel ``(u, v) = (col, row)`` ``(..., 2)`` of plane-frame points ``(..., 2 | 3)`` (``z`` ignored).

    The inverse of :func:`plane_points`: ``u = (x - x0) / resolution``, ``v = (y - y0) / resolution``.
    """
    if not isinstance(points, torch.Tensor) or points.ndim < 1 or points.shape[-1] not in (2, 3):
        shape = tuple(points.shape) if isinstance(points, torch.Tensor) else type(points).__name__
        raise ValueError(f"points must have shape (..., 2) or (..., 3), got {shape}")
    _check_resolution(resolution)
    x0, y0 = _check_origin(origin)
    return torch.stack(
        [(points[..., 0] - x0) / resolution, (points[..., 1] - y0) / resolution], dim=-1
    )


def plane_grid(
    camera: CameraModel,
    *,
    camera_from_plane: torch.Tensor | np.ndarray | Sequence[object],
    size: tuple[int, int],
    resolution: float,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[torch.Tensor, torch.Tensor]:
    """Omni pixels to sample for each cell of a metric grid on a plane (the rectified plane view).

    Steps: (1) cell centre -> plane-frame point (:func:`plane_points`); (2) to the camera frame,
    ``R p + t``; (3) ``camera.project``.

    Args:
        camera: any camera model.
        camera_from_plane: the plane frame's pose in the camera frame, metres (see
            :func:`rigid_transform`); a calibration view's board pose is
            ``(rotation_matrix(rotation_vector), translation_m)``.
        size: ``(rows, cols)`` of the grid, cells (rows along the plane's ``y``, columns along
            its ``x``).
        resolution: metres per cell.
        origin: ``(x0, y0)``, the plane point at the centre of cell ``(0, 0)``, metres.

    Returns:
        ``map_uv (rows, cols, 2)`` omni pixels (float64) and ``valid (rows, cols)``: the plane
        point projects into the useful annulus.
    """
    rot, trans = rigid_transform(camera_from_plane)
    points = plane_points(size=size, resolution=resolution, origin=origin, device=rot.device)
    return camera.project(points @ rot.T + trans)


def plane_points_of_pixels(
    camera: CameraModel,
    pixels: torch.Tensor,
    *,
    camera_from_plane: torch.Tensor | np.ndarray | Sequence[object],
) -> tuple[torch.Tensor, torch.Tensor]:
    """Where omni pixels' rays meet a plane: plane-frame points ``(..., 3)`` (metres, ``z = 0``).

    Steps: (1) ``camera.unproject`` -> unit rays (camera frame); (2) the plane has unit normal
    ``n = R e_z`` and passes through ``t``, so a ray ``r`` meets it at ``s r`` with
    ``s = (n . t) / (n . r)``; rays whose component along the normal, towards the plane, is at
    most ``1e-6`` miss it; (3) back to the plane frame, ``R^T (s r - t)``.

    Args:
        camera: any camera model.
        pixels: ``(..., 2)`` omni pixels ``(u, v)``.
        camera_from_plane: the plane frame's pose in the camera frame (see :func:`rigid_transform`).

    Returns:
        ``points (..., 3)`` float64 (``z = 0``; arbitrary where not valid) and ``valid (...)``:
        the pixel is in the useful annulus and its ray meets the plane in front of the camera.

    Raises:
        ValueError: the camera's viewpoint lies on the plane.
    """
    check_last_dim(pixels, 2, "pixels")
    rot, trans = rigid_transform(camera_from_plane)
    normal = rot[:, 2]
    offset = float(normal @ trans)  # signed distance of the plane from the viewpoint
    if abs(offset) <= 1e-12:
        raise ValueError("the camera's viewpoint lies on the plane (|n . t| <= 1e-12 m)")
    side = 1.0 if offset > 0 else -1.0
    pixels = pixels.to(torch.float64)
    rays = camera.unproject(pixels)
    towards = (rays @ normal) * side
    hits = towards > _MIN_DOWN
    scale = abs(offset) / torch.where(hits, towards, torch.ones_like(towards))
    points = (rays * scale.unsqueeze(-1) - trans) @ rot
    points = torch.cat([points[..., :2], torch.zeros_like(points[..., 2:])], dim=-1)
    return points, camera.valid_pixels(pixels) & hits


def floor_plane(
    camera_height: float, *, size: tuple[int, int], resolution: float
) -> tuple[tuple[torch.Tensor, torch.Tensor], tuple[float, float]]:
    """The floor as a plane grid: ``((R, t), origin)`` such that :func:`plane_grid` is the bird's-eye view.

    ``R = I`` (the floor frame's axes are the omni camera's), ``t = (0, 0, camera_height)`` and
    ``origin = (-(cols - 1) / 2, -(rows - 1) / 2) * resolution`` (the robot at the view's centre).
    """
    _check_height(camera_height)
    rows, cols = _check_view(size, resolution)
    rot = torch.eye(3, dtype=torch.float64)
    trans = torch.tensor([0.0, 0.0, float(camera_height)], dtype=torch.float64)
    origin = (-(cols - 1) / 2.0 * resolution, -(rows - 1) / 2.0 * resolution)
    return (rot, trans), origin


# --------------------------------------------------------------------------- the floor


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

    :func:`plane_grid` on the floor plane (:func:`floor_plane`): (1) cell centre -> floor point;
    (2) to the omni camera frame, whose origin is ``camera_height`` above the floor; (3)
    ``camera.project``. Cell ``(row, col)`` sees the robot-frame floor point of
    :func:`birdseye_points`.

    Args:
        camera: any camera model.
        camera_height: height of the mirror's effective viewpoint above the floor, metres.
        size: ``(rows, cols)`` of the view, cells.
        resolution: metres per cell.

    Returns:
        ``map_uv (rows, cols, 2)`` omni pixels (float64) and ``valid (rows, cols)``: the floor point
        projects into the useful annulus.
    """
    floor, origin = floor_plane(camera_height, size=size, resolution=resolution)
    return plane_grid(
        camera, camera_from_plane=floor, size=size, resolution=resolution, origin=origin
    )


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

    Steps: (1) omni pixel centres -> the floor points their rays meet
    (:func:`plane_points_of_pixels` on :func:`floor_plane`: rays pointing down, ``z > 0`` in the
    camera frame, meet the floor at ``ray * camera_height / z``); (2) bird's-eye pixel by
    :func:`plane_cell_of_points` (the same cell as :func:`birdseye_cell_of_points` of the
    robot-frame point).

    Args:
        camera: any camera model; the output has its size ``(camera.height, camera.width)``.
        camera_height: viewpoint height above the floor, metres.
        size: ``(rows, cols)`` of the bird's-eye view that will be sampled.
        resolution: its metres per cell.

    Returns:
        ``map_uv (H, W, 2)`` bird's-eye pixels (float64) and ``valid (H, W)``: the omni pixel is in the
        annulus, its ray hits the floor, and the hit lies inside the view's extent.
    """
    floor, origin = floor_plane(camera_height, size=size, resolution=resolution)
    rows, cols = _check_view(size, resolution)
    pixels = pixel_grid(camera.height, camera.width, dtype=torch.float64)
    points, seen = plane_points_of_pixels(camera, pixels, camera_from_plane=floor)
    map_uv = plane_cell_of_points(points, resolution=resolution, origin=origin)
    inside = (
        (map_uv[..., 0] >= -0.5)
        & (map_uv[..., 0] <= cols - 0.5)
        & (map_uv[..., 1] >= -0.5)
        & (map_uv[..., 1] <= rows - 0.5)
    )
    return map_uv, seen & inside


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


class PlaneWarp(GridWarp):
    """Omni image ``(B, C, H, W)`` -> metric view of a plane ``(B, C, rows, cols)`` (:func:`plane_grid`).

    Args:
        camera: the omni camera; inputs must be ``(camera.height, camera.width)``.
        camera_from_plane: the plane frame's pose in the camera frame (see :func:`rigid_transform`).
        size: ``(rows, cols)`` of the view.
        resolution: metres per cell.
        origin: ``(x0, y0)``, the plane point at the centre of cell ``(0, 0)``, metres.

    Buffers:
        grid ``(rows, cols, 2)`` (normalised omni positions); valid ``(rows, cols)``.
    """

    def __init__(
        self,
        camera: CameraModel,
        *,
        camera_from_plane: torch.Tensor | np.ndarray | Sequence[object],
        size: tuple[int, int],
        resolution: float,
        origin: tuple[float, float] = (0.0, 0.0),
    ) -> None:
        map_uv, valid = plane_grid(
            camera,
            camera_from_plane=camera_from_plane,
            size=size,
            resolution=resolution,
            origin=origin,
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
        raise ValueError(f"grid size must be (rows, cols) of positive ints, got {size!r}")
    _check_resolution(resolution)
    return int(size[0]), int(size[1])


def _check_resolution(resolution: float) -> None:
    if not (
        isinstance(resolution, int | float)
        and not isinstance(resolution, bool)
        and math.isfinite(resolution)
        and resolution > 0
    ):
        raise ValueError(f"grid resolution must be positive metres per cell, got {resolution!r}")


def _check_origin(origin: tuple[float, float]) -> tuple[float, float]:
    ok = (
        isinstance(origin, tuple | list)
        and len(origin) == 2
        and all(
            isinstance(v, numbers.Real) and not isinstance(v, bool) and math.isfinite(v)
            for v in origin
        )
    )
    if not ok:
        raise ValueError(f"plane grid origin must be (x0, y0) finite metres, got {origin!r}")
    return float(origin[0]), float(origin[1])


def _float64(value: object, name: str) -> torch.Tensor:
    """``value`` (tensor, array or nested list of numbers) as a float64 tensor; errors name it."""
    if isinstance(value, torch.Tensor):
        return value.to(torch.float64)  # keeps the graph: grids are differentiable in the pose
    try:
        return torch.as_tensor(np.asarray(value, dtype=np.float64))
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name} must be an array of numbers ({e})") from e


def _check_height(camera_height: float) -> None:
    if not (
        isinstance(camera_height, int | float)
        and math.isfinite(camera_height)
        and camera_height > 0
    ):
        raise ValueError(f"camera_height must be positive metres, got {camera_height!r}")
