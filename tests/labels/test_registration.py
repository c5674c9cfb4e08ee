"""Laser scan matching: ICP on synthetic room outlines and on a simulated in-place rotation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.labels.registration import (
    ICPConfig,
    icp_2d,
    laser_points,
    refine_relative_poses,
    transform_points_2d,
)
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.laser import LaserConfig
from omnideep.sim.robot import pose_between, pose_compose
from omnideep.sim.simulator import RigConfig, simulate_sequence
from omnideep.sim.trajectory import TrajectoryConfig


def _room_outline(spacing: float = 0.02) -> np.ndarray:
    """A 5 x 3.5 m room with a 0.8 x 0.5 m cabinet against one wall and a pillar, as 2D points."""

    def segment(a, b):
        a, b = np.asarray(a, float), np.asarray(b, float)
        n = max(2, int(np.linalg.norm(b - a) / spacing))
        return a + np.linspace(0, 1, n)[:, None] * (b - a)

    corners = [(-2.0, -1.5), (3.0, -1.5), (3.0, 2.0), (-2.0, 2.0), (-2.0, -1.5)]
    walls = [segment(corners[i], corners[i + 1]) for i in range(4)]
    cabinet = [
        segment((0.5, 2.0), (0.5, 1.5)),
        segment((0.5, 1.5), (1.3, 1.5)),
        segment((1.3, 1.5), (1.3, 2.0)),
    ]
    pillar = [segment((1.8, -0.4), (2.1, -0.4)), segment((2.1, -0.4), (2.1, -0.1))]
    return np.concatenate(walls + cabinet + pillar)


@pytest.mark.parametrize("method", ["point_to_line", "point_to_point"])
def test_icp_recovers_known_rigid_motion_from_perturbed_guess(method):
    rng = np.random.default_rng(0)
    target = _room_outline()
    true = np.array([0.25, -0.15, math.radians(7.0)])  # pose of the source frame in the target
    source = transform_points_2d(pose_between(true, np.zeros(3)), target) + 0.005 * rng.standard_normal(target.shape)
    source = source[rng.random(len(source)) < 0.7]  # a partial, differently sampled view
    guess = pose_compose(true, np.array([0.12, -0.09, math.radians(4.0)]))
    pose, rms, converged = icp_2d(source, target, guess, config=ICPConfig(method=method))
    err = pose_between(true, pose)
    assert converged
    assert math.hypot(err[0], err[1]) < 0.01
    assert abs(math.degrees(err[2])) < 0.5
    assert rms < 0.02


def test_icp_reports_no_convergence_on_unrelated_points():
    rng = np.random.default_rng(1)
    target = _room_outline()
    source = rng.uniform(-10, 10, size=(200, 2))
    assert not icp_2d(source, target, np.zeros(3)).converged


def test_icp_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"source must have shape \(N, 2\)"):
        icp_2d(np.zeros((10, 3)), np.zeros((10, 2)), np.zeros(3))
    with pytest.raises(ValueError, match="initial must have shape"):
        icp_2d(np.zeros((10, 2)), np.zeros((10, 2)), np.zeros(4))


def test_transform_points_2d_follows_pose_composition():
    a = np.array([1.0, -2.0, 0.7])
    b = np.array([0.3, 0.4, -2.5])
    np.testing.assert_allclose(pose_compose(a, pose_between(a, np.zeros(3))), 0.0, atol=1e-12)
    np.testing.assert_allclose(pose_between(a, pose_compose(a, b)), b, atol=1e-12)
    p = np.array([[0.5, 0.2, 1.0]])
    np.testing.assert_allclose(
        transform_points_2d(pose_compose(a, b), p), transform_points_2d(a, transform_points_2d(b, p))
    )


class _Scan:
    def __init__(self, laser):
        self.laser = laser


def test_laser_points_geometry_and_max_range_dropped():
    cfg = LaserConfig()
    ranges = np.full(cfg.num_beams, cfg.max_range, np.float32)
    ranges[90] = 2.0  # straight ahead
    ranges[180] = 1.0  # leftmost beam, +pi/2
    ranges[0] = 3.0  # rightmost beam, -pi/2
    pts = laser_points(_Scan(ranges), cfg)
    np.testing.assert_allclose(
        pts, [[cfg.mount_x, -3.0], [cfg.mount_x + 2.0, 0.0], [cfg.mount_x, 1.0]], atol=1e-6
    )
    with pytest.raises(ValueError, match=r"frame.laser must have shape \(181,\)"):
        laser_points(_Scan(np.ones(90, np.float32)), cfg)


@pytest.fixture(scope="module")
def rotation():
    building = generate_building(BuildingConfig.tiny(), seed=0, style="office")
    rig = RigConfig()
    frames = list(
        simulate_sequence(building, rig, TrajectoryConfig(kind="rotation", num_frames=54), seed=0)
    )
    return rig, frames


def test_refine_relative_poses_beats_odometry_on_a_rotation(rotation):
    rig, frames = rotation
    result = refine_relative_poses(frames, rig.laser)
    truth = np.stack([f.pose for f in frames])  # ground truth: test only
    truth = pose_between(truth[0], truth)
    odo_err = pose_between(truth, result.odometry)
    ref_err = pose_between(truth, result.poses)
    odo_yaw, ref_yaw = np.degrees(np.abs(odo_err[:, 2])), np.degrees(np.abs(ref_err[:, 2]))
    assert result.poses.shape == (len(frames), 3) and np.all(result.poses[0] == 0)
    assert result.converged.mean() > 0.8
    assert ref_yaw.mean() < 0.5 * odo_yaw.mean()
    assert ref_yaw.max() < 1.5
    assert np.hypot(ref_err[:, 0], ref_err[:, 1]).max() < 0.03


def test_refine_relative_poses_keeps_odometry_without_laser_returns(rotation):
    rig, frames = rotation
    blind = [_Blind(f, rig.laser.max_range) for f in frames[:5]]
    result = refine_relative_poses(blind, rig.laser)
    assert not result.converged[1:].any()
    np.testing.assert_allclose(result.poses, result.odometry, atol=1e-9)


class _Blind:
    """A frame whose laser saw nothing (every beam at max range)."""

    def __init__(self, frame, max_range):
        self.odometry = frame.odometry
        self.laser = np.full_like(frame.laser, max_range)
