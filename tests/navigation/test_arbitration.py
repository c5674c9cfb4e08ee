"""Arbitration: safety first, triplet checks against the place recogniser, avoidance above the
active stage, end-place verification and status reports."""

from __future__ import annotations

import numpy as np
import pytest
from synthetic_world import box_edges, laser_scan

from omnideep.classes import PLACE
from omnideep.navigation.arbitration import Arbiter, ArbiterConfig, TripletBehavior
from omnideep.navigation.behavior import StageOutput
from omnideep.navigation.command import Command
from omnideep.navigation.perception import Percept, birdseye_xy


class Scripted:
    """A stage that drives straight for ``frames`` frames and records what it saw."""

    name = "scripted"

    def __init__(self, frames: int = 3, fail: bool = False) -> None:
        self.frames = frames
        self.fail = fail
        self.seen: list[np.ndarray] = []

    def reset(self) -> None:
        self.seen = []

    def step(self, percept: Percept) -> StageOutput:
        self.seen.append(np.asarray(percept.odometry).copy())
        if len(self.seen) >= self.frames:
            return StageOutput(
                Command(0.0, 0.0), done=True, failed=self.fail, message="scripted end"
            )
        return StageOutput(Command(0.3, 0.0), message="scripted")


def probs(place: str) -> np.ndarray:
    p = np.full(len(PLACE), 0.05)
    p[PLACE.index(place)] = 0.85
    return p


def frame(t: float, place="corridor", odom=None, free=None) -> Percept:
    return Percept(
        time=t,
        odometry=np.array([0.06 * t / 0.2, 0.0, 0.0]) if odom is None else np.asarray(odom, float),
        free=np.ones((120, 120), np.float32) if free is None else free,
        place=probs(place),
    )


def run(arbiter, frames):
    return [arbiter.step(f) for f in frames]


def test_behavior_rejected_in_the_wrong_place():
    stage = Scripted()
    b = TripletBehavior("enter the room", ("corridor",), lambda: [stage], ("room",))
    arbiter = Arbiter([b], ArbiterConfig(look_frames=0))
    command, report = arbiter.step(frame(0.0, place="room"))
    assert report.status == "rejected" and command == Command(0.0, 0.0)
    assert "needs corridor" in report.message and "room" in report.message
    assert arbiter.results[0].status == "rejected" and arbiter.finished
    assert stage.seen == []


def turning(t: float, yaw: float, place: str) -> Percept:
    return frame(t, place=place, odom=(0.0, 0.0, yaw))


def test_a_disagreeing_start_place_is_checked_again_turning_once_around():
    # The first frames say room; turned, the model says corridor: the behavior starts once the
    # robot has turned once around, and the turn is in place.
    stage = Scripted(frames=100)
    b = TripletBehavior("follow", ("corridor",), lambda: [stage], None)
    arbiter = Arbiter([b], ArbiterConfig(look_turn_rate=0.8))
    yaw, reports = 0.0, []
    for k in range(60):
        place = "room" if k < 3 else "corridor"
        command, report = arbiter.step(turning(0.2 * k, yaw, place))
        reports.append(report)
        yaw += command.w * 0.2
        if report.status != "verifying":
            break
    looks = [r for r in reports if r.status == "verifying"]
    assert looks and all("checking the start place" in r.message for r in looks)
    assert all(r.command.v == 0.0 and r.command.w > 0 for r in looks)
    assert yaw == pytest.approx(2 * np.pi, abs=0.2)  # once around, no more
    assert reports[-1].status == "running" and stage.seen
    # The same place all the way round: rejected after the turn, with the place it saw.
    arbiter = Arbiter([b], ArbiterConfig(look_turn_rate=0.8))
    yaw, statuses = 0.0, []
    for k in range(60):
        command, report = arbiter.step(turning(0.2 * k, yaw, "room"))
        statuses.append(report.status)
        yaw += command.w * 0.2
        if arbiter.finished:
            break
    assert statuses[-1] == "rejected" and statuses.count("verifying") >= 35
    assert arbiter.results[0].status == "rejected" and arbiter.results[0].start_place == "room"
    # At most look_frames frames, even if the odometry shows no turn (the robot is held).
    arbiter = Arbiter([b], ArbiterConfig(look_frames=10))
    statuses = [arbiter.step(turning(0.2 * k, 0.0, "room"))[1].status for k in range(12)]
    assert statuses[:10] == ["verifying"] * 10 and statuses[10] == "rejected"


