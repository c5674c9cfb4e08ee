"""Robot trajectories through a building: COLD-like tours, in-place rotations, random poses.

A *tour* (like the COLD database's sequences) drives the robot at 0.3-0.5 m/s between the
building's waypoints, through rooms, corridors, doorways and halls, with frames at ~5 Hz:

1. **clearance map**: the distance (metres) from each free cell of ``Building.free_map`` to the
   nearest obstacle; cells with less clearance than the robot radius plus a margin are
   untraversable (the grid inflated by the robot's footprint);
2. **plan**: Dijkstra on the 8-connected grid (``skimage.graph.MCP_Geometric``) from the
   robot to every cell, with a cost per metre that grows near obstacles (keeps paths in the
   middle of corridors and doorways); the next goal is a reachable waypoint of the place
   category the tour has seen least so far, preferring near ones;
3. **follow**: a pure-pursuit controller steers the unicycle model along the planned path
   (turning in place first where the path starts behind the robot); every pose is checked
   with ``Building.is_free`` and a leg that would touch anything is dropped;
4. **rotate**: at some goals the robot turns 360 deg in place (frames for self-supervised
   label registration).

Controls run at ``control_rate_hz`` (an integer multiple of ``frame_rate_hz``); every leg is
padded to whole frames so that rotations start on a frame and cover exactly ``2 pi``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, Literal, Protocol

import cv2
import numpy as np
from skimage.graph import MCP_Geometric

from omnideep.config import config_from_dict
from omnideep.sim.robot import (
    PIONEER_RADIUS,
    poses_free,
    unicycle_step,
    wrap_angle,
)

__all__ = [
    "TrajectoryConfig",
    "Trajectory",
    "NavigableWorld",
    "clearance_map",
    "plan_path",
    "follow_path",
    "rotate_in_place",
    "random_free_poses",
    "tour",
    "generate_trajectory",
]


class NavigableWorld(Protocol):
    """What trajectory generation needs from a world (``omnideep.sim.building.Building``)."""

    map_origin: tuple[float, float]
    map_resolution: float
    free_map: np.ndarray
    waypoints: np.ndarray

    def is_free(self, xy: np.ndarray, radius: float) -> np.ndarray: ...

    def place_at(self, xy: np.ndarray) -> np.ndarray: ...


@dataclass(frozen=True)
class TrajectoryConfig:
    """How the robot moves through a building.

    Attributes:
        kind: ``"tour"`` (COLD-like drive between waypoints, with in-place rotations),
            ``"rotation"`` (one 360 deg turn at a random free pose) or ``"random"``
            (independent random collision-free poses).
        num_frames: frames in the sequence.
        frame_rate_hz: frames per second.
        control_rate_hz: controller rate, Hz (an integer multiple of ``frame_rate_hz``).
        speed_range: ``(min, max)`` forward speed of a leg, m/s (drawn per leg).
        max_turn_rate: largest turn rate while driving, rad/s.
        rotation_rate: turn rate of in-place 360 deg rotations, rad/s.
        rotation_probability: chance of a 360 deg rotation at each reached goal.
        lookahead: pure-pursuit look-ahead distance, metres.
        robot_radius: footprint radius, metres.
        clearance_margin: extra clearance the planner keeps where it can, metres.
        clearance_weight: cost per metre of travel at 1 m from obstacles, relative to 1 in the
            open (``cost = 1 + clearance_weight / clearance``).
        goal_tolerance: distance at which a goal counts as reached, metres.
    """

    kind: Literal["tour", "rotation", "random"] = "tour"
    num_frames: int = 200
    frame_rate_hz: float = 5.0
    control_rate_hz: float = 20.0
    speed_range: tuple[float, float] = (0.3, 0.5)
    max_turn_rate: float = 0.8
    rotation_rate: float = 0.6
    rotation_probability: float = 0.15
    lookahead: float = 0.45
    robot_radius: float = PIONEER_RADIUS
    clearance_margin: float = 0.08
    clearance_weight: float = 0.5
    goal_tolerance: float = 0.15

    def __post_init__(self) -> None:
        if self.kind not in ("tour", "rotation", "random"):
            raise ValueError(
                f"TrajectoryConfig.kind must be 'tour', 'rotation' or 'random', got {self.kind!r}"
            )
        if self.num_frames < 1 or self.frame_rate_hz <= 0:
            raise ValueError(
                f"TrajectoryConfig: need num_frames >= 1 and frame_rate_hz > 0, got {self}"
            )
        ratio = self.control_rate_hz / self.frame_rate_hz
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-9:
            raise ValueError(
                f"TrajectoryConfig.control_rate_hz ({self.control_rate_hz}) must be an integer multiple of "
                f"frame_rate_hz ({self.frame_rate_hz})"
            )
        if not 0 < self.speed_range[0] <= self.speed_range[1]:
            raise ValueError(
                f"TrajectoryConfig.speed_range must be 0 < min <= max, got {self.speed_range}"
            )
        if min(self.max_turn_rate, self.rotation_rate, self.lookahead, self.robot_radius) <= 0:
            raise ValueError(
                f"TrajectoryConfig: turn rates, lookahead and robot_radius must be > 0, got {self}"
            )
        if (
            not 0 <= self.rotation_probability <= 1
            or self.clearance_margin < 0
            or self.clearance_weight < 0
        ):
            raise ValueError(
                f"TrajectoryConfig: invalid rotation_probability or clearance settings: {self}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "trajectory") -> TrajectoryConfig:
        return config_from_dict(cls, data, source=source)

    @property
    def steps_per_frame(self) -> int:
        return int(round(self.control_rate_hz / self.frame_rate_hz))


@dataclass
class Trajectory:
    """Robot poses at the frame times of a sequence.

    Attributes:
        poses: ``(K, 3)`` float64 ``(x, y, yaw)`` world poses.
        times: ``(K,)`` float64 seconds from the start.
        rotating: ``(K,)`` bool, frames inside an in-place 360 deg rotation.
    """

    poses: np.ndarray
    times: np.ndarray
    rotating: np.ndarray

    def __len__(self) -> int:
        return len(self.poses)


# --------------------------------------------------------------------------------------
# grid helpers
# --------------------------------------------------------------------------------------


def clearance_map(free_map: np.ndarray, resolution: float) -> np.ndarray:
    """Distance (metres) from each cell centre to the nearest non-free cell (0 on obstacles).

    Args:
        free_map: ``(rows, cols)`` bool, ``True`` where free.
        resolution: metres per cell.

    Returns:
        ``(rows, cols)`` float32; a robot of radius ``r`` centred in a cell touches nothing
        where the value is ``>= r + resolution / 2`` (the obstacle cell's half width).
    """
    free = np.asarray(free_map)
    if free.ndim != 2:
        raise ValueError(f"free_map must be (rows, cols), got {free.shape}")
    padded = np.pad(free.astype(np.uint8), 1)  # the map's outside is an obstacle
    dist = cv2.distanceTransform(padded, cv2.DIST_L2, cv2.DIST_MASK_PRECISE)[1:-1, 1:-1]
    return (dist * resolution).astype(np.float32)


def _to_cell(world: NavigableWorld, xy: np.ndarray) -> np.ndarray:
    """World ``(N, 2)`` metres -> ``(N, 2)`` int ``(row j, col i)`` (row 0 at the map's bottom)."""
    ij = np.floor(
        (np.asarray(xy, np.float64) - np.asarray(world.map_origin)) / world.map_resolution
    ).astype(np.int64)
    return ij[:, ::-1]


def _to_world(world: NavigableWorld, cells: np.ndarray) -> np.ndarray:
    """``(N, 2)`` ``(row j, col i)`` -> world cell centres ``(N, 2)``."""
    cells = np.asarray(cells, np.float64)
    return np.asarray(world.map_origin) + (cells[:, ::-1] + 0.5) * world.map_resolution


class _Planner:
    """Dijkstra on the traversable cells (step 1-2 of the module docstring)."""

    def __init__(self, world: NavigableWorld, config: TrajectoryConfig) -> None:
        self.world = world
        self.clearance = clearance_map(world.free_map, world.map_resolution)
        half = world.map_resolution / 2
        base = config.robot_radius + half
        self.ok = self.clearance >= base
        with_margin = self.clearance >= base + config.clearance_margin
        cost = 1.0 + config.clearance_weight / np.maximum(self.clearance, 1e-3)
        # Cells that keep the margin are preferred strongly; tight passages stay passable.
        cost = np.where(with_margin, cost, cost * 20.0)
        self.cost = np.where(self.ok, cost, np.inf).astype(np.float64)
        self.mcp = MCP_Geometric(self.cost, fully_connected=True)

    def cell_ok(self, cells: np.ndarray) -> np.ndarray:
        rows, cols = self.ok.shape
        j, i = cells[:, 0], cells[:, 1]
        inside = (j >= 0) & (j < rows) & (i >= 0) & (i < cols)
        out = np.zeros(len(cells), bool)
        out[inside] = self.ok[j[inside], i[inside]]
        return out

    def costs_from(self, xy: np.ndarray) -> np.ndarray | None:
        """Cumulative path cost (cell units) from ``xy`` to every cell; ``None`` if ``xy`` is blocked."""
        cell = _to_cell(self.world, np.asarray(xy, np.float64)[None, :2])
        if not self.cell_ok(cell)[0]:
            return None
        costs, _ = self.mcp.find_costs([tuple(cell[0])])
        return costs

    def path_to(self, goal_xy: np.ndarray) -> np.ndarray:
        """World path ``(M, 2)`` to ``goal_xy`` from the last :meth:`costs_from` start."""
        cell = _to_cell(self.world, np.asarray(goal_xy, np.float64)[None, :2])[0]
        return _to_world(self.world, np.asarray(self.mcp.traceback(tuple(cell))))


def plan_path(
    world: NavigableWorld,
    start_xy: np.ndarray,
    goal_xy: np.ndarray,
    config: TrajectoryConfig | None = None,
) -> np.ndarray | None:
    """A collision-free grid path between two points (Dijkstra on the inflated grid).

    Args:
        world: the building (``free_map``, ``map_origin``, ``map_resolution``).
        start_xy, goal_xy: ``(2,)`` world points, metres.
        config: robot radius and cost settings (defaults if ``None``).

    Returns:
        ``(M, 2)`` world cell centres from start to goal, or ``None`` if the goal is unreachable.
    """
    planner = _Planner(world, config or TrajectoryConfig())
    costs = planner.costs_from(np.asarray(start_xy, np.float64))
    if costs is None:
        return None
    goal_cell = _to_cell(world, np.asarray(goal_xy, np.float64)[None, :2])
    if not planner.cell_ok(goal_cell)[0] or not np.isfinite(costs[tuple(goal_cell[0])]):
        return None
    return planner.path_to(goal_xy)


# --------------------------------------------------------------------------------------
# motion
# --------------------------------------------------------------------------------------


def follow_path(
    path: np.ndarray,
    pose: np.ndarray,
    config: TrajectoryConfig,
    speed: float,
    *,
    lookahead: float | None = None,
    max_time: float | None = None,
) -> np.ndarray:
    """Drive the unicycle along ``path`` with a pure-pursuit controller.

    Steps per control tick: find the path point nearest the robot (never going back), take
    the first point at least ``lookahead`` ahead of it as the carrot, turn in place if the
    carrot is more than 60 deg off the heading, else steer with the pure-pursuit curvature
    ``2 sin(alpha) / lookahead`` (slowing down where the turn rate would exceed the limit).

    Args:
        path: ``(M, 2)`` world points, metres.
        pose: ``(3,)`` start pose.
        config: rates, speed limits and goal tolerance.
        speed: cruise speed of this leg, m/s.
        lookahead: look-ahead distance (default ``config.lookahead``), metres.
        max_time: give up after this many seconds (default: generous for the path length).

    Returns:
        ``(T, 3)`` poses at the control rate, the start pose first.
    """
    path = np.asarray(path, np.float64)
    if path.ndim != 2 or path.shape[1] != 2 or len(path) == 0:
        raise ValueError(f"path must have shape (M, 2) with M >= 1, got {path.shape}")
    look = config.lookahead if lookahead is None else lookahead
    dt = 1.0 / config.control_rate_hz
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))) if len(path) > 1 else 0.0
    max_time = (
        max_time
        if max_time is not None
        else 3.0 * length / speed + 4 * math.pi / config.max_turn_rate + 5.0
    )
    goal = path[-1]
    p = np.asarray(pose, np.float64).copy()
    out = [p.copy()]
    nearest = 0
    for _ in range(int(max_time / dt)):
        to_goal = math.hypot(goal[0] - p[0], goal[1] - p[1])
        if to_goal < config.goal_tolerance:
            break
        # Step 1: nearest path point ahead (a window keeps it from jumping back).
        window = path[nearest : nearest + 40]
        nearest += int(np.argmin(np.sum((window - p[:2]) ** 2, axis=1)))
        # Step 2: the carrot.
        d = np.hypot(path[nearest:, 0] - p[0], path[nearest:, 1] - p[1])
        far = np.flatnonzero(d >= look)
        carrot = path[nearest + far[0]] if len(far) else goal
        alpha = float(wrap_angle(math.atan2(carrot[1] - p[1], carrot[0] - p[0]) - p[2]))
        # Step 3: controls.
        if abs(alpha) > math.radians(60.0):
            v, omega = 0.0, math.copysign(config.max_turn_rate, alpha)
        else:
            dist = max(math.hypot(carrot[0] - p[0], carrot[1] - p[1]), 1e-6)
            v = min(speed, 0.5 * to_goal + 0.1)
            curvature = 2.0 * math.sin(alpha) / dist
            omega = v * curvature
            if abs(omega) > config.max_turn_rate:
                omega = math.copysign(config.max_turn_rate, omega)
                v = abs(omega / curvature)
        # Step 4: integrate the unicycle.
        p = unicycle_step(p, v, omega, dt)
        out.append(p.copy())
    return np.stack(out)


