"""Goal-point homing (thesis 7.6.1, eqs. 7.6.1-7.6.2): the polar-coordinate feedback law of
Astolfi (1999), as in Siegwart & Nourbakhsh, *Autonomous Mobile Robots*, 3.6.2.

Given the robot pose ``(x, y, theta)`` and the goal pose ``(x', y', theta')`` in one frame::

    rho   = sqrt((x' - x)^2 + (y' - y)^2)                      distance to the goal, m
    gamma = atan2(y' - y, x' - x) - theta                       bearing of the goal, rad
    phi   = theta' - theta - gamma                              (7.6.1)

    v = K_rho rho,   w = K_gamma gamma + K_phi phi              (7.6.2)

The linearised closed loop is locally exponentially stable for ``K_rho > 0``, ``K_phi < 0``
and ``K_gamma - K_rho > 0`` (Siegwart's ``k_alpha - k_rho > 0``). The thesis prints
``phi = theta' - theta + gamma`` and ``K_gamma - K_rho < 0``; with its own figure's angles these
are the same law with the sign of ``gamma`` flipped, so we keep the textbook signs and check
them in :class:`HomingConfig`.

A goal more than ``turn_in_place`` behind the heading is first turned to in place (the law
above would drive backwards, the behaviors never reverse). Commands are saturated keeping the
curvature (:func:`omnideep.navigation.command.saturate`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, saturate
from omnideep.sim.robot import wrap_angle

__all__ = ["HomingConfig", "homing_errors", "homing_control", "GoalPoint"]


@dataclass(frozen=True)
class HomingConfig:
    """Gains and tolerances of goal-point homing.

    Attributes:
        k_rho: distance gain ``K_rho``, 1/s (> 0).
        k_gamma: bearing gain ``K_gamma``, 1/s (``k_gamma - k_rho > 0``).
        k_phi: goal-orientation gain ``K_phi``, 1/s (< 0).
        position_tolerance: distance at which the goal position is reached, metres.
        heading_tolerance: heading error at which the goal is reached, radians.
        use_heading: False ignores the goal orientation (``K_phi`` term off; done on position).
        turn_in_place: larger ``|gamma|`` turns in place first, radians.
    """

    k_rho: float = 0.5
    k_gamma: float = 1.6
    k_phi: float = -0.4
    position_tolerance: float = 0.1
    heading_tolerance: float = 0.1
    use_heading: bool = True
    turn_in_place: float = math.radians(75.0)

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "k_rho": self.k_rho > 0,
                "k_gamma": self.k_gamma - self.k_rho > 0,
                "k_phi": self.k_phi < 0,
                "position_tolerance": self.position_tolerance > 0,
                "heading_tolerance": self.heading_tolerance > 0,
                "turn_in_place": 0 < self.turn_in_place <= math.pi,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "homing") -> HomingConfig:
        return config_from_dict(cls, data, source=source)


def homing_errors(pose: np.ndarray, goal: np.ndarray) -> tuple[float, float, float]:
    """``(rho, gamma, phi)`` of eq. 7.6.1 (metres, radians, radians).

    Args:
        pose: ``(3,)`` robot pose ``(x, y, theta)``.
        goal: ``(3,)`` goal pose ``(x', y', theta')`` in the same frame.
    """
    p = np.asarray(pose, np.float64)
    g = np.asarray(goal, np.float64)
    if p.shape != (3,) or g.shape != (3,):
        raise ValueError(f"pose and goal must be (3,) as (x, y, yaw), got {p.shape} and {g.shape}")
    dx, dy = g[0] - p[0], g[1] - p[1]
    rho = math.hypot(dx, dy)
    gamma = float(wrap_angle(math.atan2(dy, dx) - p[2])) if rho > 0 else 0.0
    phi = float(wrap_angle(g[2] - p[2] - gamma))
    return rho, gamma, phi


def homing_control(
    pose: np.ndarray,
    goal: np.ndarray,
    config: HomingConfig = HomingConfig(),
    limits: RobotLimits = DEFAULT_LIMITS,
) -> tuple[Command, bool]:
    """The homing command (eq. 7.6.2) and whether the goal is reached.

    Args:
        pose: ``(3,)`` robot pose.
        goal: ``(3,)`` goal pose in the same frame.
        config: gains and tolerances.
        limits: velocity limits.

    Returns:
        ``(command, reached)``.
    """
    rho, gamma, phi = homing_errors(pose, goal)
    heading_error = float(wrap_angle(np.asarray(goal, np.float64)[2] - np.asarray(pose)[2]))
    if rho < config.position_tolerance:
        # Step 1: at the goal position, only the final orientation is left.
        if not config.use_heading or abs(heading_error) < config.heading_tolerance:
            return Command(0.0, 0.0), True
        return saturate(0.0, config.k_gamma * heading_error, limits), False
    if abs(gamma) > config.turn_in_place:
        # Step 2: the goal is behind: turn towards it in place.
        return saturate(0.0, math.copysign(limits.w_max, gamma), limits), False
    # Step 3: the polar feedback law.
    w = config.k_gamma * gamma + (config.k_phi * phi if config.use_heading else 0.0)
    return saturate(config.k_rho * rho, w, limits), False


class GoalPoint:
    """Goal-point homing as a behavior: drives to a goal given in the odom frame.

    Args:
        goal: ``(3,)`` goal pose in the odom frame.
        config: gains and tolerances.
        limits: velocity limits.
    """

    name = "goal point"

    def __init__(
        self,
        goal: np.ndarray,
        config: HomingConfig = HomingConfig(),
        limits: RobotLimits = DEFAULT_LIMITS,
    ) -> None:
        self.goal = np.asarray(goal, np.float64).reshape(3)
        self.config = config
        self.limits = limits

    def control(self, odometry: np.ndarray) -> tuple[Command, bool]:
        """``(command, reached)`` at the odometry pose."""
        return homing_control(odometry, self.goal, self.config, self.limits)
