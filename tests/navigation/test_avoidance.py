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
    nearer = ObstacleAvoidance().step(with_blob(0.65, side), RES)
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
    oblique = ObstacleAvoidance(c).step(with_blob(0.75, 0.3), RES)
    assert abs(ahead.w) > abs(oblique.w)


def test_clear_runs_measure_the_swept_strip():
    from omnideep.navigation.avoidance import clear_runs

    free = with_blob(0.8, 0.0, radius=0.1)  # dead ahead, nearest cell ~0.7 m
    runs = clear_runs(free, RES, np.radians([0.0, 60.0, -60.0]), half_width=0.3, max_range=1.5)
    assert runs[0] == pytest.approx(0.7, abs=0.06)
    assert runs[1] == pytest.approx(1.5) and runs[2] == pytest.approx(1.5)
    # A blob beside the robot (0.35 m to the left) blocks the wide strip, not the tapered one.
    beside = with_blob(0.1, 0.45, radius=0.08)
    wide = clear_runs(beside, RES, np.zeros(1), half_width=0.42, max_range=1.0)[0]
    tapered = clear_runs(
        beside, RES, np.zeros(1), half_width=0.42, near_half_width=0.3, taper=0.5, max_range=1.0
    )[0]
    assert wide < 0.2 and tapered == pytest.approx(1.0)


def test_steers_to_the_nearest_clear_heading_and_keeps_the_side():
    # An obstacle ahead and slightly left; the behavior wants to turn left into it.
    free = with_blob(0.7, 0.1, radius=0.15)
    a = ObstacleAvoidance()
    command = a.step(free, RES, desired=math.radians(10.0))
    assert command is not None and a.heading is not None
    # The chosen heading's strip is clear, and it is the nearest such to the wanted one.
    from omnideep.navigation.avoidance import clear_runs

    c = AvoidanceConfig()
    run = clear_runs(
        free,
        RES,
        np.array([a.heading]),
        half_width=c.path_half_width,
        near_half_width=c.near_half_width,
        taper=c.taper,
        max_range=c.activation_distance,
    )[0]
    assert run >= c.activation_distance
    assert np.sign(command.w) == np.sign(a.heading)
    # Once past it (clear along the wanted heading), the behavior drives again.
    assert a.step(np.ones(SIZE, np.float32), RES, desired=math.radians(10.0)) is None


def test_walled_in_front_turns_in_place():
    x, _ = birdseye_xy(SIZE, RES)
    wall = np.where(x > 0.4, 0.0, 1.0).astype(np.float32)
    command = ObstacleAvoidance().step(wall, RES)
    assert command is not None and command.v == 0.0 and abs(command.w) > 0


def test_narrow_strip_threads_a_doorway_the_wide_one_refuses():
    x, y = birdseye_xy(SIZE, RES)
    posts = ((np.abs(x - 0.7) < 0.06) & (np.abs(np.abs(y) - 0.5) < 0.05)).astype(bool)
    free = np.where(posts, 0.0, 1.0).astype(np.float32)  # two posts 0.9 m apart, 0.7 m ahead
    assert ObstacleAvoidance().step(free, RES, narrow=True) is None
    assert (
        ObstacleAvoidance(AvoidanceConfig(path_half_width=0.5, near_half_width=0.5)).step(free, RES)
        is not None
    )


def test_laser_hits_become_obstacles_with_the_scanner_offset():
    from omnideep.navigation.avoidance import with_laser_obstacles

    free = np.ones(SIZE, np.float32)
    az = np.radians([-30.0, 0.0, 30.0])
    out = with_laser_obstacles(
        free, RES, np.array([8.0, 0.5, 8.0]), az, mount_x=0.16, max_range=8.0, inflate=0.0
    )
    rows, cols = np.nonzero(out < 0.5)
    assert len(rows) == 1  # max-range readings hit nothing
    x, y = birdseye_xy(SIZE, RES)
    assert x[rows[0], cols[0]] == pytest.approx(0.66, abs=0.03) and y[
        rows[0], cols[0]
    ] == pytest.approx(0.0, abs=0.03)
    grown = with_laser_obstacles(
        free, RES, np.array([8.0, 0.5, 8.0]), az, mount_x=0.16, max_range=8.0, inflate=0.1
    )
    assert (grown < 0.5).sum() == 13  # the cells within 0.1 m (two cells) of the hit
    unknown = with_laser_obstacles(
        np.full(SIZE, np.nan, np.float32),
        RES,
        np.array([8.0, 0.5, 8.0]),
        az,
        max_range=8.0,
        inflate=0.0,
    )
    assert np.isnan(unknown).sum() == SIZE[0] * SIZE[1] - 1  # a hit is known even in the blind disc
    with pytest.raises(ValueError, match="same shape"):
        with_laser_obstacles(free, RES, np.ones(2), az)


def corridor_with_box(gap_right: float, gap_left: float, ahead: float = 0.8) -> np.ndarray:
    """A 1.7 m corridor along x with a 0.5 m box ``ahead`` metres on, leaving ``gap_right``
    and ``gap_left`` metres of floor beside it (robot on the centre line)."""
    x, y = birdseye_xy(SIZE, RES)
    half = 0.85
    box_right = -half + gap_right  # the box spans y in [box_right, half - gap_left]
    box_left = half - gap_left
    free = np.where(np.abs(y) > half, 0.0, 1.0).astype(np.float32)
    free[(x >= ahead) & (x <= ahead + 0.4) & (y >= box_right) & (y <= box_left)] = 0.0
    return free


def test_a_gap_only_the_narrow_strip_passes_is_squeezed_through():
    # 0.65 m beside the box: the wide strip (0.84 m) sees no way on, the narrow one (0.56 m) does.
    free = corridor_with_box(gap_right=0.65, gap_left=0.45)
    a = ObstacleAvoidance()
    command = a.step(free, RES)
    assert command is not None and a.squeezing
    assert command.w < 0 and abs(a.heading) <= AvoidanceConfig().squeeze_heading  # to the gap
    # Without the squeeze the robot turns away towards the way back (beyond the drivable headings).
    b = ObstacleAvoidance(AvoidanceConfig(squeeze_heading=0.0))
    b.step(free, RES)
    assert not b.squeezing and abs(b.heading) > AvoidanceConfig().max_drive_heading
    # A gap the wide strip passes is not squeezed; the latch ends the squeeze with the manoeuvre.
    wide = ObstacleAvoidance(AvoidanceConfig(release_frames=1))
    wide.step(corridor_with_box(gap_right=0.95, gap_left=0.2), RES)
    assert wide.active and not wide.squeezing
    a.reset()
    assert not a.squeezing
