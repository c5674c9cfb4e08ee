"""The footprint guard: the last check of every command against what is near the robot.

Obstacle avoidance (:mod:`omnideep.navigation.avoidance`) looks along the strip ahead of the
robot; an obstacle *beside* it, a door post it is threading past, lies outside that strip,
and a forward step towards it sweeps the robot's disc into the post (tuning building 20029:
a post at -70 to -90 degrees, 0.28 m from the robot's centre, behind the laser's 180-degree
view and in the camera's blind disc, where the remembered grid placed it 3-5 cm too far or
not at all). The guard predicts where one frame of the command takes the robot's disc and
refuses a command that brings the disc nearer than ``radius + margin`` to an obstacle point
it is approaching:

1. **obstacles**: the bird's-eye grid's obstacle cells (:func:`grid_obstacles`) and the sonar
   ring's near echoes (:func:`sonar_echoes`; the Pioneer's 16 sonars cover the sides the
   laser and the camera miss);
2. **predict**: the unicycle pose after ``horizon`` seconds at ``(v, w)``;
3. **check**: a point that ends nearer than ``radius + margin`` to the predicted centre
   *and* nearer than it is now encroaches (points the robot moves away from never block it;
   points well inside the footprint are perception noise or a bump the arbiter remembered
   where the robot now stands);
4. **fall back**: a turn in place away from the nearest encroached point, which turns it
   behind the robot (a disc turning on the spot cannot hit anything). Within one frame the
   turn rate moves the disc by millimetres: the forward step is what encroaches, so
   dropping the turn is no fallback.

Only forward commands are guarded: the robot reverses only to back up along the way it came
(:mod:`omnideep.navigation.recovery`), where its footprint has just been, and the cells behind
it are the remembered grid's, with the bumps the arbiter marked ahead of where it stood.

This is the admissibility test of a dynamic window approach (Fox, Burgard and Thrun 1997)
applied to the single command the behaviors chose, not a search over commands; it is not
in the thesis, whose robot had bumpers.
"""

from __future__ import annotations

import math

import numpy as np

from omnideep.navigation.command import Command
from omnideep.navigation.perception import birdseye_xy
from omnideep.sim.sonar import SONAR_RING

__all__ = ["grid_obstacles", "sonar_echoes", "encroached", "guard_command"]


def _after(v: float, w: float, horizon: float) -> tuple[float, float]:
    """The robot-frame position ``(x, y)`` after ``horizon`` seconds of ``(v, w)``, metres."""
    if abs(w) < 1e-9:
        return v * horizon, 0.0
    a = w * horizon
    return v / w * math.sin(a), v / w * (1.0 - math.cos(a))


def grid_obstacles(free: np.ndarray, resolution: float, free_threshold: float = 0.5) -> np.ndarray:
    """The robot-frame ``(x, y)`` of the obstacle cells of a bird's-eye grid, metres.

    Args:
        free: ``(H_b, W_b)`` free probability, robot frame, ``NaN`` unknown (not an obstacle).
        resolution: metres per cell.
        free_threshold: free probability below which a cell is an obstacle.

    Returns:
        ``(N, 2)`` cell centres.
    """
    f = np.asarray(free, np.float64)
    if f.ndim != 2:
        raise ValueError(f"free must be (H_b, W_b), got shape {f.shape}")
    x, y = birdseye_xy(f.shape, resolution)
    with np.errstate(invalid="ignore"):
        hit = np.isfinite(f) & (f < free_threshold)
    return np.stack([x[hit], y[hit]], axis=1)


def sonar_echoes(ranges: np.ndarray, *, max_range: float, within: float = 1.0) -> np.ndarray:
    """The robot-frame ``(x, y)`` of the Pioneer sonar ring's echoes nearer than ``within``.

    Each echo is put on its transducer's axis (:data:`omnideep.sim.sonar.SONAR_RING`) at the
    reading's range: the nearest surface in the 15-degree cone is somewhere on that arc.

    Args:
        ranges: ``(16,)`` readings in ring order, metres.
        max_range: a reading at or beyond this is no echo, metres.
        within: readings from this range on are left out, metres.

    Returns:
        ``(N, 2)`` echo points, metres.
    """
    r = np.asarray(ranges, np.float64)
    if r.shape != (len(SONAR_RING),):
        raise ValueError(f"sonar ranges must be ({len(SONAR_RING)},), got shape {r.shape}")
    keep = np.isfinite(r) & (r < min(max_range, within))
    ring = SONAR_RING[keep]
    a = np.radians(ring[:, 2])
    return ring[:, :2] + r[keep, None] * np.stack([np.cos(a), np.sin(a)], axis=1)


def encroached(
    points: np.ndarray,
    command: Command,
    *,
    horizon: float,
    radius: float,
    margin: float,
    ignore_within: float,
) -> np.ndarray:
    """The obstacle points one step of ``command`` brings within ``radius + margin``.

    Args:
        points: ``(N, 2)`` robot-frame obstacle points (:func:`grid_obstacles`,
            :func:`sonar_echoes`), metres.
        command: the command, m/s and rad/s.
        horizon: how long the command runs, seconds (one frame).
        radius: the robot's footprint radius, metres.
        margin: clearance kept beyond the footprint, metres.
        ignore_within: points nearer the centre than this (inside the footprint) are noise,
            metres.

    Returns:
        ``(M, 2)`` the encroached points (``M = 0``: the command is admissible).
    """
    pts = np.asarray(points, np.float64).reshape(-1, 2)
    d0 = np.hypot(pts[:, 0], pts[:, 1])
    px, py = _after(command.v, command.w, horizon)
    reach = radius + margin
    near = (d0 <= reach + math.hypot(px, py)) & (d0 >= ignore_within)
    pts, d0 = pts[near], d0[near]
    d1 = np.hypot(pts[:, 0] - px, pts[:, 1] - py)
    return pts[(d1 < reach) & (d1 < d0 - 1e-9)]


def guard_command(
    points: np.ndarray,
    command: Command,
    *,
    horizon: float,
    radius: float,
    margin: float,
    turn_rate: float,
    ignore_within: float,
) -> tuple[Command, str | None]:
    """``command`` if admissible, else the turn away (module docstring).

    Args:
        points, horizon, radius, margin, ignore_within: as :func:`encroached`.
        command: the command the behaviors chose.
        turn_rate: the turn in place's rate when the robot must turn away, rad/s (the
            command's own rate when larger).

    Returns:
        ``(command, None)`` when it is admissible (or does not drive forward), else
        ``(fallback, why)``.
    """
    if command.v <= 0.0:
        return command, None
    cells = encroached(
        points, command, horizon=horizon, radius=radius, margin=margin, ignore_within=ignore_within
    )
    if len(cells) == 0:
        return command, None
    nearest = cells[np.argmin(np.hypot(cells[:, 0], cells[:, 1]))]
    where = (
        f"{math.hypot(*nearest):.2f} m away at "
        f"{math.degrees(math.atan2(nearest[1], nearest[0])):.0f} deg"
    )
    # Turn the obstacle behind the robot: one on the right by a left (counter-clockwise) turn.
    rate = max(abs(command.w), turn_rate)
    return Command(0.0, rate if nearest[1] < 0.0 else -rate), (
        f"footprint guard: turning away from the obstacle {where}"
    )
