"""Obstacle avoidance in the frontal sector (7.6.8): activation, turn away, latch, release."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.navigation.avoidance import AvoidanceConfig, ObstacleAvoidance, closest_obstacle
from omnideep.navigation.perception import birdseye_xy

SIZE, RES = (120, 120), 0.05


def with_blob(x0: float, y0: float, radius: float = 0.1) -> np.ndarray:
    """All free, but a round obstacle at robot-frame ``(x0, y0)``."""
    x, y = birdseye_xy(SIZE, RES)
    free = np.ones(SIZE, np.float32)
    free[np.hypot(x - x0, y - y0) < radius] = 0.0
    return free


def test_clear_front_is_inactive_and_side_walls_are_ignored():
    a = ObstacleAvoidance()
    assert a.step(np.ones(SIZE, np.float32), RES) is None
    x, y = birdseye_xy(SIZE, RES)
    walls = np.where(np.abs(y) > 0.8, 0.0, 1.0).astype(np.float32)  # a 1.6 m corridor
    assert a.step(walls, RES) is None and not a.active


def test_unknown_cells_are_not_obstacles():
    free = np.full(SIZE, np.nan, np.float32)
    assert closest_obstacle(free, RES) is None


def test_obstacle_is_measured():
    o = closest_obstacle(with_blob(0.8, 0.2), RES)
    assert o is not None
    assert o.distance == pytest.approx(math.hypot(0.8, 0.2) - 0.1, abs=0.05)
    assert o.azimuth > 0


@pytest.mark.parametrize("side, turn", [(0.2, -1), (-0.2, 1)])
def test_turns_away_from_the_obstacle(side, turn):
    a = ObstacleAvoidance()
    command = a.step(with_blob(0.85, side), RES)
    assert command is not None and a.active
    assert np.sign(command.w) == turn
    # v = v_a d_m / d_a: slower when nearer.
    nearer = ObstacleAvoidance().step(with_blob(0.78, side), RES)
    assert 0 < nearer.v < command.v <= AvoidanceConfig().v_a


def test_turn_direction_is_latched_until_clear():
    c = AvoidanceConfig(release_frames=2)
    a = ObstacleAvoidance(c)
    first = a.step(with_blob(0.85, 0.15), RES)  # obstacle on the left -> turn right
    assert first.w < 0
    # The obstacle now appears on the right (the robot turned): the turn direction stays.
    second = a.step(with_blob(0.85, -0.1), RES)
    assert second.w < 0
    assert a.step(np.ones(SIZE, np.float32), RES) is None and a.active  # clear, latch held
    assert a.step(np.ones(SIZE, np.float32), RES) is None and not a.active  # released
    third = a.step(with_blob(0.85, -0.15), RES)  # a new manoeuvre picks a new direction
    assert third.w > 0


def test_close_obstacle_turns_in_place_and_dead_ahead_turns_hardest():
    c = AvoidanceConfig()
    a = ObstacleAvoidance(c)
    close = a.step(with_blob(0.45, 0.05, radius=0.05), RES)
    assert close.v == 0.0 and abs(close.w) > 0
    ahead = ObstacleAvoidance(c).step(with_blob(0.9, 0.01), RES)
    oblique = ObstacleAvoidance(c).step(with_blob(0.75, 0.35), RES)
    assert abs(ahead.w) > abs(oblique.w)
