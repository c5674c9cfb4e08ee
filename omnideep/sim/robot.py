"""The robot: a Pioneer 3DX footprint driven by unicycle kinematics, and pose arithmetic.

Poses are ``(x, y, yaw)`` rows in the world (or odom) frame, metres and radians, yaw
counter-clockwise from the frame's ``x`` axis (docs/CONVENTIONS.md). Collision checks ask the
world (``Building.is_free``) whether a disc of the robot's footprint radius touches anything.

This module also holds :func:`config_from_dict`, the typed-dataclass loader every sensor and
rig config of ``omnideep.sim`` uses (unknown keys are rejected with an error naming them).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any, Protocol

import numpy as np

__all__ = [
    "PIONEER_RADIUS",
    "FreeSpace",
    "wrap_angle",
    "unicycle_step",
    "pose_compose",
    "pose_between",
    "poses_free",
    "config_from_dict",
    "config_to_dict",
]

#: Radius of the Pioneer 3DX footprint (its bounding circle), metres.
PIONEER_RADIUS = 0.26


# --------------------------------------------------------------------------------------
# typed configs
# --------------------------------------------------------------------------------------


def _coerce(tp: Any, value: Any, where: str) -> Any:
    """``value`` converted to the annotated type ``tp``; a mismatch raises naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except (TypeError, ValueError) as e:
                errors.append(str(e))
        raise TypeError(f"{where}: {value!r} matches none of {tp} ({'; '.join(errors)})")
    if tp is Any:
        return value
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ValueError(f"{where}: must be one of {list(allowed)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise TypeError(
                f"{where}: expected a mapping for {tp.__name__}, got {type(value).__name__}"
            )
        loader = getattr(tp, "from_dict", None)
        return (
            loader(value, source=where)
            if loader is not None
            else config_from_dict(tp, value, source=where)
        )
    if tp is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{where}: expected a bool, got {value!r}")
        return bool(value)
    if tp is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{where}: expected an int, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)
        ):
            raise TypeError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise TypeError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise TypeError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(
            _coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise TypeError(f"{where}: expected a mapping, got {type(value).__name__}")
        return dict(value)
    raise TypeError(f"{where}: unsupported config field type {tp}")


def config_from_dict(
    cls: type, data: Mapping[str, Any], *, source: str | None = None, base: Any = None
) -> Any:
    """Build the config dataclass ``cls`` from a (YAML/JSON) mapping.

    Fields are converted to their annotated types (ints are accepted for floats, lists for
    tuples, mappings for nested config dataclasses); missing fields take their defaults.

    Args:
        cls: a dataclass type.
        data: the mapping, e.g. from ``yaml.safe_load``.
        source: where the mapping came from (a file or a dotted key), for error messages.
        base: an instance of ``cls`` giving the values of the fields ``data`` leaves out
            (default: the dataclass defaults).

    Raises:
        ValueError: for an unknown field (the message names it and lists the known ones).
        TypeError: for a value of the wrong type (the message names the field).
    """
    source = source or cls.__name__
    if not isinstance(data, Mapping):
        raise TypeError(
            f"{source}: expected a mapping for {cls.__name__}, got {type(data).__name__}"
        )
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(
            f"{source}: unknown field(s) {unknown} for {cls.__name__} (known: {sorted(known)})"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {name: _coerce(hints[name], value, f"{source}.{name}") for name, value in data.items()}
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{source}: {e}") from e


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config dataclass as a JSON/YAML-ready dict (tuples become lists); inverse of
    :func:`config_from_dict`."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(config)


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
