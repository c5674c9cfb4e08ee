"""Corridor centering from the image moments of the bird's-eye free space (7.6.3-7.6.7)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.navigation.corridor import (
    CorridorConfig,
    CorridorFollowing,
    corridor_control,
    free_space_ellipse,
)
from omnideep.navigation.perception import birdseye_xy
from omnideep.navigation.stops import UntilWall
from omnideep.sim.robot import unicycle_step


def strip(offset: float, angle: float, width: float = 2.0, size=(120, 120), res=0.05) -> np.ndarray:
    """Free space of a straight corridor whose centre line passes ``offset`` m left of the robot
    at ``angle`` rad (robot frame)."""
    x, y = birdseye_xy(size, res)
    dist = -math.sin(angle) * x + math.cos(angle) * y - offset  # signed distance to the centre line
    return (np.abs(dist) < width / 2).astype(np.float32)


def test_ellipse_follows_the_corridor_axis():
    e = free_space_ellipse(strip(0.3, 0.2), 0.05, radius=3.0)
    assert e is not None
    assert e.orientation == pytest.approx(0.2, abs=0.02)
    assert e.major > 2 * e.minor
    # The centroid is the foot of the perpendicular from the robot to the centre line.
    assert e.centroid[0] == pytest.approx(-0.3 * math.sin(0.2), abs=0.03)
    assert e.centroid[1] == pytest.approx(0.3 * math.cos(0.2), abs=0.03)


@pytest.mark.parametrize(
    "offset, angle, sign", [(-0.4, 0.0, -1), (0.4, 0.0, 1), (0.0, 0.3, 1), (0.0, -0.3, -1)]
)
def test_turns_towards_the_centre_line(offset, angle, sign):
    # offset < 0: centre line to the robot's right -> turn right (w < 0); a corridor turned
    # left of the heading (angle > 0) -> turn left.
    command, _ = corridor_control(strip(offset, angle), 0.05)
    assert np.sign(command.w) == sign and abs(command.w) > 0.02
    assert command.v == pytest.approx(CorridorConfig().v0)


def test_centred_and_aligned_goes_straight():
    command, _ = corridor_control(strip(0.0, 0.0), 0.05)
    assert abs(command.w) < 1e-6


def test_unknown_cells_are_ignored_and_too_little_free_space_gives_none():
    f = strip(0.0, 0.0)
    x, y = birdseye_xy(f.shape, 0.05)
    f[np.hypot(x, y) < 0.55] = np.nan
    command, _ = corridor_control(f, 0.05)
    assert abs(command.w) < 1e-6
    assert corridor_control(np.zeros((120, 120)), 0.05) is None


def test_closed_loop_centering_converges(corridor):
    pose = np.array([1.0, 1.5, 0.25])  # 0.5 m right of the centre line (y = 2), turned left
    for _ in range(70):
        command, _ = corridor_control(corridor.birdseye(pose), corridor.resolution)
        pose = unicycle_step(pose, command.v, command.w, 0.2)
        assert corridor.free[int(pose[1] / 0.05), int(pose[0] / 0.05)]
    assert abs(pose[1] - 2.0) < 0.05 and abs(pose[2]) < 0.05


def test_stage_stops_at_the_corridor_end(corridor):
    stage = CorridorFollowing(UntilWall(1.2))
    stage.reset()
    pose = np.array([15.0, 2.0, 0.0])
    for k in range(100):
        out = stage.step(corridor.percept(pose, pose, 0.2 * k))
        if out.done:
            break
        pose = unicycle_step(pose, out.command.v, out.command.w, 0.2)
    assert out.done and not out.failed
    assert 20.0 - 0.2 - pose[0] == pytest.approx(
        1.2, abs=0.15
    )  # the end wall's face is at x = 19.8


def test_stage_fails_once_the_recogniser_has_said_room_long_enough():
    from omnideep.classes import PLACE
    from omnideep.navigation.perception import Percept

    def seen(k: int, place: str) -> Percept:
        p = np.full(len(PLACE), 0.05)
        p[PLACE.index(place)] = 0.85
        return Percept(time=0.2 * k, odometry=np.array([0.07 * k, 0.0, 0.0]), free=strip(0.0, 0.0), place=p)

    stage = CorridorFollowing(room_frames=5)
    stage.reset()
    places = ["corridor"] * 3 + ["room"] * 4 + ["corridor"] + ["room"] * 5
    outs = [stage.step(seen(k, place)) for k, place in enumerate(places)]
    assert not any(o.done for o in outs[:-1])  # 4 room frames, then a corridor frame: no streak
    assert outs[-1].done and outs[-1].failed and "left the corridor" in outs[-1].message
    stage.reset()  # a fresh start counts afresh
    assert not stage.step(seen(0, "room")).done
    never = CorridorFollowing()
    never.reset()
    assert not any(never.step(seen(k, "room")).done for k in range(30))
    with pytest.raises(ValueError, match="room_frames"):
        CorridorFollowing(room_frames=0)


def _oval(angle: float, ratio: float, size=(120, 120), res=0.05) -> np.ndarray:
    """Free space: an oval of semi-axes 1.2 * ratio and 1.2 m whose long axis points ``angle``."""
    x, y = birdseye_xy(size, res)
    u = math.cos(angle) * x + math.sin(angle) * y
    v = -math.sin(angle) * x + math.cos(angle) * y
    return ((u / (1.2 * ratio)) ** 2 + (v / 1.2) ** 2 < 1.0).astype(np.float32)


def _percept(free: np.ndarray, k: int = 0):
    from omnideep.navigation.perception import Percept

    return Percept(time=0.2 * k, odometry=np.zeros(3), free=free)


def test_a_round_free_space_does_not_set_the_direction_of_travel():
    # A corridor's end or a junction: the ellipse is nearly round (ratio 1.15) and its axis,
    # 60 deg off the heading, is noise. The stage goes on straight ahead; with the gate off
    # (min_elongation 1) it takes that axis.
    free = _oval(math.radians(60.0), 1.15)
    stage = CorridorFollowing(min_elongation=1.3)
    stage.reset()
    out = stage.step(_percept(free))
    assert stage.ellipse.orientation == pytest.approx(0.0, abs=1e-9)
    assert out.command.v > 0 and out.message == "following the corridor"
    off = CorridorFollowing(min_elongation=1.0)
    off.reset()
    off.step(_percept(free))
    assert off.ellipse.orientation == pytest.approx(math.radians(60.0), abs=0.05)
    with pytest.raises(ValueError, match="min_elongation"):
        CorridorFollowing(min_elongation=0.9)


def test_the_known_axis_holds_against_free_space_through_a_doorway():
    # Five frames lined up with a straight corridor fix its axis; then the free space seen
    # through a doorway pulls the (elongated) ellipse 60 deg off it: the stage steers along
    # the axis. Without the gate it follows the ellipse.
    def run(axis_gate):
        stage = CorridorFollowing(axis_gate=axis_gate)
        stage.reset()
        for k in range(6):
            stage.step(_percept(strip(0.0, 0.0), k))
        out = stage.step(_percept(_oval(math.radians(60.0), 2.0), 6))
        return stage, out

    held, out = run(math.radians(40.0))
    assert held.ellipse.orientation == pytest.approx(0.0, abs=1e-9)
    assert abs(out.command.w) < 0.2
    followed, out = run(None)
    assert followed.ellipse.orientation == pytest.approx(math.radians(60.0), abs=0.05)
    assert out.command.w > 0.5
