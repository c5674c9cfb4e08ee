"""The odometry motion model: exact with zero noise, noise statistics as the alphas say."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.sim.odometry import (
    Odometry,
    OdometryConfig,
    decompose_motion,
    sample_motion_model_odometry,
)
from omnideep.sim.robot import pose_between, unicycle_step, wrap_angle

N = 40_000


def test_zero_alphas_give_the_true_pose_in_the_odom_frame():
    rng = np.random.default_rng(1)
    start = np.array([4.0, -2.0, 2.5])
    odo = Odometry(OdometryConfig(0.0, 0.0, 0.0, 0.0), start)
    pose = start
    for k in range(200):
        pose = unicycle_step(pose, 0.4 if k % 50 < 40 else 0.0, 0.6 * math.sin(k / 7), 0.2)
        est = odo.update(pose, rng)
        expected = pose_between(start, pose)
        np.testing.assert_allclose(est[:2], expected[:2], atol=1e-9)
        assert abs(wrap_angle(est[2] - expected[2])) < 1e-9


def test_decompose_motion_pure_rotation_and_translation():
    rot1, trans, rot2 = decompose_motion(np.array([1.0, 1.0, 0.5]), np.array([1.0, 1.0, 1.5]))
    assert (float(rot1), float(trans)) == (0.0, 0.0) and float(rot2) == pytest.approx(1.0)
    rot1, trans, rot2 = decompose_motion(
        np.array([0.0, 0.0, 0.0]), np.array([0.0, 2.0, math.pi / 2])
    )
    assert (
        float(rot1) == pytest.approx(math.pi / 2)
        and float(trans) == pytest.approx(2.0)
        and float(rot2) == pytest.approx(0.0)
    )


def test_translation_noise_statistics_match_alpha2_and_alpha3():
    cfg = OdometryConfig(alpha1=0.0, alpha2=0.004, alpha3=0.01, alpha4=0.0)
    d = 1.5
    out = sample_motion_model_odometry(
        np.zeros((N, 3)), np.zeros(3), np.array([d, 0.0, 0.0]), cfg, np.random.default_rng(2)
    )
    # along-track error: trans noise, var = alpha3 d^2 (first order)
    assert np.std(out[:, 0]) == pytest.approx(math.sqrt(cfg.alpha3) * d, rel=0.04)
    # heading error: rot1 + rot2 noise, var = 2 alpha2 d^2
    assert np.std(out[:, 2]) == pytest.approx(math.sqrt(2 * cfg.alpha2) * d, rel=0.04)
    # cross-track error: d * rot1 noise, var = alpha2 d^4
    assert np.std(out[:, 1]) == pytest.approx(math.sqrt(cfg.alpha2) * d * d, rel=0.04)
    # unbiased translation; the mean forward motion shrinks by E[cos(rot1 noise)] = exp(-var / 2)
    expected_mean = d * math.exp(-cfg.alpha2 * d * d / 2)
    assert abs(np.mean(out[:, 0]) - expected_mean) < 4 * math.sqrt(cfg.alpha3) * d / math.sqrt(N)


def test_rotation_noise_statistics_match_alpha1_and_alpha4():
    cfg = OdometryConfig(alpha1=0.02, alpha2=0.0, alpha3=0.0, alpha4=0.003)
    theta = 1.2
    out = sample_motion_model_odometry(
        np.zeros((N, 3)), np.zeros(3), np.array([0.0, 0.0, theta]), cfg, np.random.default_rng(3)
    )
    # pure rotation: rot1 = 0, trans = 0, rot2 = theta
    assert np.std(wrap_angle(out[:, 2] - theta)) == pytest.approx(
        math.sqrt(cfg.alpha1) * theta, rel=0.04
    )
    # translation noise from rotation: |trans_hat| has the spread of sqrt(alpha4) theta
    assert np.sqrt(np.mean(np.sum(out[:, :2] ** 2, axis=1))) == pytest.approx(
        math.sqrt(cfg.alpha4) * theta, rel=0.04
    )


def test_no_alpha_no_noise_for_that_component():
    cfg = OdometryConfig(alpha1=0.05, alpha2=0.0, alpha3=0.0, alpha4=0.0)
    out = sample_motion_model_odometry(
        np.zeros((100, 3)), np.zeros(3), np.array([2.0, 0.0, 0.0]), cfg, np.random.default_rng(4)
    )
    np.testing.assert_allclose(out, np.tile([2.0, 0.0, 0.0], (100, 1)), atol=1e-12)


def test_config_validation():
    assert OdometryConfig.from_dict({"alpha1": 0.1}).alpha1 == 0.1
    with pytest.raises(ValueError, match="alpha5"):
        OdometryConfig.from_dict({"alpha5": 0.1})
    with pytest.raises(ValueError, match="alpha3"):
        OdometryConfig(alpha3=-1.0)
