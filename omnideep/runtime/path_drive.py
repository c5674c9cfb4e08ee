"""The localisation drive: the mission's own route, replayed as a recorded sequence.

Global localisation needs a drive through the part of the building the map knows: a robot
that wanders off the mapped corridor and room has nothing to match its view against. The
thesis localises on a recorded sequence through a mapped hallway (figure 8.10, 220 frames);
ours is the mission's trajectory, replayed pose by pose from a random frame of it (the
robot is driven exactly along its path, at the mission's speeds and turns, without the
frames it stood still, and each turn on the spot by its net rotation; every frame is
rendered afresh and the odometry gets fresh noise). The localizer sees none of this: it
gets the odometry and the percepts only.

A turn on the spot is replayed as its net rotation at its own rate: the arbiter's look
around (a full turn to check a place, docs/navigation.md) nets to nothing, and replayed it
gave the filter 40 frames of one view, weighed every 0.3 rad, and took those frames from the
kidnapped-robot trial (benchmark buildings: kidnaps recovered 0.9 -> 0.3 before this).

Steps, as named methods of :class:`RouteReplay`:

1. ``start``: a random frame of the route (one whose position the map knows, with at least
   ``steps`` frames after it when the route is long enough);
2. ``advance``: the next recorded pose (the last one held once the route ends).

A pure-pursuit follower of the route (session 4's first version) cut the corners of
doorways the mission had threaded with door passing and stuck on a door post; a replay
cannot.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from omnideep.sim.robot import wrap_angle

__all__ = ["RouteReplay", "net_turns"]

#: A frame that moved at most this far stood still or turned on the spot, metres.
STILL = 0.005


def net_turns(trajectory: np.ndarray, still: float = STILL) -> np.ndarray:
    """``trajectory`` ``(T, 3)`` with every run of turns on the spot (frames that moved at
    most ``still`` metres each) replaced by its net rotation at the run's largest turn per
    frame, and its net creep at most ``still`` per frame (a full turn on the spot nets to no
    frame at all)."""
    out = [trajectory[0]]
    i, n = 1, len(trajectory)
    while i < n:
        if math.hypot(*(trajectory[i, :2] - trajectory[i - 1, :2])) > still:
            out.append(trajectory[i])
            i += 1
            continue
        j = i
        while j < n and math.hypot(*(trajectory[j, :2] - trajectory[j - 1, :2])) <= still:
            j += 1
        start, end = trajectory[i - 1], trajectory[j - 1]
        rate = float(np.max(np.abs(wrap_angle(np.diff(trajectory[i - 1 : j, 2])))))
        net = float(wrap_angle(end[2] - start[2]))
        # a creep during the run is kept too, at most `still` per frame
        creep = math.hypot(*(end[:2] - start[:2]))
        frames = max(
            int(math.ceil(abs(net) / rate - 1e-9)) if rate > 0 else 0,
            int(math.ceil(creep / still - 1e-9)),
        )
        for k in range(1, frames + 1):
            f = k / frames
            xy = start[:2] + f * (end[:2] - start[:2])
            out.append(np.array([xy[0], xy[1], float(wrap_angle(start[2] + net * f))]))
        i = j
    return np.stack(out)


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
            trajectory = trajectory[np.concatenate([[True], (step > STILL) | (turn > 0.01)])]
            trajectory = net_turns(trajectory)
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