def test_a_disagreeing_end_place_is_checked_again_turning_once_around():
    b = TripletBehavior("enter", ("corridor",), lambda: [Scripted(2)], ("room",))
    arbiter = Arbiter([b], ArbiterConfig(verify_frames=1, look_turn_rate=0.8))
    yaw, reports = 0.0, []
    for k in range(80):
        # corridor at the start and at the first glance from the end; room once turned
        look = any(r.status == "verifying" and "end place (corridor)" in r.message for r in reports)
        place = "room" if look and len(reports) > 6 else "corridor"
        command, report = arbiter.step(turning(0.2 * k, yaw, place))
        reports.append(report)
        yaw += command.w * 0.2
        if arbiter.finished:
            break
    looks = [r for r in reports if "checking the end place" in r.message and "looking around" in r.message]
    assert len(looks) >= 35 and all(r.command.v == 0.0 and r.command.w > 0 for r in looks)
    assert arbiter.results[0].status == "succeeded" and arbiter.results[0].end_place == "room"


def test_end_place_is_verified():
    ok = TripletBehavior("follow", ("corridor",), lambda: [Scripted(2)], ("corridor",))
    wrong = TripletBehavior("enter", ("corridor",), lambda: [Scripted(2)], ("room",))
    arbiter = Arbiter([ok, wrong], ArbiterConfig(verify_frames=2, look_frames=0))
    reports = [arbiter.step(frame(0.2 * k)) for k in range(16)]
    statuses = [r.status for _, r in reports]
    assert "verifying" in statuses
    assert [r.status for r in arbiter.results] == ["succeeded", "failed"]
    assert "commanded room" in arbiter.results[1].message
    # tried once more (ArbiterConfig.retries) before it failed
    assert statuses.count("retrying") == 1 and len(arbiter.results[1].retried) == 1
    assert reports[-1][1].status == "finished" and reports[-1][0] == Command(0.0, 0.0)


class Carrier(Scripted):
    """A stage that only carries the robot on: a wrong end place is not retried from it."""

    name = "carrier"
    retry_from = False

    def __init__(self, frames: int = 2) -> None:
        super().__init__(frames)
        self.resets = 0

    def reset(self) -> None:
        super().reset()
        self.resets += 1


def test_a_wrong_end_place_is_retried_from_the_last_stage_that_can_change_the_place():
    """The end check says corridor after the first attempt and room after the second: the
    behavior succeeds on its retry, which ran the door stage again, not only the carrier."""
    door, carry = Scripted(3), Carrier(2)
    b = TripletBehavior("enter", ("corridor",), lambda: [door, carry], ("room",))
    arbiter = Arbiter([b], ArbiterConfig(verify_frames=1, look_frames=0, retries=1))
    reports = []
    for k in range(30):
        place = "room" if any(r.status == "retrying" for r in reports) else "corridor"
        reports.append(arbiter.step(frame(0.2 * k, place=place))[1])
        if arbiter.finished:
            break
    (result,) = arbiter.results
    assert result.status == "succeeded" and result.end_place == "room"
    assert len(result.retried) == 1 and "commanded room" in result.retried[0]
    retry = next(k for k, r in enumerate(reports) if r.status == "retrying")
    stages = [r.stage for r in reports[retry + 1 :] if r.status == "running"]
    assert stages[0] == "scripted" and "carrier" in stages  # the door stage first, again
    assert reports[retry].command == Command(0.0, 0.0)  # no back-up after a wrong end place
    # An end in a doorway, or in a place the behavior does not start in, is progress: no retry.
    for ended in ("doorway", "room"):
        leave = TripletBehavior("get out", ("room", "doorway"), lambda: [Scripted(2)], ("corridor",))
        arbiter = Arbiter([leave], ArbiterConfig(verify_frames=1, look_frames=0, retries=1))
        run(arbiter, [frame(0.2 * k, place=ended) for k in range(8)])
        (result,) = arbiter.results
        assert result.status == "failed" and bool(result.retried) == (ended == "room")
    # Without retries the same run fails at the first end check.
    door, carry = Scripted(3), Carrier(2)
    arbiter = Arbiter([b], ArbiterConfig(verify_frames=1, look_frames=0, retries=0))
    run(arbiter, [frame(0.2 * k) for k in range(12)])
    assert [r.status for r in arbiter.results] == ["failed"] and not arbiter.results[0].retried


