"""The motor command of the unicycle and its limits.

A :class:`Command` is what every behavior outputs: forward speed ``v`` (m/s) and turn rate
``w`` (rad/s, counter-clockwise positive), the controls of
:func:`omnideep.sim.robot.unicycle_step`. :class:`RobotLimits` holds the Pioneer 3DX limits
the runtime drives with (the speeds of the simulator's COLD-like tours,
:class:`omnideep.sim.trajectory.TrajectoryConfig`: up to 0.5 m/s and 0.8 rad/s); a command is
saturated with :func:`saturate`, which scales ``v`` and ``w`` by one factor so that the path's
curvature ``w / v`` is kept.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from omnideep.config import check_fields, config_from_dict

__all__ = ["Command", "RobotLimits", "DEFAULT_LIMITS", "STOP", "saturate", "odometry_held"]


@dataclass(frozen=True)
class Command:
    """A unicycle command.

    Attributes:
        v: forward speed, m/s (>= 0 for every behavior; negative only while the arbiter
            backs a stuck robot up, :mod:`omnideep.navigation.recovery`).
        w: turn rate, rad/s, counter-clockwise positive.
    """

    v: float
    w: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.v) and math.isfinite(self.w)):
            raise ValueError(f"Command needs finite v and w, got v={self.v}, w={self.w}")


#: The robot at rest.
STOP = Command(0.0, 0.0)


@dataclass(frozen=True)
class RobotLimits:
    """Velocity limits of the robot.

    Attributes:
        v_max: largest forward speed, m/s.
        w_max: largest turn rate, rad/s.
    """

    v_max: float = 0.5
    w_max: float = 0.8

    def __post_init__(self) -> None:
        check_fields(self, {"v_max": self.v_max > 0, "w_max": self.w_max > 0})

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "limits") -> RobotLimits:
        return config_from_dict(cls, data, source=source)


#: The default limits (a module-level singleton for parameter defaults).
DEFAULT_LIMITS = RobotLimits()


def saturate(v: float, w: float, limits: RobotLimits) -> Command:
    """``(v, w)`` scaled by one factor ``<= 1`` so that ``v`` lies in ``[0, v_max]`` and
    ``|w| <= w_max``; the curvature ``w / v`` is kept. Negative ``v`` is clipped to 0.

    Args:
        v: forward speed, m/s.
        w: turn rate, rad/s.
        limits: the robot's limits.
    """
    v = max(float(v), 0.0)
    w = float(w)
    scale = min(1.0, limits.v_max / v if v > 0 else 1.0, limits.w_max / abs(w) if w else 1.0)
    return Command(v * scale, w * scale)


def odometry_held(
    previous: Sequence[float],
    now: Sequence[float],
    speed: float,
    dt: float,
    *,
    ratio: float = 0.3,
    min_speed: float = 0.05,
) -> bool:
    """Whether the odometry did not follow a command: it moved less than ``ratio speed dt``
    from ``previous`` to ``now`` (poses ``(x, y, ...)``, metres) after a command of
    ``speed`` m/s (its magnitude, ``>= min_speed``) for ``dt > 0`` seconds; the robot was
    held (a bumper from odometry)."""
    if not (speed >= min_speed and dt > 0):
        return False
    return math.hypot(float(now[0]) - float(previous[0]), float(now[1]) - float(previous[1])) < ratio * speed * dt
