"""Inverse sensor models (thesis 8.3.2): a local occupancy grid from one perception.

Both models return a robot-centred **local grid** of occupancy probabilities in the
bird's-eye layout of docs/CONVENTIONS.md (``(H_b, W_b)``, forward up, left left, cell
``(row, col)`` at robot-frame ``x = ((H_b - 1) / 2 - row) * res``,
``y = ((W_b - 1) / 2 - col) * res``), so that :meth:`omnideep.mapping.occupancy.OccupancyGrid.update`
fuses vision and laser alike.

Vision (:func:`inverse_sensor_birdseye`, figure 8.2 f): from a bird's-eye free-space
probability image,

1. ``classify``: visible cells with free probability ``>= free_threshold`` are free;
2. ``boundary``: the border edge, where an obstacle meets the floor. With ``border="ray"``
   (default) it is the first visible non-free cell along each line of sight from the robot
   (``num_rays`` azimuths), so the sides of a view through a doorway (occlusion edges,
   which run along the lines of sight) are not taken for obstacles; with ``border="edge"``
   (figure 8.2 f taken literally) it is every visible non-free cell touching a free cell;
3. ``assign``: free cells get ``1 - p_free`` (0 for a certain floor), border cells 1, and the
   cells beyond the border a Gaussian of their distance ``d`` to the border (along the
   line of sight for ``"ray"``),
   ``0.5 + 0.5 exp(-d^2 / (2 sigma^2))``, fading to unknown (0.5) and cut to exactly 0.5
   beyond ``tail * sigma`` (a faint tail would still count as an observation); cells
   outside the view are unknown.

Laser (:func:`inverse_sensor_laser`, the laser-built comparison map of figure 8.7): each cell
takes the beam nearest its bearing from the scanner; cells short of the reading by more than
``hit_width`` are free, cells around the reading occupied with a Gaussian in range error,
cells beyond unknown; a max-range reading marks free space only.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from scipy import ndimage

from omnideep.config import check_fields, config_from_dict

__all__ = [
    "UNKNOWN",
    "InverseSensorConfig",
    "LaserInverseConfig",
    "local_grid_points",
    "local_grid_range",
    "inverse_sensor_birdseye",
    "inverse_sensor_laser",
]

#: Occupancy probability of a cell the perception says nothing about.
UNKNOWN = 0.5


@dataclass(frozen=True)
class InverseSensorConfig:
    """The vision inverse sensor model.

    Attributes:
        free_threshold: free-space probability at or above which a cell is floor.
        sigma: std of the Gaussian around the border, metres.
        tail: the Gaussian ends (cells are unknown) beyond ``tail * sigma`` from the border.
        p_occupied: occupancy of a border cell (1 in the thesis).
        border: ``"ray"`` (first obstacle along each line of sight) or ``"edge"`` (every
            obstacle cell touching the floor).
        num_rays: lines of sight of the ``"ray"`` border over the full circle.
        max_range: cells farther than this from the robot (metres) are unknown (None: the
            whole grid). The bird's-eye free space is reliable near the robot; far away the
            floor's image shrinks and a few pixels of error move the border by decimetres.
    """

    free_threshold: float = 0.5
    sigma: float = 0.05
    tail: float = 3.0
    p_occupied: float = 1.0
    border: Literal["ray", "edge"] = "ray"
    num_rays: int = 720
    max_range: float | None = None

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "free_threshold": 0.0 < self.free_threshold < 1.0,
                "sigma": self.sigma > 0.0,
                "p_occupied": 0.5 < self.p_occupied <= 1.0,
                "max_range": self.max_range is None or self.max_range > 0.0,
            },
        )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "inverse_sensor"
    ) -> InverseSensorConfig:
        return config_from_dict(cls, data, source=source)


@dataclass(frozen=True)
class LaserInverseConfig:
    """The laser inverse sensor model.

    Attributes:
        hit_width: half-width of the occupied band around a reading, metres.
        sigma: std of the Gaussian across the band, metres.
        p_free: occupancy of a cell a beam passed through.
        p_occupied: occupancy of a cell at a reading.
    """

    hit_width: float = 0.05
    sigma: float = 0.03
    p_free: float = 0.1
    p_occupied: float = 0.95

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "hit_width": self.hit_width > 0.0,
                "sigma": self.sigma > 0.0,
                "p_free": 0.0 <= self.p_free < 0.5,
                "p_occupied": 0.5 < self.p_occupied <= 1.0,
            },
        )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "laser_inverse"
    ) -> LaserInverseConfig:
        return config_from_dict(cls, data, source=source)


@functools.lru_cache(maxsize=16)
def local_grid_range(size: tuple[int, int], resolution: float) -> np.ndarray:
    """``(H_b, W_b)`` read-only range of each local cell centre from the robot, metres (cached)."""
    r = np.hypot(*local_grid_points(size, resolution))
    r.setflags(write=False)
    return r


def local_grid_points(size: tuple[int, int], resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame ``x, y`` (metres, each ``(H_b, W_b)``) of the local grid's cell centres."""
    rows, cols = _check_size(size, resolution)
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return ((rows - 1) / 2.0 - r) * resolution, ((cols - 1) / 2.0 - c) * resolution


