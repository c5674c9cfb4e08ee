"""Unicycle kinematics, pose arithmetic and collision checks."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.sim.robot import (
    PIONEER_RADIUS,
    pose_between,
    pose_compose,
    poses_free,
    unicycle_step,
    wrap_angle,
)


def test_straight_line_moves_along_the_heading():
    pose = np.array([1.0, 2.0, math.radians(30)])
    out = unicycle_step(pose, 0.5, 0.0, 2.0)
    np.testing.assert_allclose(
        out,
        [1.0 + math.cos(math.radians(30)), 2.0 + math.sin(math.radians(30)), math.radians(30)],
        atol=1e-12,
    )


def test_arc_is_exact_and_step_size_independent():
    # v = 1 m/s, omega = 0.5 rad/s: a circle of radius 2 m; half of it takes pi / 0.5 s.
    start = np.array([0.0, 0.0, 0.0])
    one = unicycle_step(start, 1.0, 0.5, math.pi / 0.5)
    np.testing.assert_allclose(one, [0.0, 4.0, math.pi], atol=1e-9)
    pose = start
    for _ in range(100):
        pose = unicycle_step(pose, 1.0, 0.5, math.pi / 0.5 / 100)
    np.testing.assert_allclose(pose[:2], one[:2], atol=1e-9)
    assert abs(wrap_angle(pose[2] - one[2])) < 1e-9
    # every intermediate pose lies on the circle about (0, 2)
    quarter = unicycle_step(start, 1.0, 0.5, math.pi / 0.5 / 2)
    np.testing.assert_allclose(quarter, [2.0, 2.0, math.pi / 2], atol=1e-9)


def test_tiny_turn_rate_matches_the_straight_limit():
    a = unicycle_step(np.zeros(3), 0.4, 1e-9, 1.0)
    np.testing.assert_allclose(a, [0.4, 0.0, 1e-9], atol=1e-9)


def test_wrap_angle_range():
    a = wrap_angle(np.array([-3 * math.pi, -math.pi, 0.0, math.pi, 3 * math.pi + 0.1, 7.0]))
    assert np.all(a > -math.pi) and np.all(a <= math.pi)
    np.testing.assert_allclose(a[:4], [math.pi, math.pi, 0.0, math.pi])
    np.testing.assert_allclose(a[4], -math.pi + 0.1, atol=1e-12)


def test_compose_and_between_are_inverse():
    rng = np.random.default_rng(0)
    a = rng.uniform(-3, 3, (50, 3))
    b = rng.uniform(-3, 3, (50, 3))
    rel = pose_between(a, b)
    back = pose_compose(a, rel)
    np.testing.assert_allclose(back[:, :2], b[:, :2], atol=1e-12)
    np.testing.assert_allclose(wrap_angle(back[:, 2] - b[:, 2]), 0.0, atol=1e-12)


def test_poses_free_uses_the_footprint_radius(grid_world):
    poses = np.array([[3.0, 1.0, 0.0], [0.1, 1.0, 0.0], [1.5, 4.0, 0.0]])
    free = poses_free(grid_world, poses)
    assert free.tolist() == [True, False, True]
    # 0.3 m from the left wall: free for the Pioneer (0.26 m), not for a 0.35 m robot
    assert poses_free(grid_world, np.array([[0.3, 1.0]]), PIONEER_RADIUS)[0]
    assert not poses_free(grid_world, np.array([[0.3, 1.0]]), 0.35)[0]
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        poses_free(grid_world, np.zeros(3))
