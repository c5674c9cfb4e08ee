"""Trajectories: planning through doorways, collision-free COLD-like tours, 360 deg turns."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.classes import PLACE
from omnideep.sim.robot import PIONEER_RADIUS, wrap_angle
from omnideep.sim.trajectory import (
    TrajectoryConfig,
    clearance_map,
    follow_path,
    generate_trajectory,
    plan_path,
    random_free_poses,
    rotate_in_place,
    tour,
)


def _speeds(poses: np.ndarray, rate: float) -> np.ndarray:
    return np.hypot(*np.diff(poses[:, :2], axis=0).T) * rate


def test_rotation_covers_two_pi():
    start = np.array([1.0, 2.0, 2.9])
    turn = rotate_in_place(start, 0.6, 5.0)
    unwrapped = np.unwrap(turn[:, 2])
    assert unwrapped[-1] - unwrapped[0] == pytest.approx(2 * math.pi)
    steps = np.diff(unwrapped)
    assert np.all(steps > 0) and np.all(steps <= 0.6 / 5.0 + 1e-12)
    np.testing.assert_array_equal(turn[:, :2], np.tile(start[:2], (len(turn), 1)))
    back = rotate_in_place(start, 0.6, 5.0, direction=-1)
    assert np.unwrap(back[:, 2])[-1] - back[0, 2] == pytest.approx(-2 * math.pi)


def test_clearance_map_is_metric():
    free = np.ones((21, 21), bool)
    free[10, 10] = False
    c = clearance_map(free, 0.1)
    assert c[10, 10] == 0.0
    assert c[10, 15] == pytest.approx(0.5, abs=1e-3)
    assert c[0, 10] == pytest.approx(0.1, abs=1e-3)  # the map's outside counts as an obstacle


def test_plan_goes_through_the_doorway(grid_world):
    path = plan_path(grid_world, np.array([1.0, 1.0]), np.array([3.0, 5.0]))
    assert path is not None
    # it crosses the corridor wall (y = 2 .. 2.15) only through the door opening x = 2.5 .. 3.5
    crossing = path[(path[:, 1] > 1.95) & (path[:, 1] < 2.2)]
    assert (
        len(crossing)
        and (crossing[:, 0] > 2.5 + PIONEER_RADIUS - 0.05).all()
        and (crossing[:, 0] < 3.5 - PIONEER_RADIUS + 0.05).all()
    )
    assert grid_world.is_free(path, PIONEER_RADIUS).all()
    # a goal inside a wall is unreachable
    assert plan_path(grid_world, np.array([1.0, 1.0]), np.array([6.0, 5.0])) is None


def test_pure_pursuit_reaches_the_goal_at_the_cruise_speed():
    cfg = TrajectoryConfig()
    path = np.stack([np.linspace(0, 4, 81), np.zeros(81)], axis=1)
    poses = follow_path(path, np.array([0.0, 0.0, math.pi / 2]), cfg, 0.4)  # starts facing sideways
    assert np.hypot(poses[-1, 0] - 4, poses[-1, 1]) < cfg.goal_tolerance
    v = _speeds(poses, cfg.control_rate_hz)
    assert v.max() <= 0.4 + 1e-9 and np.median(v) == pytest.approx(0.4, abs=1e-6)
    assert np.abs(poses[:, 1]).max() < 0.3  # stays near the line


def test_tour_is_collision_free_smooth_and_visits_every_place(grid_world):
    cfg = TrajectoryConfig(num_frames=900, rotation_probability=0.3)
    traj = tour(grid_world, cfg, np.random.default_rng(3))
    assert traj.poses.shape == (900, 3) and traj.times.shape == (900,)
    np.testing.assert_allclose(np.diff(traj.times), 1 / cfg.frame_rate_hz)
    assert grid_world.is_free(traj.poses[:, :2], cfg.robot_radius).all()
    v = _speeds(traj.poses, cfg.frame_rate_hz)
    assert v.max() <= cfg.speed_range[1] + 1e-6
    moving = v[v > 0.05]
    assert np.median(moving) >= cfg.speed_range[0] - 0.05
    assert (
        np.abs(wrap_angle(np.diff(traj.poses[:, 2]))).max()
        <= max(cfg.max_turn_rate, cfg.rotation_rate) / cfg.frame_rate_hz + 1e-6
    )
    places = set(np.unique(grid_world.place_at(traj.poses[:, :2])).tolist())
    assert places == {PLACE.index(p) for p in PLACE}
    # in-place rotations: frames flagged rotating keep their position and cover whole turns
    assert traj.rotating.any()
    runs = np.flatnonzero(np.diff(np.concatenate([[0], traj.rotating.astype(int), [0]])))
    first = slice(runs[0] - 1, runs[1])  # the frame before the turn is its start pose
    yaw = np.unwrap(traj.poses[first, 2])
    if runs[1] < len(traj):  # a complete turn
        assert abs(yaw[-1] - yaw[0]) == pytest.approx(2 * math.pi, abs=1e-9)
        assert np.ptp(traj.poses[first, 0]) == 0 and np.ptp(traj.poses[first, 1]) == 0


def test_tours_are_deterministic(grid_world):
    cfg = TrajectoryConfig(num_frames=100)
    a = tour(grid_world, cfg, np.random.default_rng(7))
    b = tour(grid_world, cfg, np.random.default_rng(7))
    c = tour(grid_world, cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.poses, b.poses)
    assert not np.array_equal(a.poses, c.poses)


def test_random_poses_and_rotation_kind(grid_world):
    rng = np.random.default_rng(0)
    poses = random_free_poses(grid_world, 200, rng)
    assert poses.shape == (200, 3) and grid_world.is_free(poses[:, :2], PIONEER_RADIUS).all()
    assert np.ptp(poses[:, 0]) > 6 and np.ptp(poses[:, 2]) > 5
    spin = generate_trajectory(grid_world, TrajectoryConfig(kind="rotation", num_frames=60), rng)
    assert spin.rotating.all() and np.ptp(spin.poses[:, 0]) == 0
    assert np.unwrap(spin.poses[:, 2])[-1] - spin.poses[0, 2] >= 2 * math.pi - 0.6 / 5.0 - 1e-9
    rand = generate_trajectory(grid_world, TrajectoryConfig(kind="random", num_frames=10), rng)
    assert rand.poses.shape == (10, 3) and not rand.rotating.any()


def test_config_errors():
    with pytest.raises(ValueError, match="control_rate_hz"):
        TrajectoryConfig(control_rate_hz=7.0)
    with pytest.raises(ValueError, match="kind"):
        TrajectoryConfig(kind="teleport")
    with pytest.raises(ValueError, match="speed"):
        TrajectoryConfig.from_dict({"speed": 1.0})
    assert TrajectoryConfig.from_dict({"speed_range": [0.2, 0.3]}).speed_range == (0.2, 0.3)
    assert TrajectoryConfig.from_dict({"kind": "rotation"}).kind == "rotation"
    with pytest.raises(
        ValueError, match=r"trajectory\.kind: must be one of \['tour', 'rotation', 'random'\]"
    ):
        TrajectoryConfig.from_dict({"kind": "walk"})