def rotate_in_place(
    pose: np.ndarray, rate: float, step_rate_hz: float, *, direction: int = 1
) -> np.ndarray:
    """A 360 deg turn in place: poses from ``yaw`` to ``yaw + direction * 2 pi`` (both included).

    Args:
        pose: ``(3,)`` start pose.
        rate: largest turn rate, rad/s (the step is shortened to divide 2 pi evenly).
        step_rate_hz: poses per second.
        direction: +1 counter-clockwise, -1 clockwise.

    Returns:
        ``(n + 1, 3)`` poses, yaw wrapped to ``(-pi, pi]``; unwrapped they cover exactly ``2 pi``.
    """
    if direction not in (1, -1) or rate <= 0 or step_rate_hz <= 0:
        raise ValueError(
            f"rotate_in_place: need direction +-1, rate > 0, step_rate_hz > 0, got {direction}, {rate}, {step_rate_hz}"
        )
    n = math.ceil(2 * math.pi / (rate / step_rate_hz))
    yaw = pose[2] + direction * np.linspace(0.0, 2 * math.pi, n + 1)
    out = np.repeat(np.asarray(pose, np.float64)[None, :], n + 1, axis=0)
    out[:, 2] = wrap_angle(yaw)
    return out


def random_free_poses(
    world: NavigableWorld, n: int, rng: np.random.Generator, *, radius: float = PIONEER_RADIUS
) -> np.ndarray:
    """``n`` random collision-free poses ``(n, 3)`` (position uniform over the free floor, yaw uniform)."""
    clearance = clearance_map(world.free_map, world.map_resolution)
    cells = np.argwhere(clearance >= radius + world.map_resolution)
    if len(cells) == 0:
        raise ValueError(
            f"random_free_poses: no free cell has room for a robot of radius {radius} m"
        )
    out = np.empty((0, 3))
    for _ in range(100):
        k = n - len(out)
        pick = cells[rng.integers(0, len(cells), size=2 * k)]
        xy = _to_world(world, pick) + rng.uniform(-0.5, 0.5, size=(2 * k, 2)) * world.map_resolution
        yaw = rng.uniform(-math.pi, math.pi, size=2 * k)
        cand = np.concatenate([xy, yaw[:, None]], axis=1)
        out = np.concatenate([out, cand[poses_free(world, cand, radius)][:k]])
        if len(out) == n:
            return out
    raise RuntimeError(f"random_free_poses: found only {len(out)} of {n} free poses")


