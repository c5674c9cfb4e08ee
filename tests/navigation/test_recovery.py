"""Recovery of a stuck robot: back up along the way it came, then the stage starts again."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_arbitration import Scripted, frame

from omnideep.navigation.arbitration import Arbiter, ArbiterConfig, TripletBehavior
from omnideep.navigation.recovery import (
    PathHistory,
    Retreat,
    RetreatConfig,
    retreat_control,
    retreat_target,
)
from omnideep.sim.robot import unicycle_step


def test_the_target_is_the_newest_path_point_far_enough_back():
    path = np.array([[0.0, 0.0], [0.3, 0.0], [0.6, 0.0], [0.9, 0.0], [1.0, 0.0]])
    np.testing.assert_allclose(retreat_target(path, np.array([1.0, 0.0]), 0.5), [0.3, 0.0])
    assert retreat_target(path, np.array([1.0, 0.0]), 2.0) is None
    assert retreat_target(np.zeros((0, 2)), np.zeros(2), 0.5) is None


def test_path_history_keeps_a_point_per_spacing_moved():
    h = PathHistory(spacing=0.1, history=3)
    for x in (0.0, 0.05, 0.1, 0.12, 0.3, 0.5):
        h.update(np.array([x, 0.0, 1.0]))
    np.testing.assert_allclose(h.points[:, 0], [0.1, 0.3, 0.5])  # 0.0 dropped (history 3)


def test_reverse_control_backs_towards_the_target_rear_first():
    straight = retreat_control(np.array([1.0, 0.0, 0.0]), np.array([0.5, 0.0]))
    assert straight.v == pytest.approx(-RetreatConfig().speed) and straight.w == pytest.approx(0.0, abs=1e-12)
    # the target behind and to the left (seen from the rear: to its right): the rear turns
    # towards it, i.e. the robot turns clockwise while backing
    left = retreat_control(np.array([1.0, 0.0, 0.0]), np.array([0.5, 0.1]))
    assert left.v < 0 and left.w < 0
    aside = retreat_control(np.array([1.0, 0.0, 0.0]), np.array([1.0, 0.5]))  # 90 deg off
    assert aside.v == 0.0 and abs(aside.w) > 0


class Counting(Scripted):
    """:class:`Scripted`, counting its resets (the arbiter resets a stage when it starts)."""

    def __init__(self, frames: int) -> None:
        super().__init__(frames)
        self.resets = 0

    def reset(self) -> None:
        super().reset()
        self.resets += 1


def _dead_end(config: ArbiterConfig, frames: int = 400):
    """A stage pushing straight on along a 1 m dead end (x <= 1; its last 0.15 m too narrow
    to move aside in): the robot reaches the end and stays there; returns the arbiter, the stage, the x of
    every frame and every command."""
    stage = Counting(frames=10_000)
    arbiter = Arbiter([TripletBehavior("push", ("corridor",), lambda: [stage], None)], config)
    pose, xs, commands = np.zeros(3), [], []
    for k in range(frames):
        command, _ = arbiter.step(frame(0.2 * k, odom=pose))
        commands.append(command)
        xs.append(pose[0])
        if arbiter.finished:
            break
        new = unicycle_step(pose, command.v, command.w, 0.2)
        ok = -0.5 <= new[0] <= 1.0 and abs(new[1]) <= (0.05 if new[0] > 0.85 else 0.15)
        pose = new if ok else unicycle_step(pose, 0.0, command.w, 0.2)
    return arbiter, stage, np.array(xs), commands


def test_a_stuck_stage_backs_up_along_its_path_once_then_fails():
    arbiter, stage, xs, commands = _dead_end(
        ArbiterConfig(recoveries=1, retreat_distance=0.5, retries=0)
    )
    (result,) = arbiter.results
    assert result.status == "failed" and "stuck" in result.message
    back = [k for k, c in enumerate(commands) if c.v < 0]
    assert back, "never backed up"
    assert xs[: back[0] + 1].max() == pytest.approx(1.0, abs=0.07)  # stuck at the dead end
    assert 0.4 <= xs[back[-1] + 1] <= 0.6  # backed up about 0.5 m along the way it came
    assert stage.resets == 2  # and the stage started again from there
    # without recoveries it fails at the first stuck, never reversing
    arbiter0, stage0, _, commands0 = _dead_end(ArbiterConfig(recoveries=0, retries=0))
    assert arbiter0.results[0].status == "failed" and all(c.v >= 0 for c in commands0)
    assert stage0.resets == 1 and arbiter0.results[0].frames < result.frames


def test_a_behavior_stuck_after_its_recoveries_is_retried_after_backing_up_again():
    arbiter, stage, xs, commands = _dead_end(
        ArbiterConfig(recoveries=1, retreat_distance=0.5, retries=1), frames=800
    )
    (result,) = arbiter.results
    assert result.status == "failed" and "stuck" in result.message
    assert len(result.retried) == 1 and "stuck" in result.retried[0]
    once, once_stage, _, once_commands = _dead_end(
        ArbiterConfig(recoveries=1, retreat_distance=0.5, retries=0)
    )
    # the retry starts the stage afresh, backs up, and starts it again from there
    assert stage.resets == once_stage.resets + 2
    assert result.frames > once.results[0].frames
    k = len(once_commands) - 1  # where the run without retries ended, failed
    assert any(c.v < 0 for c in commands[k : k + 20])  # where this run backs up instead


def test_retreat_gives_up_after_max_frames():
    r = Retreat(RetreatConfig(max_frames=3, distance=0.5))
    assert r.start(np.array([[0.0, 0.0], [1.0, 0.0]]), np.array([1.0, 0.0, math.pi / 2]))
    outs = [r.step(np.array([1.0, 0.0, math.pi / 2])) for _ in range(5)]
    assert all(o is not None for o in outs[:3]) and outs[3] is None and not r.active


def test_retreat_follows_the_recorded_path_not_the_chord_and_stops_when_held():
    """The way came round a corner (east, then north): backing up from its end aims at the
    recorded points, round the corner, not straight at the target; a reverse command the
    odometry does not follow ends the retreat."""
    path = np.array([[x, 0.0] for x in np.arange(0.0, 0.61, 0.02)] + [[0.6, y] for y in np.arange(0.02, 0.41, 0.02)])
    pose = np.array([0.6, 0.4, math.pi / 2])  # facing north at the end of the way
    r = Retreat(RetreatConfig(distance=0.5))
    assert r.start(path, pose)
    np.testing.assert_allclose(r.target, [0.3, 0.0], atol=1e-6)  # the chord would head south-west
    first = r.step(pose, 0.0)
    assert first.v < 0 and abs(first.w) < 0.05  # straight back south, along the recorded leg
    held = r.step(pose, 0.2)  # the odometry did not move: held
    assert held is None and not r.active


def test_tug_of_war_counts_opposite_turns_in_place_by_turns_of_the_two_parties():
    from omnideep.navigation.arbitration import TugOfWar
    from omnideep.navigation.command import Command

    here = np.zeros(3)
    tug = TugOfWar(3)
    assert not tug.update("stage", Command(0.0, -0.6), here)
    assert not tug.update("stage", Command(0.0, -0.6), here)  # the same party: no tug
    assert not tug.update("avoidance", Command(0.0, 0.7), here)  # 1
    assert not tug.update("stage", Command(0.0, -0.6), here)  # 2
    assert tug.update("avoidance", Command(0.0, 0.7), here)  # 3: a tug of war
    tug.reset()
    for who in ("stage", "avoidance", "stage"):
        tug.update(who, Command(0.0, 0.5 if who == "stage" else -0.5), here)
    assert not tug.update("avoidance", Command(0.2, -0.5), here)  # driving on ends the count
    assert not tug.update("stage", Command(0.0, 0.5), here)
    tug.reset()
    for k, who in enumerate(("stage", "avoidance", "stage", "avoidance")):
        moved = np.array([0.03 * k, 0.0, 0.0])  # 9 cm by the fourth: not on the spot
        assert not tug.update(who, Command(0.0, 0.5 if who == "stage" else -0.5), moved)
    with pytest.raises(ValueError, match="tugs >= 1"):
        TugOfWar(0)


def test_a_stage_and_obstacle_avoidance_turning_against_each_other_hand_over_to_avoidance():
    """A stage turning the robot towards a heading a wall 0.45 m ahead blocks, obstacle
    avoidance turning it back to a clear heading: on the spot for ever without the tug-of-war
    rule; with it, obstacle avoidance alone takes the robot away, then the stage steers again."""
    from omnideep.navigation.behavior import StageOutput
    from omnideep.navigation.command import Command
    from omnideep.navigation.perception import birdseye_xy

    x, y = birdseye_xy((120, 120), 0.05)

    def seen(pose):  # a wall x = 0.45 m, y in [-1.5, 0.25] m, in the robot's bird's-eye grid
        c, s = math.cos(pose[2]), math.sin(pose[2])
        wx, wy = pose[0] + c * x - s * y, pose[1] + s * x + c * y
        free = np.ones((120, 120), np.float32)
        free[(np.abs(wx - 0.45) < 0.05) & (wy >= -1.5) & (wy <= 0.25)] = 0.0
        return free

    class FaceThenDrive:
        name = "to the door"

        def reset(self) -> None:
            pass

        def step(self, percept):
            error = -0.1 - float(percept.odometry[2])
            if abs(error) > 0.15:
                return StageOutput(Command(0.0, math.copysign(0.65, error)), message="turning")
            return StageOutput(Command(0.2, 0.0), message="driving")

    def run(tug_turns):
        config = ArbiterConfig(look_frames=0, memory=False, tug_turns=tug_turns, footprint_margin=None)
        arbiter = Arbiter([TripletBehavior("door", ("corridor",), lambda: [FaceThenDrive()], None)], config)
        pose, messages = np.array([0.0, 0.0, 0.3]), []
        for k in range(60):
            command, report = arbiter.step(frame(0.2 * k, odom=pose, free=seen(pose)))
            messages.append(report.message)
            pose = unicycle_step(pose, command.v, command.w, 0.2)
        return math.hypot(*pose[:2]), messages

    stuck, _ = run(0)
    assert stuck < 1e-9
    away, messages = run(4)
    assert away > 0.4 and any("turned against each other" in m for m in messages)
    assert messages[-1] in ("turning", "driving")  # the stage steers again
