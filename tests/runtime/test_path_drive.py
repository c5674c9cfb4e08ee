"""The localisation drive along the mission's path (omnideep.runtime.path_drive)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.runtime.path_drive import PathDrive, PathDriveConfig, pure_pursuit, resample_path
from omnideep.sim.robot import unicycle_step


def test_resample_path_spaces_points_by_arc_length_and_drops_turns_on_the_spot():
    # an L: 2 m along x, a turn on the spot (repeated position), 1 m along y
    xs = np.linspace(0.0, 2.0, 9)
    leg1 = np.stack([xs, np.zeros(9), np.zeros(9)], axis=1)
    spin = np.array([[2.0, 0.0, a] for a in np.linspace(0.0, math.pi / 2, 5)])
    ys = np.linspace(0.0, 1.0, 5)
    leg2 = np.stack([np.full(5, 2.0), ys, np.full(5, math.pi / 2)], axis=1)
    path = resample_path(np.concatenate([leg1, spin, leg2]), 0.25)
    assert path.shape == (13, 2)  # 3 m of arc every 0.25 m
    np.testing.assert_allclose(np.hypot(*np.diff(path, axis=0).T), 0.25, atol=1e-9)
    np.testing.assert_allclose(path[-1], [2.0, 1.0], atol=1e-9)


def test_resample_path_of_a_robot_that_never_moved_is_one_point():
    assert resample_path(np.zeros((5, 3)), 0.25).shape == (1, 2)


def test_resample_path_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\(T, 2\+\)"):
        resample_path(np.zeros((4,)), 0.25)


def test_pure_pursuit_turns_towards_the_target_and_turns_on_the_spot_when_it_is_behind():
    cfg = PathDriveConfig()
    v, w = pure_pursuit(np.array([0.0, 0.0, 0.0]), np.array([1.0, 0.3]), cfg)
    assert v > 0 and w > 0  # target ahead-left: forward and counter-clockwise
    v, w = pure_pursuit(np.array([0.0, 0.0, 0.0]), np.array([1.0, -0.3]), cfg)
    assert v > 0 and w < 0
    v, w = pure_pursuit(np.array([0.0, 0.0, 0.0]), np.array([-1.0, 0.1]), cfg)
    assert v == 0.0 and w == pytest.approx(cfg.max_turn_rate)


def _drive(drive: PathDrive, pose: np.ndarray, steps: int, dt: float = 0.2) -> np.ndarray:
    poses = [pose]
    for _ in range(steps):
        v, w = drive.command(pose)
        pose = unicycle_step(pose, v, w, dt)
        poses.append(pose)
    return np.asarray(poses)


def test_path_drive_follows_a_path_and_comes_back_at_its_end():
    path = resample_path(np.stack([np.linspace(0, 4, 41), np.zeros(41)], axis=1), 0.25)
    drive = PathDrive(path)
    drive.index, drive.direction = 0, 1
    poses = _drive(drive, np.array([0.0, 0.2, 0.5]), 110)
    assert np.abs(poses[10:, 1]).max() < 0.35  # stays on the line
    assert poses[:, 0].max() > 3.7  # reached the far end ...
    assert poses[-1, 0] < 2.5  # ... and drove back along the path


def test_path_drive_starts_on_a_point_the_map_accepts():
    path = resample_path(np.stack([np.linspace(0, 6, 61), np.zeros(61)], axis=1), 0.25)
    drive = PathDrive(path)
    rng = np.random.default_rng(0)
    for _ in range(20):
        start = drive.start(rng, mapped=lambda xy: xy[:, 0] > 4.0)
        assert start[0] > 4.0 and start[1] == 0.0
        assert drive.direction == -1  # the longer way ahead is back along the path


def test_the_kidnapper_carries_the_robot_at_least_the_minimum_distance_along_the_path():
    from types import SimpleNamespace

    from omnideep.runtime.loop import _kidnap_pose

    path = resample_path(np.stack([np.linspace(0, 6, 61), np.zeros(61)], axis=1), 0.25)
    drive = PathDrive(path)
    world = SimpleNamespace(rng=np.random.default_rng(3))
    here = np.array([1.0, 0.0, 0.0])
    for _ in range(20):
        pose = _kidnap_pose(world, here, None, drive, min_distance=2.0)
        assert abs(pose[0] - here[0]) >= 2.0
        np.testing.assert_allclose(drive.path[drive.index], pose[:2])  # the drive goes on from there