def test_unknown_place_rejects_a_constrained_start():
    b = TripletBehavior("follow", ("corridor",), lambda: [Scripted()], ("corridor",))
    arbiter = Arbiter([b])
    p = frame(0.0)
    _, report = arbiter.step(Percept(time=0.0, odometry=p.odometry, free=p.free))
    assert report.status == "rejected" and "no place recognition" in report.message


def test_obstacle_avoidance_overrides_the_stage():
    stage = Scripted(frames=100)
    arbiter = Arbiter([TripletBehavior("follow", None, lambda: [stage], None)])
    x, y = birdseye_xy((120, 120), 0.05)
    blocked = np.where(np.hypot(x - 0.85, y - 0.1) < 0.12, 0.0, 1.0).astype(np.float32)
    _, clear = arbiter.step(frame(0.0))
    command, report = arbiter.step(frame(0.2, free=blocked))
    assert clear.status == "running"
    assert report.status == "avoiding" and "obstacle at" in report.message
    assert command.w < 0  # obstacle left of centre -> turn right
    assert len(stage.seen) == 2  # the stage still saw the frame


def test_safety_stops_before_anything_and_a_spike_is_absorbed():
    stage = Scripted(frames=100)
    arbiter = Arbiter([TripletBehavior("follow", None, lambda: [stage], None)])
    arbiter.step(frame(0.0, odom=(0.0, 0.0, 0.0)))
    arbiter.step(frame(0.2, odom=(0.06, 0.0, 0.0)))
    command, report = arbiter.step(frame(0.4, odom=(2.0, 1.0, 0.5)))  # a spike
    assert report.status == "stopped" and "odometry spike" in report.message
    assert command == Command(0.0, 0.0)
    arbiter.step(frame(0.6, odom=(2.06, 1.0, 0.5)))
    # The stage saw continuous odometry: 0.06 m per frame, the jump removed.
    steps = np.diff(np.stack(stage.seen)[:, :2], axis=0)
    assert np.all(np.linalg.norm(steps, axis=1) < 0.1)
    p = frame(0.8)
    command, report = arbiter.step(
        Percept(time=0.8, odometry=np.array([2.12, 1.0, 0.5]), free=None, place=p.place)
    )
    assert report.status == "stopped" and "dropped frame" in report.message and command.v == 0.0


def test_stage_failure_timeout_and_abort():
    failing = TripletBehavior("a", None, lambda: [Scripted(1, fail=True)], None)
    slow = TripletBehavior("b", None, lambda: [Scripted(100)], None)
    after = TripletBehavior("c", None, lambda: [Scripted(1)], None)
    arbiter = Arbiter([failing, slow, after], ArbiterConfig(max_frames=5, verify_frames=1))
    run(arbiter, [frame(0.2 * k) for k in range(12)])
    assert [r.status for r in arbiter.results] == ["failed", "failed", "succeeded"]
    assert (
        "scripted end" in arbiter.results[0].message and "timed out" in arbiter.results[1].message
    )
    aborting = Arbiter([failing, after], ArbiterConfig(abort_on_failure=True))
    run(aborting, [frame(0.2 * k) for k in range(4)])
    assert [r.status for r in aborting.results] == ["failed"] and aborting.finished


def test_triplet_rejects_unknown_places():
    with pytest.raises(ValueError, match="kitchen"):
        TripletBehavior("x", ("kitchen",), lambda: [], None)


class Circling:
    """A stage that never ends (its odometry is scripted by the test)."""

    name = "circling"

    def reset(self) -> None:
        pass

    def step(self, percept: Percept) -> StageOutput:
        return StageOutput(Command(0.15, 0.5), message="circling")