def inverse_sensor_birdseye(
    free_prob: np.ndarray,
    resolution: float,
    valid: np.ndarray | None = None,
    config: InverseSensorConfig = InverseSensorConfig(),
) -> np.ndarray:
    """Local occupancy grid from a bird's-eye free-space probability image (figure 8.2 f).

    Args:
        free_prob: ``(H_b, W_b)`` probability that each cell is floor, in ``[0, 1]``.
        resolution: metres per cell.
        valid: ``(H_b, W_b)`` bool, cells the camera sees (default all).
        config: the model's parameters.

    Returns:
        ``(H_b, W_b)`` float32 occupancy probabilities: near 0 on the floor, 1 on the border,
        a Gaussian fading to 0.5 beyond it, 0.5 where unseen.
    """
    free_prob = np.asarray(free_prob, dtype=np.float32)
    if free_prob.ndim != 2:
        raise ValueError(f"free_prob must be (H_b, W_b), got shape {free_prob.shape}")
    _check_size(free_prob.shape, resolution)
    if valid is None:
        valid = np.ones(free_prob.shape, dtype=bool)
    valid = np.asarray(valid, dtype=bool)
    if valid.shape != free_prob.shape:
        raise ValueError(f"valid must have free_prob's shape {free_prob.shape}, got {valid.shape}")
    if config.max_range is not None:
        valid = valid & (local_grid_range(free_prob.shape, float(resolution)) <= config.max_range)
    # Step 1: classify visible cells.
    free = valid & (free_prob >= config.free_threshold)
    obstacle = valid & ~free
    out = np.full(free_prob.shape, UNKNOWN, dtype=np.float32)
    out[free] = 1.0 - np.clip(free_prob[free], 0.0, 1.0)
    gain = config.p_occupied - UNKNOWN
    if config.border == "edge":
        # Step 2: obstacle cells next to the floor; step 3: distance to them.
        border = obstacle & ndimage.binary_dilation(free, structure=np.ones((3, 3), dtype=bool))
        if not border.any():
            return out
        dist = ndimage.distance_transform_edt(~border) * resolution
        beyond = obstacle & ~border
    else:
        # Step 2: march every line of sight outwards to its first visible obstacle.
        rays = _rays(free_prob.shape, float(resolution), config.num_rays)
        state = np.where(obstacle, 2, np.where(free, 1, 0)).ravel()[rays.samples]
        state[~rays.inside] = 0
        hit = state == 2
        first = np.argmax(hit, axis=1)
        seen = hit.any(axis=1)
        border = np.zeros(free_prob.size, dtype=bool)
        border[rays.samples[seen, first[seen]]] = True
        border = border.reshape(free_prob.shape)
        # Step 3: each cell's distance beyond the border of its own line of sight.
        r_border = np.where(seen, rays.step * (first + 1), np.inf)
        dist = rays.cell_range - r_border[rays.cell_ray]
        beyond = obstacle & ~border & (dist > 0.0)
    beyond &= dist <= config.tail * config.sigma
    out[beyond] = UNKNOWN + gain * np.exp(-0.5 * (dist[beyond] / config.sigma) ** 2)
    out[border] = config.p_occupied
    return out


@dataclass(frozen=True)
class _Rays:
    """Lines of sight over a local grid: ``samples (R, S)`` flat cell indices every ``step``
    metres from the robot (``inside`` where within the grid), and each cell's line
    ``cell_ray`` and range ``cell_range`` (metres), both ``(H_b, W_b)``."""

    samples: np.ndarray
    inside: np.ndarray
    step: float
    cell_ray: np.ndarray
    cell_range: np.ndarray


