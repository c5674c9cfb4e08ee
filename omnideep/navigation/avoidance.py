"""Obstacle avoidance in the frontal sector (thesis 7.6.3, eq. 7.6.8).

The avoidance region ``R`` is the frontal sector of aperture ``psi`` (``|azimuth| <= psi / 2``)
out to the activation distance ``d_a``, on the bird's-eye free-space grid (robot frame),
narrowed to the strip the robot sweeps (``|y| <= path_half_width``), so that walls beside a
corridor and door posts beside the path do not trigger it.
Cells nearer than ``min_range`` (the footprint) are left out; unknown (``NaN``) cells are
never obstacles: the floor around the robot lies in the omni camera's blind disc (its own
reflection; 0.57 m for the default rig at 1.1 m with 27.5 deg from the nadir), which the
arbiter fills from earlier frames (:class:`omnideep.navigation.perception.FreeSpaceMemory`).
A cell is an obstacle when its free probability is below ``free_threshold``.

Steps per frame:

1. **perceive**: the closest obstacle cell in ``R`` gives the distance ``d_m`` (m) and its
   azimuth (rad, 0 ahead, left positive);
2. **latch**: on activation the turn direction is chosen away from the obstacle (an obstacle
   on the left, azimuth > 0, turns right) and memorised as ``sign(w_o)`` for the whole
   manoeuvre; while ``R`` is clear the active behavior drives, and the latch is released
   after ``release_frames`` consecutive clear frames (an obstacle reappearing sooner is
   avoided in the same direction, so the robot does not oscillate between two turns);
3. **act** (7.6.8)::

       v = v_a d_m / d_a            (0 within stop_distance: turn in place)
       w = sign(w_o) w_a sin(phi_obst)

   ``phi_obst`` is the obstacle's heading measured from the robot's lateral axis, as in the
   thesis's figure 7.6, so ``sin(phi_obst) = cos(azimuth)``: an obstacle dead ahead turns at
   the full ``w_a``, one at the sector's edge less.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, saturate
from omnideep.navigation.perception import birdseye_xy

__all__ = [
    "AvoidanceConfig",
    "FrontalObstacle",
    "frontal_sector",
    "closest_obstacle",
    "ObstacleAvoidance",
]


@dataclass(frozen=True)
class AvoidanceConfig:
    """Parameters of obstacle avoidance.

    Attributes:
        aperture: sector aperture ``psi``, radians.
        activation_distance: ``d_a``, metres (thesis: 1 m).
        min_range: cells nearer than this are ignored (the robot's own footprint), metres.
        free_threshold: free probability below which a cell is an obstacle.
        v_a: avoidance forward speed at ``d_m = d_a``, m/s.
        w_a: avoidance turn rate, rad/s.
        stop_distance: an obstacle nearer than this stops forward motion, metres.
        release_frames: consecutive clear frames that end a manoeuvre (and its latch).
        min_cells: an obstacle needs at least this many cells in ``R`` (rejects single-cell noise).
        path_half_width: half-width of the swept strip ``R`` is narrowed to, metres (the
            footprint radius 0.26 m plus a margin).
    """

    aperture: float = math.radians(70.0)
    activation_distance: float = 1.0
    min_range: float = 0.3
    free_threshold: float = 0.5
    v_a: float = 0.25
    w_a: float = 0.7
    stop_distance: float = 0.5
    release_frames: int = 3
    min_cells: int = 3
    path_half_width: float = 0.4

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "aperture": 0 < self.aperture < math.pi,
                "activation_distance": self.activation_distance > self.min_range,
                "min_range": self.min_range >= 0,
                "free_threshold": 0 < self.free_threshold < 1,
                "v_a": self.v_a >= 0,
                "w_a": self.w_a > 0,
                "stop_distance": self.stop_distance >= 0,
                "release_frames": self.release_frames >= 1,
                "min_cells": self.min_cells >= 1,
                "path_half_width": self.path_half_width > 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "avoidance") -> AvoidanceConfig:
        return config_from_dict(cls, data, source=source)


@dataclass(frozen=True)
class FrontalObstacle:
    """The closest obstacle in the avoidance region.

    Attributes:
        distance: ``d_m``, metres from the robot centre.
        azimuth: radians, 0 ahead, left positive.
        cells: obstacle cells in the region.
    """

    distance: float
    azimuth: float
    cells: int


def frontal_sector(
    shape: tuple[int, int],
    resolution: float,
    *,
    aperture: float,
    max_range: float,
    min_range: float = 0.0,
    half_width: float = np.inf,
) -> np.ndarray:
    """``(H_b, W_b)`` bool mask of the frontal sector ``|azimuth| <= aperture / 2``,
    ``min_range <= r <= max_range`` and ``|y| <= half_width`` (metres) on a bird's-eye grid."""
    x, y = birdseye_xy(shape, resolution)
    r = np.hypot(x, y)
    return (
        (np.abs(np.arctan2(y, x)) <= aperture / 2)
        & (r <= max_range)
        & (r >= min_range)
        & (np.abs(y) <= half_width)
    )


def closest_obstacle(
    free: np.ndarray, resolution: float, config: AvoidanceConfig = AvoidanceConfig()
) -> FrontalObstacle | None:
    """The closest obstacle cell in the avoidance region ``R``, or None when ``R`` is clear.

    Unknown (``NaN``) cells are not obstacles (the safety supervisor handles an unknown front).

    Args:
        free: ``(H_b, W_b)`` free probability.
        resolution: metres per cell.
        config: the region and threshold.
    """
    f = np.asarray(free, np.float64)
    if f.ndim != 2:
        raise ValueError(f"free must be a (H_b, W_b) grid, got shape {f.shape}")
    region = frontal_sector(
        f.shape,
        resolution,
        aperture=config.aperture,
        max_range=config.activation_distance,
        min_range=config.min_range,
        half_width=config.path_half_width,
    )
    with np.errstate(invalid="ignore"):
        hit = region & np.isfinite(f) & (f < config.free_threshold)
    n = int(hit.sum())
    if n < config.min_cells:
        return None
    x, y = birdseye_xy(f.shape, resolution)
    r = np.where(hit, np.hypot(x, y), np.inf)
    k = np.unravel_index(int(np.argmin(r)), r.shape)
    return FrontalObstacle(float(r[k]), float(math.atan2(y[k], x[k])), n)


class ObstacleAvoidance:
    """The always-active avoidance behavior with its latched turn direction.

    Args:
        config: parameters.
        limits: velocity limits.
    """

    name = "obstacle avoidance"

    def __init__(
        self, config: AvoidanceConfig = AvoidanceConfig(), limits: RobotLimits = DEFAULT_LIMITS
    ) -> None:
        self.config = config
        self.limits = limits
        self.turn_sign = 0  # sign(w_o): 0 while inactive
        self._clear = 0
        self.obstacle: FrontalObstacle | None = None

    @property
    def active(self) -> bool:
        """Whether a manoeuvre is under way."""
        return self.turn_sign != 0

    def reset(self) -> None:
        """Forget the manoeuvre and its latch."""
        self.turn_sign = 0
        self._clear = 0
        self.obstacle = None

    def step(self, free: np.ndarray, resolution: float) -> Command | None:
        """The avoidance command for this frame, or None when the behavior is inactive.

        Args:
            free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
            resolution: metres per cell.
        """
        c = self.config
        obstacle = closest_obstacle(free, resolution, c)
        self.obstacle = obstacle
        # Step 2: latch or release.
        if obstacle is None:
            if not self.active:
                return None
            # Clear: the active behavior drives again; the latch holds for release_frames.
            self._clear += 1
            if self._clear >= c.release_frames:
                self.reset()
            return None
        self._clear = 0
        if not self.active:
            self.turn_sign = -1 if obstacle.azimuth > 0 else 1
        # Step 3: act (eq. 7.6.8).
        v = (
            0.0
            if obstacle.distance < c.stop_distance
            else c.v_a * obstacle.distance / c.activation_distance
        )
        w = self.turn_sign * c.w_a * math.cos(obstacle.azimuth)
        return saturate(v, w, self.limits)