def test_a_behavior_going_round_in_circles_fails_and_the_mission_goes_on():
    """A robot circling on a 0.3 m radius (0.5 rad/s) makes no progress: the behavior fails
    after the monitor's window instead of running out of frames, and the next one starts;
    driving the same turn rate on a wide arc is progress."""
    config = ArbiterConfig(loop_frames=150, retries=0)  # 15 rad turned in the window > 4 pi
    mission = [
        TripletBehavior("loop", ("corridor",), lambda: [Circling()], None),
        TripletBehavior("next", ("corridor",), lambda: [Scripted(frames=3)], None),
    ]
    arbiter = Arbiter(mission, config)
    reports = []
    for k in range(300):
        yaw = 0.1 * k  # 0.5 rad/s at 5 Hz
        odom = [0.3 * np.sin(yaw), 0.3 * (1 - np.cos(yaw)), yaw]
        reports.append(arbiter.step(frame(0.2 * k, odom=odom))[1])
        if arbiter.finished:
            break
    first = arbiter.results[0]
    assert first.status == "failed" and "going round in circles" in first.message
    assert 150 <= first.frames <= 152
    assert [r.status for r in arbiter.results] == ["failed", "succeeded"]
    # A 3 m radius at the same turn rate leaves the 1 m disc, and turning back and forth
    # while creeping on (a doorway threaded slowly) is no loop: no failure in 250 frames.
    for path in (
        lambda k: [3 * np.sin(0.1 * k), 3 * (1 - np.cos(0.1 * k)), 0.1 * k],
        lambda k: [0.008 * k, 0.0, 0.8 * np.sin(0.3 * k)],
    ):
        arbiter = Arbiter(mission[:1], config)
        for k in range(250):
            arbiter.step(frame(0.2 * k, odom=path(k)))
        assert not arbiter.results
    # Turning back and forth on the spot for ``stuck_frames`` frames is stuck.
    arbiter = Arbiter(mission[:1], config)
    for k in range(config.stuck_frames + 20):
        arbiter.step(frame(0.2 * k, odom=[0.0, 0.0, 0.8 * np.sin(0.3 * k)]))
    (result,) = arbiter.results
    assert result.status == "failed" and "stuck" in result.message
    assert result.frames == config.stuck_frames


class Carrying(Circling):
    """A stage that only carries the robot on: the arbiter may end it where it got stuck."""

    name = "carrying"
    stuck_is_done = True


def test_a_stuck_robot_ends_a_carrying_stage_and_the_end_check_decides():
    arbiter = Arbiter(
        [TripletBehavior("carry", ("corridor",), lambda: [Carrying()], ("corridor",))]
    )
    n = ArbiterConfig().stuck_frames
    for k in range(n + 10):
        arbiter.step(frame(0.2 * k, odom=[0.0, 0.0, 0.0]))
        if arbiter.finished:
            break
    (result,) = arbiter.results
    assert result.status == "succeeded" and n <= result.frames <= n + 5


def test_a_forward_command_the_odometry_did_not_follow_marks_an_obstacle_ahead():
    """Held against something it does not see (all free), the robot's odometry stops while
    the stage drives on: the next frames see an obstacle just ahead and obstacle avoidance
    takes over; without the bump memory the stage keeps pushing."""

    def drive(config):
        arbiter = Arbiter(
            [TripletBehavior("push", ("corridor",), lambda: [Scripted(frames=50)], None)], config
        )
        statuses = []
        for k in range(8):
            x = 0.06 * min(k, 3)  # moves 0.06 m per frame, then is held from frame 3 on
            _, report = arbiter.step(frame(0.2 * k, odom=[x, 0.0, 0.0]))
            statuses.append(report.status)
        return arbiter, statuses

    arbiter, statuses = drive(ArbiterConfig())
    assert statuses[:4] == ["running"] * 4
    assert "avoiding" in statuses[4:]
    (point, _), *_ = arbiter.bumps.points
    np.testing.assert_allclose(point, [0.18 + 0.34, 0.0], atol=1e-9)
    _, statuses = drive(ArbiterConfig(bump_frames=0))
    assert statuses == ["running"] * 8


class Threading(Scripted):
    """A stage threading a doorway (``narrow``), driving straight on."""

    narrow = True