# --------------------------------------------------------------------------------------
# tours
# --------------------------------------------------------------------------------------


def _pad_to_frames(segment: np.ndarray, steps_per_frame: int) -> np.ndarray:
    """Repeat the last pose so that ``len(segment)`` is a whole number of frames."""
    extra = (-len(segment)) % steps_per_frame
    return np.concatenate([segment, np.repeat(segment[-1:], extra, axis=0)]) if extra else segment


def _choose_goal(
    world: NavigableWorld,
    costs: np.ndarray,
    seen: dict[int, int],
    here: np.ndarray,
    planner: _Planner,
    rng: np.random.Generator,
    blocked: set[int],
) -> int | None:
    """Index of the next goal waypoint: least-seen place category, nearer ones more likely."""
    wp = np.asarray(world.waypoints, np.float64)
    cells = _to_cell(world, wp[:, :2])
    ok = planner.cell_ok(cells)
    reach = np.full(len(wp), np.inf)
    reach[ok] = costs[cells[ok, 0], cells[ok, 1]]
    far_enough = np.hypot(wp[:, 0] - here[0], wp[:, 1] - here[1]) > 1.0
    candidates = np.flatnonzero(
        np.isfinite(reach) & far_enough & ~np.isin(np.arange(len(wp)), list(blocked))
    )
    if len(candidates) == 0:
        return None
    places = wp[candidates, 2].astype(int)
    counts = np.array([seen.get(int(p), 0) for p in places])
    pool = candidates[counts == counts.min()]
    metres = reach[pool] * world.map_resolution
    weights = np.exp(-metres / 8.0)
    return int(rng.choice(pool, p=weights / weights.sum()))


