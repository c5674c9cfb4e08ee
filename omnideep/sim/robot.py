"""The robot: a Pioneer 3DX footprint driven by unicycle kinematics, and pose arithmetic.

Poses are ``(x, y, yaw)`` rows in the world (or odom) frame, metres and radians, yaw
counter-clockwise from the frame's ``x`` axis (docs/CONVENTIONS.md). Collision checks ask the
world (``Building.is_free``) whether a disc of the robot's footprint radius touches anything.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

__all__ = [
    "PIONEER_RADIUS",
    "FreeSpace",
    "wrap_angle",
    "unicycle_step",
    "pose_compose",
    "pose_between",
    "poses_free",
]

#: Radius of the Pioneer 3DX footprint (its bounding circle), metres.
PIONEER_RADIUS = 0.26


# --------------------------------------------------------------------------------------
# the robot
# --------------------------------------------------------------------------------------


class FreeSpace(Protocol):
    """What collision checks need from a world (``omnideep.sim.building.Building``)."""

    def is_free(self, xy: np.ndarray, radius: float) -> np.ndarray: ...


def _as_poses(pose: np.ndarray, name: str) -> np.ndarray:
    p = np.asarray(pose, dtype=np.float64)
    if p.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3) as (x, y, yaw), got {p.shape}")
    return p


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped to ``(-pi, pi]`` radians (same shape)."""
    a = np.asarray(angle, dtype=np.float64)
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def unicycle_step(
    pose: np.ndarray, v: np.ndarray | float, omega: np.ndarray | float, dt: float
) -> np.ndarray:
    """Integrate unicycle kinematics exactly over ``dt`` seconds at constant controls.

    With ``omega != 0`` the robot moves on a circular arc of radius ``v / omega``::

        x' = x + v/omega (sin(yaw + omega dt) - sin(yaw))
        y' = y - v/omega (cos(yaw + omega dt) - cos(yaw))
        yaw' = yaw + omega dt

    and on a straight line for ``omega = 0`` (the series limit is used for tiny ``omega``).

    Args:
        pose: ``(..., 3)`` poses ``(x, y, yaw)``, metres and radians.
        v: forward speed, m/s (broadcast against ``pose[..., 0]``).
        omega: turn rate, rad/s, counter-clockwise positive.
        dt: time step, seconds.

    Returns:
        ``(..., 3)`` poses after ``dt``, yaw wrapped to ``(-pi, pi]``.
    """
    p = _as_poses(pose, "pose")
    x, y, yaw = p[..., 0], p[..., 1], p[..., 2]
    v = np.asarray(v, dtype=np.float64)
    omega = np.asarray(omega, dtype=np.float64)
    dyaw = omega * dt
    # Step 1: chord length and direction of the arc (the chord leaves at yaw + dyaw / 2).
    half = 0.5 * dyaw
    small = np.abs(half) < 1e-6
    sinc = np.where(small, 1.0 - half * half / 6.0, np.sin(half) / np.where(small, 1.0, half))
    chord = v * dt * sinc
    heading = yaw + half
    # Step 2: move along the chord and turn.
    return np.stack(
        np.broadcast_arrays(
            x + chord * np.cos(heading), y + chord * np.sin(heading), wrap_angle(yaw + dyaw)
        ),
        axis=-1,
    )


def pose_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a (+) b``: the pose ``b`` (expressed in the frame of pose ``a``) in ``a``'s parent frame.

    Args:
        a, b: ``(..., 3)`` poses.

    Returns:
        ``(..., 3)`` poses.
    """
    a = _as_poses(a, "a")
    b = _as_poses(b, "b")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack([x, y, wrap_angle(a[..., 2] + b[..., 2])], axis=-1)


def pose_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``a^-1 (+) b``: pose ``b`` expressed in the frame of pose ``a`` (both in one parent frame)."""
    a = _as_poses(a, "a")
    b = _as_poses(b, "b")
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)


def poses_free(world: FreeSpace, poses: np.ndarray, radius: float = PIONEER_RADIUS) -> np.ndarray:
    """Whether the robot's footprint disc at each pose touches nothing.

    Args:
        world: anything with ``is_free(xy (N, 2), radius) -> (N,) bool`` (a ``Building``).
        poses: ``(N, 3)`` or ``(N, 2)`` robot positions, metres.
        radius: footprint radius, metres.

    Returns:
        ``(N,)`` bool.
    """
    p = np.asarray(poses, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ValueError(f"poses must have shape (N, 3) or (N, 2), got {p.shape}")
    return np.asarray(world.is_free(p[:, :2], radius), dtype=bool)