@functools.lru_cache(maxsize=16)
def _rays(size: tuple[int, int], resolution: float, num_rays: int) -> _Rays:
    rows, cols = size
    x, y = local_grid_points(size, resolution)
    step = 0.5 * resolution
    reach = np.hypot((rows - 1) / 2.0, (cols - 1) / 2.0) * resolution
    az = 2.0 * np.pi * (np.arange(num_rays) + 0.5) / num_rays - np.pi
    r = step * np.arange(1, int(np.ceil(reach / step)) + 1)
    px = np.cos(az)[:, None] * r[None, :]
    py = np.sin(az)[:, None] * r[None, :]
    row = np.rint((rows - 1) / 2.0 - px / resolution).astype(np.int64)
    col = np.rint((cols - 1) / 2.0 - py / resolution).astype(np.int64)
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    samples = np.clip(row, 0, rows - 1) * cols + np.clip(col, 0, cols - 1)
    cell_ray = (
        np.floor((np.arctan2(y, x) + np.pi) / (2.0 * np.pi) * num_rays).astype(np.int64) % num_rays
    )
    return _Rays(samples, inside, step, cell_ray, local_grid_range(size, resolution))


def inverse_sensor_laser(
    ranges: np.ndarray,
    azimuths: np.ndarray,
    *,
    size: tuple[int, int],
    resolution: float,
    max_range: float,
    mount_x: float = 0.0,
    config: LaserInverseConfig = LaserInverseConfig(),
) -> np.ndarray:
    """Local occupancy grid from one laser scan.

    Args:
        ranges: ``(B,)`` readings, metres from the scanner centre.
        azimuths: ``(B,)`` beam azimuths in the robot frame, radians, increasing (right to left,
            :func:`omnideep.sim.laser.laser_azimuths`).
        size: ``(H_b, W_b)`` of the local grid.
        resolution: metres per cell.
        max_range: the scanner's no-return reading, metres.
        mount_x: scanner centre on the robot's ``x`` axis, metres.
        config: the model's parameters.

    Returns:
        ``(H_b, W_b)`` float32 occupancy probabilities (0.5 outside the field of view).
    """
    ranges = np.asarray(ranges, dtype=np.float64)
    azimuths = np.asarray(azimuths, dtype=np.float64)
    if ranges.ndim != 1 or ranges.shape != azimuths.shape or len(ranges) < 2:
        raise ValueError(
            f"ranges and azimuths must both be (B,) with B >= 2, got {ranges.shape} and {azimuths.shape}"
        )
    if np.any(np.diff(azimuths) <= 0):
        raise ValueError("azimuths must be strictly increasing (right to left)")
    x, y = local_grid_points(size, resolution)
    # Step 1: each cell's range and bearing from the scanner, and its nearest beam.
    dx = x - mount_x
    r = np.hypot(dx, y)
    bearing = np.arctan2(y, dx)
    step = float(np.median(np.diff(azimuths)))
    k = np.clip(np.searchsorted(azimuths, bearing), 1, len(azimuths) - 1)
    k = np.where(np.abs(bearing - azimuths[k - 1]) < np.abs(bearing - azimuths[k]), k - 1, k)
    in_fov = (bearing >= azimuths[0] - step / 2) & (bearing <= azimuths[-1] + step / 2)
    z = ranges[k]
    hit = z < max_range
    # Step 2: free short of the reading, occupied around it (hits only), unknown beyond.
    out = np.full(r.shape, UNKNOWN, dtype=np.float32)
    free = in_fov & (r < np.where(hit, z - config.hit_width, max_range))
    band = in_fov & hit & (np.abs(r - z) <= config.hit_width)
    out[free] = config.p_free
    gauss = np.exp(-0.5 * ((r - z) / config.sigma) ** 2)
    out[band] = (UNKNOWN + (config.p_occupied - UNKNOWN) * gauss)[band]
    return out


def _check_size(size: tuple[int, ...], resolution: float) -> tuple[int, int]:
    if len(size) != 2 or min(size) < 1:
        raise ValueError(f"local grid size must be (rows, cols) >= 1, got {tuple(size)}")
    if not resolution > 0:
        raise ValueError(f"resolution must be > 0 metres per cell, got {resolution}")
    return int(size[0]), int(size[1])
