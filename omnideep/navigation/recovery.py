"""Recovery of a stuck robot: back up along the way it came, then try again.

Not in the thesis (its behaviors never reverse). A robot wedged against a door post, with the
bird's-eye free space closed round it, turns on the spot until the stuck monitor
(:class:`omnideep.navigation.arbitration.ProgressMonitor`) fails the behavior. The floor
behind it is in the camera's blind disc and rarely known free, so a recovery that backs up
into free space seen in the view (nav2's ``BackUp``) does not start. The way the robot
came is free by construction: its footprint has just been there. :class:`Retreat` reverses
along that path (odometry frame) to the point ``distance`` metres back, then the arbiter
restarts the stage.

Steps per frame:

1. **record** (:class:`PathHistory`): the odometry position, whenever it has moved
   ``spacing`` metres since the last point kept;
2. **target** (:func:`retreat_target`): the newest recorded point at least ``distance``
   metres from where the robot is stuck;
3. **reverse** (:func:`retreat_control`): back along the recorded points to it (towards
   the one after the last within ``lookahead``, never one already passed), the robot's
   rear turned to that point::

       e = wrap(atan2(t - p) - (theta + pi))
       w = clip(k_heading e, -w_max, w_max)
       v = -speed (1 - |e| / max_heading)   (0, a turn in place, when |e| >= max_heading)

   until within ``tolerance`` of the target, after ``max_frames`` frames, or as soon as
   the odometry does not follow a reverse command (something behind the robot).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from omnideep.config import check_fields
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, odometry_held
from omnideep.sim.robot import wrap_angle

__all__ = ["RetreatConfig", "PathHistory", "retreat_target", "retreat_control", "Retreat"]


@dataclass(frozen=True)
class RetreatConfig:
    """Parameters of the retreat.

    Attributes:
        distance: how far back along the path the retreat goes, metres.
        speed: reverse speed, m/s.
        k_heading: turn-rate gain on the rear's heading error, 1/s.
        max_heading: a rear heading error at or above this turns in place, radians.
        tolerance: the retreat ends this near its target, metres.
        lookahead: the robot backs towards the recorded point after the last one within
            this distance, metres (it follows the way it came, not the chord to the target).
        max_frames: the retreat ends after this many frames whatever it reached.
        spacing: the path keeps a point each time the robot moved this far, metres.
        history: path points kept (the newest).
    """

    distance: float = 0.5
    speed: float = 0.1
    k_heading: float = 2.5
    max_heading: float = math.radians(30.0)
    tolerance: float = 0.08
    lookahead: float = 0.08
    max_frames: int = 60
    spacing: float = 0.02
    history: int = 500

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "distance": self.distance > 0,
                "speed": self.speed > 0,
                "k_heading": self.k_heading > 0,
                "max_heading": 0 < self.max_heading <= math.pi,
                "tolerance": self.tolerance > 0,
                "lookahead": self.lookahead > 0,
                "max_frames": self.max_frames >= 1,
                "spacing": self.spacing > 0,
                "history": self.history >= 2,
            },
        )


class PathHistory:
    """The robot's recent path in the odometry frame (step 1).

    Args:
        spacing: a new point is kept once the robot moved this far from the last, metres.
        history: points kept (the newest).
    """

    def __init__(self, spacing: float = 0.02, history: int = 500) -> None:
        if not spacing > 0 or history < 2:
            raise ValueError(f"PathHistory needs spacing > 0 and history >= 2, got {spacing}, {history}")
        self.spacing = float(spacing)
        self._points: deque[np.ndarray] = deque(maxlen=int(history))

    def update(self, odometry: np.ndarray) -> None:
        """Record the odometry pose ``(3,)`` if it moved ``spacing`` from the last point."""
        xy = np.asarray(odometry, np.float64)[:2].copy()
        if not self._points or math.hypot(*(xy - self._points[-1])) >= self.spacing:
            self._points.append(xy)

    @property
    def points(self) -> np.ndarray:
        """``(N, 2)`` the kept points, oldest first, metres (odometry frame)."""
        return np.array(self._points, np.float64).reshape(-1, 2)


def _target_index(path: np.ndarray, position: np.ndarray, distance: float) -> int | None:
    """Index of the newest point of ``path`` ``(N, 2)`` at least ``distance`` from
    ``position`` ``(2,)``, or None (a point at the distance to within rounding counts)."""
    if not len(path):
        return None
    d = np.hypot(*(path - np.asarray(position, np.float64)[:2]).T)
    far = np.flatnonzero(d >= distance - 1e-9)
    return None if not len(far) else int(far[-1])


def retreat_target(path: np.ndarray, position: np.ndarray, distance: float) -> np.ndarray | None:
    """Step 2: the newest point of ``path`` at least ``distance`` from ``position``.

    Args:
        path: ``(N, 2)`` points, oldest first, metres.
        position: ``(2,)`` where the robot is, metres.
        distance: metres.

    Returns:
        ``(2,)`` the target, or None when no recorded point is that far.
    """
    p = np.asarray(path, np.float64).reshape(-1, 2)
    k = _target_index(p, position, distance)
    return None if k is None else p[k].copy()


def retreat_control(
    odometry: np.ndarray,
    target: np.ndarray,
    config: RetreatConfig = RetreatConfig(),
    limits: RobotLimits = DEFAULT_LIMITS,
) -> Command:
    """Step 3: the reverse command towards ``target`` (the rear turned to it).

    Args:
        odometry: ``(3,)`` the robot's pose ``(x, y, theta)``, metres and radians.
        target: ``(2,)`` the point to back up to, metres.
        config: speeds and gains.
        limits: velocity limits (``w_max``; ``speed`` is capped at ``v_max``).

    Returns:
        A command with ``v <= 0``.
    """
    o = np.asarray(odometry, np.float64)
    d = np.asarray(target, np.float64)[:2] - o[:2]
    e = float(wrap_angle(math.atan2(d[1], d[0]) - (o[2] + math.pi)))
    w = max(-limits.w_max, min(limits.w_max, config.k_heading * e))
    v = -min(config.speed, limits.v_max) * max(1.0 - abs(e) / config.max_heading, 0.0)
    return Command(v, w)


class Retreat:
    """Backing up along the recorded path (steps 2-3), one frame at a time.

    Args:
        config: parameters.
        limits: velocity limits.
    """

    name = "backing up"

    def __init__(self, config: RetreatConfig = RetreatConfig(), limits: RobotLimits = DEFAULT_LIMITS) -> None:
        self.config = config
        self.limits = limits
        self.target: np.ndarray | None = None
        self._route = np.zeros((0, 2))
        self._next = 0  # the route point aimed at
        self._frames = 0
        self._last: tuple[np.ndarray, float | None, float] | None = None

    @property
    def active(self) -> bool:
        return self.target is not None

    def start(self, path: np.ndarray, odometry: np.ndarray) -> bool:
        """Pick the target on ``path`` ``(N, 2)`` (oldest first) from the pose ``odometry``
        ``(3,)``; returns whether there is one (the retreat is active then). The robot then
        follows the recorded points back to it, newest first."""
        p = np.asarray(path, np.float64).reshape(-1, 2)
        k = _target_index(p, np.asarray(odometry)[:2], self.config.distance)
        self._frames = 0
        self._last = None
        self._next = 0
        if k is None:
            self.target = None
            self._route = np.zeros((0, 2))
            return False
        self.target = p[k].copy()
        self._route = p[k:][::-1].copy()  # the newest point first, the target last
        return True

    def cancel(self) -> None:
        """End the retreat (the behavior ended)."""
        self.target = None

    def step(self, odometry: np.ndarray, time: float | None = None) -> Command | None:
        """This frame's command, or None once the target is reached, time is up, or the
        robot is held (it did not follow the last reverse command: something behind it);
        the retreat is then inactive.

        Args:
            odometry: ``(3,)`` the robot's pose, metres and radians.
            time: the frame's time, seconds (for the held check; None skips it).
        """
        if self.target is None:
            return None
        c = self.config
        self._frames += 1
        o = np.asarray(odometry, np.float64)
        held = False
        if self._last is not None and time is not None:
            last_o, last_t, last_v = self._last
            if last_t is not None and last_v < 0:
                held = odometry_held(last_o, o, -last_v, float(time) - last_t)
        reached = math.hypot(*(self.target - o[:2])) <= c.tolerance
        if reached or held or self._frames > c.max_frames:
            self.target = None
            return None
        # pursue the recorded path backwards: past the last point within the look-ahead
        # (never back to points already passed)
        d = np.hypot(*(self._route[self._next :] - o[:2]).T)
        within = np.flatnonzero(d <= c.lookahead)
        if len(within):
            self._next = min(self._next + int(within[-1]) + 1, len(self._route) - 1)
        aim = self._route[self._next]
        command = retreat_control(o, aim, c, self.limits)
        self._last = (o.copy(), None if time is None else float(time), command.v)
        return command
