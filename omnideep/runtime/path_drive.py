"""The localisation drive along the mission's own path: a recorded route driven again.

Global localisation needs a drive through the part of the building the map knows: a
robot that wanders off the mapped corridor and room has nothing to match its view against.
The thesis localises on a recorded sequence through a mapped hallway (figure 8.10, 220
frames); our stand-in is the mission's trajectory, driven again from a random point of it
(in a random direction) by a pure-pursuit path follower on the robot's *true* pose, the
role of the person who drove the recorded sequence. The localizer sees none of this: it
gets the odometry and the percepts only.

Steps, as named functions:

1. :func:`resample_path`: the mission's poses, resampled every ``spacing`` metres of arc
   length (turns on the spot collapse to one point);
2. :meth:`PathDrive.start`: a random point of the path (among those the map knows) and a
   direction with the longer way ahead, random heading (the robot first turns to the path);
3. :func:`pure_pursuit`: the unicycle command towards the point ``lookahead`` metres ahead on
   the path; at the path's end the drive turns round and comes back.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from omnideep.sim.robot import wrap_angle

__all__ = ["PathDriveConfig", "resample_path", "pure_pursuit", "PathDrive"]


@dataclass(frozen=True)
class PathDriveConfig:
    """Pure-pursuit settings.

    Attributes:
        spacing: distance between resampled path points, metres.
        lookahead: distance of the pursued point ahead of the robot's path point, metres.
        speed: forward speed on a straight path, m/s.
        max_turn_rate: turn-rate limit, rad/s.
        gain: turn rate per radian of heading error, 1/s.
        turn_in_place: heading error above which the robot turns on the spot, radians.
    """

    spacing: float = 0.25
    lookahead: float = 0.75
    speed: float = 0.35
    max_turn_rate: float = 0.8
    gain: float = 1.5
    turn_in_place: float = 0.8

    def __post_init__(self) -> None:
        for name in ("spacing", "lookahead", "speed", "max_turn_rate", "gain", "turn_in_place"):
            if not getattr(self, name) > 0:
                raise ValueError(f"PathDriveConfig.{name} must be > 0, got {getattr(self, name)}")


def resample_path(poses: np.ndarray, spacing: float) -> np.ndarray:
    """Step 1: points every ``spacing`` metres of arc length along a trajectory.

    Args:
        poses: ``(T, 2+)`` positions (extra columns, e.g. yaw, are ignored), metres.
        spacing: metres between output points.

    Returns:
        ``(M, 2)`` points, ``M >= 1`` (one point for a trajectory that never moved).
    """
    poses = np.asarray(poses, dtype=np.float64)
    if poses.ndim != 2 or poses.shape[1] < 2 or len(poses) == 0:
        raise ValueError(f"poses must be (T, 2+) with T >= 1, got shape {poses.shape}")
    if not spacing > 0:
        raise ValueError(f"spacing must be > 0, got {spacing}")
    xy = poses[:, :2]
    step = np.hypot(*np.diff(xy, axis=0).T) if len(xy) > 1 else np.zeros(0)
    arc = np.concatenate([[0.0], np.cumsum(step)])
    if arc[-1] < spacing:
        return xy[:1].copy()
    keep = np.concatenate([[True], step > 1e-9])
    arc, xy = arc[keep], xy[keep]
    s = np.arange(0.0, arc[-1] + 1e-9, spacing)
    return np.stack([np.interp(s, arc, xy[:, 0]), np.interp(s, arc, xy[:, 1])], axis=1)


def pure_pursuit(pose: np.ndarray, target: np.ndarray, config: PathDriveConfig) -> tuple[float, float]:
    """Step 3: the unicycle command ``(v m/s, w rad/s)`` from ``pose (x, y, yaw)`` towards ``target (x, y)``.

    The turn rate is ``gain`` times the bearing of the target (clipped); the robot turns on
    the spot while that bearing exceeds ``turn_in_place`` and slows with ``cos`` of it otherwise.
    """
    bearing = float(wrap_angle(math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2]))
    w = float(np.clip(config.gain * bearing, -config.max_turn_rate, config.max_turn_rate))
    v = 0.0 if abs(bearing) > config.turn_in_place else config.speed * math.cos(bearing)
    return v, w


class PathDrive:
    """Drives the robot along a path with pure pursuit, turning round at either end.

    Args:
        path: ``(M, 2)`` points (:func:`resample_path`), metres.
        config: pure-pursuit settings.
    """

    def __init__(self, path: np.ndarray, config: PathDriveConfig = PathDriveConfig()) -> None:
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
            raise ValueError(f"path must be (M, 2) with M >= 1, got shape {path.shape}")
        self.path = path
        self.config = config
        self.index = 0
        self.direction = 1

    def start(
        self,
        rng: np.random.Generator,
        mapped: Callable[[np.ndarray], np.ndarray] | None = None,
    ) -> np.ndarray:
        """Step 2: a random start ``(3,)`` pose on the path (a point ``mapped`` accepts, any
        if it accepts none), random heading; the drive heads the way with more path ahead."""
        candidates = np.arange(len(self.path))
        if mapped is not None:
            ok = np.asarray(mapped(self.path), dtype=bool)
            if ok.any():
                candidates = candidates[ok]
        self.index = int(candidates[rng.integers(len(candidates))])
        self.direction = 1 if self.index < (len(self.path) - 1) / 2 else -1
        if rng.random() < 0.5 and 0 < self.index < len(self.path) - 1:
            # either way along the path, as long as a good stretch lies ahead
            ahead = len(self.path) - 1 - self.index if self.direction < 0 else self.index
            if ahead * self.config.spacing >= 3.0:
                self.direction = -self.direction
        x, y = self.path[self.index]
        return np.array([x, y, float(rng.uniform(-math.pi, math.pi))])

    def command(self, pose: np.ndarray) -> tuple[float, float]:
        """The command ``(v, w)`` at the robot's true ``pose``: advance the path point past
        the robot, pursue the point ``lookahead`` ahead of it."""
        cfg = self.config
        last = len(self.path) - 1
        if last == 0:
            return 0.0, 0.0  # a path of one point: nowhere to go
        # the path point nearest the robot among the next few (never backwards)
        window = self.index + self.direction * np.arange(0, 8)
        window = window[(window >= 0) & (window <= last)]
        d = np.hypot(*(self.path[window] - pose[:2]).T)
        self.index = int(window[int(np.argmin(d))])
        if (self.direction > 0 and self.index == last) or (self.direction < 0 and self.index == 0):
            self.direction = -self.direction  # end of the path: turn round
        steps = max(1, round(cfg.lookahead / cfg.spacing))
        target = self.path[int(np.clip(self.index + self.direction * steps, 0, last))]
        return pure_pursuit(pose, target, cfg)
