"""Goal-point homing (eqs. 7.6.1-7.6.2) and the command limits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.navigation.command import Command, RobotLimits, saturate
from omnideep.navigation.homing import HomingConfig, homing_control, homing_errors
from omnideep.sim.robot import unicycle_step, wrap_angle


def test_saturate_keeps_curvature_and_limits():
    limits = RobotLimits(v_max=0.5, w_max=0.8)
    c = saturate(1.0, 0.4, limits)
    assert c.v == pytest.approx(0.5) and c.w == pytest.approx(0.2)
    c = saturate(0.2, -2.0, limits)
    assert c.w == pytest.approx(-0.8) and c.v == pytest.approx(0.08)
    assert saturate(-0.3, 0.1, limits).v == 0.0
    with pytest.raises(ValueError, match="finite"):
        Command(float("nan"), 0.0)


def test_errors_match_the_polar_transform():
    rho, gamma, phi = homing_errors(np.array([0.0, 0.0, 0.0]), np.array([1.0, 1.0, math.pi / 2]))
    assert rho == pytest.approx(math.sqrt(2)) and gamma == pytest.approx(math.pi / 4)
    assert phi == pytest.approx(math.pi / 4)  # theta' - theta - gamma


@pytest.mark.parametrize(
    "start", [(0, 0, 0), (0, 0, 2.5), (2, -1, 1.0), (-1, 2, -2.0), (3.5, 2.5, 0.5)]
)
def test_homing_converges_on_the_unicycle(start):
    goal = np.array([3.0, 2.0, 0.5])
    pose = np.array(start, float)
    limits = RobotLimits()
    for _ in range(3000):
        command, reached = homing_control(pose, goal, HomingConfig(), limits)
        assert 0 <= command.v <= limits.v_max + 1e-12 and abs(command.w) <= limits.w_max + 1e-12
        if reached:
            break
        pose = unicycle_step(pose, command.v, command.w, 0.05)
    assert reached
    assert math.hypot(*(pose[:2] - goal[:2])) < 0.1
    assert abs(float(wrap_angle(pose[2] - goal[2]))) < 0.1


def test_goal_behind_turns_in_place_towards_it():
    command, _ = homing_control(np.zeros(3), np.array([-2.0, 0.5, 0.0]))
    assert command.v == 0.0 and command.w > 0  # goal behind-left: turn left


def test_unstable_gains_are_rejected():
    with pytest.raises(ValueError, match="k_phi"):
        HomingConfig(k_phi=0.3)
    with pytest.raises(ValueError, match="k_gamma"):
        HomingConfig(k_rho=1.0, k_gamma=0.5)
    with pytest.raises(ValueError, match="unknown|k_bad"):
        HomingConfig.from_dict({"k_bad": 1})