def test_laser_hits_are_not_grown_while_threading_a_doorway():
    """Door frames 0.31 m either side of the robot's centre (a 0.62 m passage, the robot's
    radius 0.26 m): grown by 0.08 m the laser's hits block the narrow strip (0.28 m); while
    a stage threads the doorway they are grown by only 0.02 m and the robot drives on."""
    az = np.linspace(-np.pi / 2, np.pi / 2, 181)
    with np.errstate(divide="ignore"):
        ranges = np.where(np.abs(np.sin(az)) > 0.05, 0.31 / np.abs(np.sin(az)), 8.0)
    ranges = np.minimum(ranges, 8.0)

    def status(stage):
        # The footprint guard would stop the robot in a passage with 5 cm either side (its
        # margin is 8 cm; test_footprint.py): this is the laser's growth alone.
        arbiter = Arbiter(
            [TripletBehavior("thread", ("corridor",), lambda: [stage], None)],
            ArbiterConfig(footprint_margin=None),
        )
        reports = []
        for k in range(3):
            p = frame(0.2 * k)
            p = Percept(
                time=p.time,
                odometry=p.odometry,
                free=p.free,
                place=p.place,
                laser=ranges,
                laser_azimuth=az,
                laser_max_range=8.0,
            )
            reports.append(arbiter.step(p)[1].status)
        return reports[-1]

    assert status(Threading(frames=10)) == "running"
    assert status(Scripted(frames=10)) == "avoiding"


def test_a_stage_failing_where_the_end_place_is_reached_goes_to_the_end_check():
    """A door traversal that loses the door once inside the room: the place recogniser says
    room (an end place, not a start place), so the end check decides, not the stage."""
    b = TripletBehavior("enter", ("corridor",), lambda: [Scripted(2, fail=True)], ("room",))
    arbiter = Arbiter([b], ArbiterConfig(verify_frames=1, look_frames=0, retries=1))
    reports = run(arbiter, [frame(0.2 * k, place="room" if k else "corridor") for k in range(8)])
    (result,) = arbiter.results
    assert result.status == "succeeded" and result.end_place == "room" and not result.retried
    assert any("room is reached" in r.message for _, r in reports)
    # Starting anywhere, failing in the place it started in is no progress either.
    anywhere = TripletBehavior("traverse", None, lambda: [Scripted(2, fail=True)], ("corridor",))
    arbiter = Arbiter([anywhere], ArbiterConfig(verify_frames=1, look_frames=0, retries=1))
    run(arbiter, [frame(0.2 * k) for k in range(12)])
    assert arbiter.results[0].status == "failed" and len(arbiter.results[0].retried) == 1
    # Failing in a start place is retried, then fails; goal_check False restores that for room.
    for place, check in (("corridor", True), ("room", False)):
        arbiter = Arbiter(
            [b], ArbiterConfig(verify_frames=1, look_frames=0, retries=1, goal_check=check)
        )
        run(arbiter, [frame(0.2 * k, place=place if k else "corridor") for k in range(12)])
        (result,) = arbiter.results
        assert result.status == "failed" and len(result.retried) == 1


class PastTheOpening(Threading):
    """A threading stage whose robot is past the opening (door passing's exit, on into the room)."""

    past_opening = True


def test_the_gap_between_two_table_legs_ahead_is_avoided():
    """The laser sees two legs 1.2 m apart, 1 m ahead, and the floor-only view sees the floor
    between them (under the table top) free: with ``leg_gaps`` the gap is an obstacle and
    obstacle avoidance takes over; without it the stage drives on between the legs. A stage
    threading a doorway sees the gaps only once it is past the opening (door passing's exit
    going on into the room)."""
    az = np.linspace(-np.pi / 2, np.pi / 2, 181)
    edges = box_edges(3.5, 0.0, 0.2, 8.0) + box_edges(1.0, -0.6, 0.05, 0.05) + box_edges(1.0, 0.6, 0.05, 0.05)
    ranges = laser_scan(edges, az, mount_x=0.16, max_range=8.0)

    def status(leg_gaps, stage=Scripted):
        arbiter = Arbiter(
            [TripletBehavior("drive", None, lambda: [stage(frames=10)], None)],
            ArbiterConfig(leg_gaps=leg_gaps),
        )
        reports = []
        for k in range(2):
            p = frame(0.2 * k)
            p = Percept(
                time=p.time, odometry=p.odometry, free=p.free, place=p.place,
                laser=ranges, laser_azimuth=az, laser_mount_x=0.16, laser_max_range=8.0,
            )
            reports.append(arbiter.step(p)[1].status)
        return reports[-1]

    assert status(False) == "running"
    assert status(True) == "avoiding"
    assert status(True, Threading) == "running"
    assert status(True, PastTheOpening) == "avoiding"
