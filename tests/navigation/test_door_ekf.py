"""EKF door localisation from post bearings and odometry (7.6.9-7.6.11)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.navigation.door_ekf import (
    DoorEKF,
    DoorEKFConfig,
    bearing_model,
    door_measurement,
    door_pose_from_posts,
    motion_model,
    robot_in_door_frame,
    triangulate,
    triangulate_rays,
)
from omnideep.sim.odometry import OdometryConfig, decompose_motion, sample_motion_model_odometry
from omnideep.sim.robot import pose_between, unicycle_step, wrap_angle

# A door in a wall along world x at y = 1: posts at x = 2.5 and 3.5; seen from y < 1 the left
# post is the one at x = 2.5; its normal (through the door) points to +y.
POSTS = np.array([[2.5, 1.0], [3.5, 1.0]])
NORMAL = math.pi / 2


def bearings(pose, posts=POSTS):
    return np.array(
        [float(wrap_angle(math.atan2(p[1] - pose[1], p[0] - pose[0]) - pose[2])) for p in posts]
    )


def in_door_frame(pose, posts=POSTS, normal=NORMAL):
    centre = posts.mean(axis=0)
    return pose_between(np.array([*centre, normal]), pose)


def test_geometry_inverts_exactly():
    pose = np.array([0.4, -0.3, 0.2])
    b = bearings(pose)
    k = [math.hypot(*(p - pose[:2])) for p in POSTS]
    door = door_pose_from_posts(k[0], b[0], k[1], b[1])
    np.testing.assert_allclose(robot_in_door_frame(door), in_door_frame(pose), atol=1e-9)
    # Two views: triangulation and the pseudo-measurement.
    other = np.array([1.2, -0.1, 0.5])
    motion = pose_between(pose, other)
    p = triangulate(b[0], bearings(other)[0], motion)
    np.testing.assert_allclose(p, pose_between(other, np.array([*POSTS[0], 0.0]))[:2], atol=1e-9)
    z = door_measurement(b, bearings(other), motion)
    np.testing.assert_allclose(z, in_door_frame(other), atol=1e-9)
    assert (
        triangulate(0.3, 0.3, np.array([0.5, 0.0, 0.0]), min_parallax=0.01) is None
    )  # parallel rays


def test_multi_view_triangulation_and_bearing_model():
    rng = np.random.default_rng(1)
    origins = np.stack([np.linspace(0, 2, 20), np.zeros(20)], axis=1)
    target = np.array([1.5, 2.0])
    angles = np.arctan2(target[1] - origins[:, 1], target[0] - origins[:, 0]) + rng.normal(
        0, 0.01, 20
    )
    p, cov = triangulate_rays(origins, angles, 0.01)
    assert np.linalg.norm(p - target) < 3 * math.sqrt(np.trace(cov)) + 1e-3
    state = np.array([*in_door_frame(np.array([3.0, -1.0, 0.4])), 1.0])
    h, jac = bearing_model(state)
    np.testing.assert_allclose(h, bearings(np.array([3.0, -1.0, 0.4])), atol=1e-9)
    eps = 1e-6
    num = np.stack(
        [
            (bearing_model(state + eps * e)[0] - bearing_model(state - eps * e)[0]) / (2 * eps)
            for e in np.eye(4)
        ],
        axis=1,
    )
    np.testing.assert_allclose(jac, num, atol=1e-6)


def test_motion_model_is_the_odometry_model():
    prev, curr = np.array([0.5, -0.2, 0.3]), np.array([0.9, 0.1, 0.6])
    rot1, trans, rot2 = (float(a) for a in decompose_motion(prev, curr))
    pred, cov = motion_model(prev, np.zeros((3, 3)), rot1, trans, rot2, OdometryConfig())
    np.testing.assert_allclose(pred, curr, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(cov) >= 0) and np.trace(cov) > 0


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_converges_on_noisy_bearings_passing_the_door(seed):
    rng = np.random.default_rng(seed)
    std = math.radians(1.0)
    ekf = DoorEKF(DoorEKFConfig(bearing_std=std))
    true = np.array([0.0, 0.0, 0.0])
    odom = np.zeros(3)
    errors = []
    for _ in range(60):  # along the wall at 1 m, past the door
        prev = true.copy()
        true = unicycle_step(true, 0.3, 0.0, 0.2)
        odom = sample_motion_model_odometry(odom, prev, true, OdometryConfig(), rng)
        est = ekf.update(odom, tuple(bearings(true) + rng.normal(0, std, 2)))
        if est is not None:
            e = est - in_door_frame(true)
            e[2] = float(wrap_angle(e[2]))
            errors.append(e)
    assert ekf.initialized and len(errors) > 20
    final = errors[-1]
    assert math.hypot(final[0], final[1]) < 0.1 and abs(final[2]) < math.radians(5)
    assert abs(ekf.state[3] - 1.0) < 0.1  # the door width
    # The filter's own uncertainty covers its error.
    assert np.all(np.abs(final) < 4 * np.sqrt(np.diag(ekf.cov)[:3]) + 0.02)


def test_noise_free_tracks_exactly_and_skips_missing_bearings():
    ekf = DoorEKF()
    true = np.array([-1.0, 0.2, -0.1])
    for k in range(50):
        true = unicycle_step(true, 0.3, 0.01, 0.2)
        est = ekf.update(true, None if k % 7 == 3 else tuple(bearings(true)))
    np.testing.assert_allclose(est, in_door_frame(true), atol=1e-3)
    ekf.reset()
    assert not ekf.initialized and ekf.update(true, None) is None


def test_start_from_a_remembered_door_predicts_its_post_bearings():
    """An EKF started from a door known in the odom frame predicts the posts where they are,
    and its prediction follows the odometry without changing the state."""
    door = np.array([*POSTS.mean(axis=0), NORMAL])
    pose = np.array([2.2, -0.5, 0.4])
    ekf = DoorEKF()
    ekf.start_from(pose, door, width=1.0)
    assert ekf.initialized
    np.testing.assert_allclose(ekf.pose, in_door_frame(pose), atol=1e-9)
    np.testing.assert_allclose(ekf.predicted_bearings(pose), bearings(pose), atol=1e-9)
    moved = np.array([2.6, 0.1, 1.3])
    before = ekf.state.copy()
    np.testing.assert_allclose(ekf.predicted_bearings(moved), bearings(moved), atol=1e-9)
    np.testing.assert_array_equal(ekf.state, before)
    with pytest.raises(ValueError, match="width"):
        ekf.start_from(pose, door, width=0.0)
