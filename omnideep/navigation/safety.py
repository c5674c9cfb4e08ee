"""The safety supervisor: stop (v = 0, w = 0) rather than drive blind, and say why.

Checked every frame before any behavior runs, in this order:

1. **perception missing**: no bird's-eye free space this frame (a dropped camera frame);
2. **perception stale**: the percept's time stamp is older than ``max_age`` seconds behind
   the loop's clock, or did not advance since the last frame;
3. **odometry spike**: the odometry moved more than the robot can between two frames
   (``v_max dt + jump_distance`` metres, or ``w_max dt + jump_angle`` radians); the next
   frame takes the new odometry as its reference, so one spike stops the robot once;
4. **front unknown**: more than ``max_unknown_fraction`` of the frontal sector (aperture
   ``aperture``, between ``min_range`` and ``max_range`` metres) is unknown (``NaN``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.avoidance import frontal_sector
from omnideep.navigation.command import DEFAULT_LIMITS, RobotLimits
from omnideep.navigation.perception import Percept
from omnideep.sim.robot import wrap_angle

__all__ = ["SafetyConfig", "SafetySupervisor"]


@dataclass(frozen=True)
class SafetyConfig:
    """Thresholds of the safety supervisor.

    Attributes:
        max_age: largest age of a percept relative to the loop's clock, seconds.
        jump_distance: odometry translation beyond what the speed limit allows, metres.
        jump_angle: odometry rotation beyond what the turn-rate limit allows, radians.
        aperture: aperture of the frontal sector checked for unknown cells, radians.
        min_range, max_range: radial extent of that sector, metres.
        max_unknown_fraction: largest unknown fraction of the sector.
    """

    max_age: float = 0.5
    jump_distance: float = 0.25
    jump_angle: float = math.radians(20.0)
    aperture: float = math.radians(70.0)
    min_range: float = 0.6
    max_range: float = 1.5
    max_unknown_fraction: float = 0.5

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "max_age": self.max_age > 0,
                "jump_distance": self.jump_distance > 0,
                "jump_angle": self.jump_angle > 0,
                "aperture": 0 < self.aperture < 2 * math.pi,
                "max_range": self.max_range > self.min_range >= 0,
                "max_unknown_fraction": 0 <= self.max_unknown_fraction < 1,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "safety") -> SafetyConfig:
        return config_from_dict(cls, data, source=source)


class SafetySupervisor:
    """Per-frame checks of the percept; see the module docstring.

    Args:
        config: thresholds.
        limits: the robot's velocity limits (for the odometry spike bound).
    """

    def __init__(
        self, config: SafetyConfig = SafetyConfig(), limits: RobotLimits = DEFAULT_LIMITS
    ) -> None:
        self.config = config
        self.limits = limits
        self._last_time: float | None = None
        self._last_odom: np.ndarray | None = None
        self._sector: tuple[tuple[int, int], float, np.ndarray] | None = None

    def check(self, percept: Percept, now: float | None = None) -> str | None:
        """Why the robot must stop this frame, or None when it may drive.

        Args:
            percept: this frame's perception.
            now: the loop's clock, seconds (default: the percept's own time).
        """
        c = self.config
        now = percept.time if now is None else now
        odom = np.asarray(percept.odometry, np.float64)
        last_time, last_odom = self._last_time, self._last_odom
        self._last_time, self._last_odom = percept.time, odom
        if percept.free is None:
            return "perception missing (dropped frame)"
        if now - percept.time > c.max_age:
            return f"perception stale ({now - percept.time:.2f} s old > {c.max_age} s)"
        if last_time is not None and percept.time <= last_time:
            return f"perception stale (time stamp {percept.time:.3f} s did not advance past {last_time:.3f} s)"
        if last_odom is not None and last_time is not None:
            dt = percept.time - last_time
            step = math.hypot(*(odom[:2] - last_odom[:2]))
            turn = abs(float(wrap_angle(odom[2] - last_odom[2])))
            if step > self.limits.v_max * dt + c.jump_distance:
                return f"odometry spike ({step:.2f} m in {dt:.2f} s)"
            if turn > self.limits.w_max * dt + c.jump_angle:
                return f"odometry spike ({math.degrees(turn):.0f} deg in {dt:.2f} s)"
        free = np.asarray(percept.free)
        key = (free.shape, percept.resolution)
        if self._sector is None or self._sector[:2] != key:
            mask = frontal_sector(
                free.shape,
                percept.resolution,
                aperture=c.aperture,
                max_range=c.max_range,
                min_range=c.min_range,
            )
            self._sector = (free.shape, percept.resolution, mask)
        mask = self._sector[2]
        if not mask.any():
            return "front unknown (the bird's-eye grid does not cover the frontal sector)"
        unknown = float(np.mean(~np.isfinite(free[mask])))
        if unknown > c.max_unknown_fraction:
            return f"front unknown ({unknown:.0%} of the frontal sector)"
        return None
