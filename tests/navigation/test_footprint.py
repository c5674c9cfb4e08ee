"""The footprint guard: a forward command that sweeps the disc into an obstacle beside the robot
is refused; one that keeps clear, or moves away, passes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from test_arbitration import frame

from omnideep.navigation.arbitration import Arbiter, ArbiterConfig, TripletBehavior
from omnideep.navigation.behavior import StageOutput
from omnideep.navigation.command import Command
from omnideep.navigation.footprint import encroached, grid_obstacles, guard_command, sonar_echoes
from omnideep.navigation.perception import Percept, birdseye_xy
from omnideep.sim.sonar import SONAR_RING

SIZE, RES = (120, 120), 0.05
RADIUS, MARGIN, DT = 0.26, 0.03, 0.2
INSIDE = RADIUS - RES / 2


def post(bearing_deg: float, distance: float) -> np.ndarray:
    """All free but one obstacle cell (a door post's edge) at ``bearing_deg``, ``distance``."""
    x, y = birdseye_xy(SIZE, RES)
    a = math.radians(bearing_deg)
    d = np.hypot(x - distance * math.cos(a), y - distance * math.sin(a))
    free = np.ones(SIZE, np.float32)
    free[np.unravel_index(np.argmin(d), SIZE)] = 0.0
    return free


def guard(free: np.ndarray, command: Command) -> tuple[Command, str | None]:
    return guard_command(
        grid_obstacles(free, RES),
        command,
        horizon=DT,
        radius=RADIUS,
        margin=MARGIN,
        turn_rate=0.8,
        ignore_within=INSIDE,
    )


def encroaching(free: np.ndarray, command: Command) -> np.ndarray:
    return encroached(
        grid_obstacles(free, RES), command, horizon=DT, radius=RADIUS, margin=MARGIN, ignore_within=INSIDE
    )


def test_a_forward_step_into_a_post_beside_the_robot_turns_it_away_in_place():
    # Tuning building 20029's contact: the post at -80 deg, 0.28 m in the remembered grid,
    # while door passing drove on turning right: 5 cm forward bring it within 0.29 m. The
    # robot turns left instead, which puts the post behind it.
    free = post(-80.0, 0.28)
    assert len(encroaching(free, Command(0.25, -0.4))) > 0
    command, why = guard(free, Command(0.25, -0.4))
    assert command == Command(0.0, 0.8)
    assert why is not None and "turning away from the obstacle 0.2" in why and "-8" in why
    # on the left: it turns right, at the command's own rate when that is faster
    command, _ = guard(post(60.0, 0.29), Command(0.25, 1.2))
    assert command == Command(0.0, -1.2)


def test_commands_that_keep_clear_or_move_away_pass_unchanged():
    # a post 0.45 m beside the robot (a 0.9 m door, centred): threading it is fine
    assert guard(post(-90.0, 0.45), Command(0.25, -0.5)) == (Command(0.25, -0.5), None)
    # a post behind-right, within the margin: driving forward moves away from it
    assert guard(post(-120.0, 0.28), Command(0.25, -0.2)) == (Command(0.25, -0.2), None)
    # a cell inside the footprint (noise, or a remembered bump where the robot stands) is ignored
    assert guard(post(0.0, 0.15), Command(0.25, 0.0)) == (Command(0.25, 0.0), None)
    # unknown cells are not obstacles, and turns in place and reversing are not guarded
    assert guard(np.full(SIZE, np.nan, np.float32), Command(0.3, 0.0))[1] is None
    assert guard(post(-60.0, 0.29), Command(0.0, -0.5)) == (Command(0.0, -0.5), None)
    assert guard(post(180.0, 0.28), Command(-0.1, 0.0)) == (Command(-0.1, 0.0), None)


def test_obstacle_inputs_reject_bad_shapes():
    with pytest.raises(ValueError, match=r"free must be \(H_b, W_b\), got shape \(1, 120, 120\)"):
        grid_obstacles(np.ones((1, *SIZE)), RES)
    with pytest.raises(ValueError, match=r"sonar ranges must be \(16,\), got shape \(8,\)"):
        sonar_echoes(np.ones(8), max_range=5.0)


def test_sonar_echoes_sit_on_each_transducer_axis_and_far_or_missing_ones_are_left_out():
    ranges = np.full(16, 5.0)
    ranges[7] = 0.16  # the right side sonar (-90 deg, at (0.069, -0.136)): a post beside
    ranges[3] = 0.9  # the front one at 10 deg: beyond `within`
    echoes = sonar_echoes(ranges, max_range=5.0, within=0.5)
    np.testing.assert_allclose(echoes, [[0.069, -0.296]], atol=1e-9)
    assert len(sonar_echoes(ranges, max_range=5.0, within=1.0)) == 2
    assert len(sonar_echoes(np.full(16, 5.0), max_range=5.0)) == 0  # no echo reads max_range
    assert SONAR_RING.shape == (16, 3)


def test_a_post_only_the_side_sonar_hears_turns_the_robot_away():
    # Tuning building 20029 with the margin 0.08 m: the post at -90 deg, 0.28 m, unknown in
    # the grid (the blind disc), heard by the right side sonar.
    ranges = np.full(16, 5.0)
    ranges[7] = 0.15
    echoes = sonar_echoes(ranges, max_range=5.0)
    command, why = guard_command(
        echoes, Command(0.16, -0.24), horizon=DT, radius=RADIUS, margin=0.08, turn_rate=0.8,
        ignore_within=INSIDE,
    )
    assert command == Command(0.0, 0.8) and "turning away" in why
    # the grid alone (all unknown) lets the step through
    assert len(encroaching(np.full(SIZE, np.nan, np.float32), Command(0.16, -0.24))) == 0


class TurnRight:
    """A stage driving forward while turning right, for ever."""

    name = "turning right"

    def reset(self) -> None:
        pass

    def step(self, percept: Percept) -> StageOutput:
        return StageOutput(Command(0.25, -0.8), message="turning right")


def test_the_arbiter_guards_the_stage_command_and_reports_it():
    free = post(-80.0, 0.28)
    behavior = TripletBehavior("turn", ("corridor",), lambda: [TurnRight()], None)
    arbiter = Arbiter([behavior], ArbiterConfig(look_frames=0, memory=False))
    command, report = arbiter.step(frame(0.0, odom=(0.0, 0.0, 0.0), free=free))
    assert command == Command(0.0, 0.8)
    assert report.status == "avoiding" and "footprint guard" in report.message
    off = Arbiter([behavior], ArbiterConfig(look_frames=0, memory=False, footprint_margin=None))
    command, report = off.step(frame(0.0, odom=(0.0, 0.0, 0.0), free=free))
    assert command == Command(0.25, -0.8) and report.status == "running"


def test_the_arbiter_hears_the_sonar_in_the_percept():
    ranges = np.full(16, 5.0)
    ranges[7] = 0.15  # a post beside, right; the grid all free
    behavior = TripletBehavior("turn", ("corridor",), lambda: [TurnRight()], None)
    arbiter = Arbiter([behavior], ArbiterConfig(look_frames=0, memory=False, footprint_margin=0.08))
    seen = frame(0.0, odom=(0.0, 0.0, 0.0))
    deaf, _ = arbiter.step(seen)
    assert deaf == Command(0.25, -0.8)
    moved = frame(0.2, odom=(0.05, 0.0, -0.16))  # where that command took it
    heard, report = arbiter.step(dataclasses.replace(moved, sonar=ranges, sonar_max_range=5.0))
    assert heard == Command(0.0, 0.8) and "footprint guard" in report.message
    with pytest.raises(ValueError, match=r"Percept.sonar must have shape \(16\), got \(15,\)"):
        dataclasses.replace(seen, sonar=np.ones(15))