def tour(world: NavigableWorld, config: TrajectoryConfig, rng: np.random.Generator) -> Trajectory:
    """A COLD-like drive through the building (module docstring, steps 1-4).

    Raises:
        ValueError: if the building has no waypoint the robot fits at.
    """
    spf = config.steps_per_frame
    planner = _Planner(world, config)
    wp = np.asarray(world.waypoints, np.float64)
    if wp.ndim != 2 or wp.shape[1] != 3 or len(wp) == 0:
        raise ValueError(f"tour: building.waypoints must be (P, 3) with P >= 1, got {wp.shape}")
    # Start at a random waypoint the robot fits at, in the largest connected free region.
    ok = planner.cell_ok(_to_cell(world, wp[:, :2]))
    ok &= poses_free(world, wp[:, :2], config.robot_radius)
    if not ok.any():
        raise ValueError("tour: no waypoint of the building has room for the robot")
    n_labels, labels = cv2.connectedComponents(planner.ok.astype(np.uint8), connectivity=8)
    wp_cells = _to_cell(world, wp[:, :2])
    wp_label = np.where(
        ok,
        labels[
            np.clip(wp_cells[:, 0], 0, labels.shape[0] - 1),
            np.clip(wp_cells[:, 1], 0, labels.shape[1] - 1),
        ],
        0,
    )
    best = np.bincount(wp_label[ok], minlength=n_labels).argmax()
    start = int(rng.choice(np.flatnonzero(ok & (wp_label == best))))
    pose = np.array([wp[start, 0], wp[start, 1], rng.uniform(-math.pi, math.pi)])
    steps: list[np.ndarray] = [pose[None, :]]
    flags: list[np.ndarray] = [np.zeros(1, bool)]
    total = 1
    needed = (config.num_frames - 1) * spf + 1
    seen: dict[int, int] = {}
    blocked: set[int] = {start}
    failures = 0
    while total < needed and failures < 20:
        costs = planner.costs_from(pose)
        goal = (
            None if costs is None else _choose_goal(world, costs, seen, pose, planner, rng, blocked)
        )
        if goal is None:
            if len(blocked) <= 1:
                break  # nowhere to go: the robot turns in place for the rest of the sequence
            blocked = set()
            failures += 1
            continue
        path = planner.path_to(wp[goal, :2])
        speed = float(rng.uniform(*config.speed_range))
        segment = None
        for look in (config.lookahead, 0.6 * config.lookahead, 0.3 * config.lookahead):
            leg = follow_path(path, pose, config, speed, lookahead=look)
            reached = (
                math.hypot(leg[-1, 0] - wp[goal, 0], leg[-1, 1] - wp[goal, 1])
                < 2 * config.goal_tolerance
            )
            if reached and poses_free(world, leg, config.robot_radius).all():
                segment = leg
                break
        blocked.add(goal)
        if segment is None:
            failures += 1
            continue
        failures = 0
        segment = (
            _pad_to_frames(segment[1:], spf)
            if len(segment) > 1
            else np.repeat(pose[None, :], spf, axis=0)
        )
        steps.append(segment)
        flags.append(np.zeros(len(segment), bool))
        total += len(segment)
        pose = segment[-1]
        for place in np.asarray(world.place_at(segment[::spf, :2])).astype(int):
            seen[int(place)] = seen.get(int(place), 0) + 1
        seen[int(wp[goal, 2])] = seen.get(int(wp[goal, 2]), 0) + 1
        if rng.random() < config.rotation_probability:
            turn = rotate_in_place(
                pose,
                config.rotation_rate,
                config.control_rate_hz,
                direction=int(rng.choice([-1, 1])),
            )
            turn = _pad_to_frames(turn[1:], spf)
            steps.append(turn)
            flags.append(np.ones(len(turn), bool))
            total += len(turn)
            pose = turn[-1]
    if total < needed:  # stuck or out of goals: fill the rest with in-place turning
        fill = rotate_in_place(pose, config.rotation_rate, config.control_rate_hz)[1:]
        reps = math.ceil((needed - total) / len(fill))
        fill = np.tile(fill, (reps, 1))[: needed - total]
        steps.append(fill)
        flags.append(np.ones(len(fill), bool))
    poses = np.concatenate(steps)[:needed:spf]
    rotating = np.concatenate(flags)[:needed:spf]
    times = np.arange(len(poses)) / config.frame_rate_hz
    return Trajectory(poses=poses, times=times, rotating=rotating)


def generate_trajectory(
    world: NavigableWorld, config: TrajectoryConfig, rng: np.random.Generator
) -> Trajectory:
    """The trajectory ``config.kind`` asks for, ``config.num_frames`` frames long."""
    if config.kind == "tour":
        return tour(world, config, rng)
    if config.kind == "rotation":
        start = random_free_poses(world, 1, rng, radius=config.robot_radius)[0]
        turn = rotate_in_place(start, config.rotation_rate, config.frame_rate_hz)
        if config.num_frames > len(turn):  # further turns: repeat without doubling the seam
            turn = np.concatenate(
                [turn, np.tile(turn[1:], (math.ceil(config.num_frames / (len(turn) - 1)), 1))]
            )
        poses = turn[: config.num_frames]
        rotating = np.ones(len(poses), bool)
    else:
        poses = random_free_poses(world, config.num_frames, rng, radius=config.robot_radius)
        rotating = np.zeros(len(poses), bool)
    return Trajectory(
        poses=poses, times=np.arange(len(poses)) / config.frame_rate_hz, rotating=rotating
    )
