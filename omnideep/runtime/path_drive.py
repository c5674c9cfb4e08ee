"""The localisation drive: the mission's own route, replayed as a recorded sequence.

Global localisation needs a drive through the part of the building the map knows: a robot
that wanders off the mapped corridor and room has nothing to match its view against. The
thesis localises on a recorded sequence through a mapped hallway (figure 8.10, 220 frames);
ours is the mission's trajectory, replayed pose by pose from a random frame of it (the
robot is driven exactly along its path, at the mission's speeds and turns, without the
frames it stood still; every frame is rendered afresh and the odometry gets fresh noise). The localizer sees none of
this: it gets the odometry and the percepts only.

Steps, as named methods of :class:`RouteReplay`:

1. ``start``: a random frame of the route (one whose position the map knows, with at least
   ``steps`` frames after it when the route is long enough);
2. ``advance``: the next recorded pose (the last one held once the route ends).

A pure-pursuit follower of the route (session 4's first version) cut the corners of
doorways the mission had threaded with door passing and stuck on a door post; a replay
cannot.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from omnideep.sim.robot import wrap_angle

__all__ = ["RouteReplay"]


class RouteReplay:
    """The mission's poses, replayed from a random frame.

    Args:
        trajectory: ``(T, 3)`` poses ``(x, y, yaw)`` of the mission, one per frame (metres,
            radians), world frame; frames that moved less than 5 mm and turned less than
            0.01 rad since the previous one are dropped.
        steps: frames the drive should last (a start leaves that many after it if it can).
    """

    def __init__(self, trajectory: np.ndarray, steps: int) -> None:
        trajectory = np.asarray(trajectory, dtype=np.float64)
        if trajectory.ndim != 2 or trajectory.shape[1] != 3 or len(trajectory) == 0:
            raise ValueError(f"trajectory must be (T, 3) with T >= 1, got shape {trajectory.shape}")
        if steps < 0:
            raise ValueError(f"steps must be >= 0, got {steps}")
        if len(trajectory) > 1:
            # frames where the robot stood still are dropped (the end checks' pauses, waits
            # for the door EKF): a recording triggered by motion, as the filter learns
            # nothing from a robot at rest (it measures only after moving)
            step = np.hypot(*np.diff(trajectory[:, :2], axis=0).T)
            turn = np.abs(wrap_angle(np.diff(trajectory[:, 2])))
            trajectory = trajectory[np.concatenate([[True], (step > 0.005) | (turn > 0.01)])]
        self.trajectory = trajectory
        self.steps = int(steps)
        self.index = 0

    def start(
        self,
        rng: np.random.Generator,
        mapped: Callable[[np.ndarray], np.ndarray] | None = None,
        *,
        remaining: int | None = None,
    ) -> np.ndarray:
        """Step 1: jump to a random frame and return its ``(3,)`` pose.

        Args:
            rng: random generator.
            mapped: ``(N, 2) world xy -> (N,) bool``, positions the map knows as free (all
                frames when it accepts none).
            remaining: frames the drive still needs after the start (default ``steps``);
                frames leaving fewer are avoided when the route allows.
        """
        need = self.steps if remaining is None else int(remaining)
        n = len(self.trajectory)
        candidates = np.arange(n)
        if mapped is not None:
            ok = np.asarray(mapped(self.trajectory[:, :2]), dtype=bool)
            if ok.any():
                candidates = candidates[ok]
        room = candidates[candidates <= n - 1 - need]
        if len(room):
            candidates = room
        self.index = int(candidates[rng.integers(len(candidates))])
        return self.trajectory[self.index].copy()

    def advance(self) -> np.ndarray:
        """Step 2: the next recorded ``(3,)`` pose (the last one once the route ends)."""
        self.index = min(self.index + 1, len(self.trajectory) - 1)
        return self.trajectory[self.index].copy()
