"""Arbitration: safety first, triplet checks against the place recogniser, avoidance above the
active stage, end-place verification and status reports."""

from __future__ import annotations

import numpy as np
import pytest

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
    arbiter = Arbiter([b])
    command, report = arbiter.step(frame(0.0, place="room"))
    assert report.status == "rejected" and command == Command(0.0, 0.0)
    assert "needs corridor" in report.message and "room" in report.message
    assert arbiter.results[0].status == "rejected" and arbiter.finished
    assert stage.seen == []


def test_end_place_is_verified():
    ok = TripletBehavior("follow", ("corridor",), lambda: [Scripted(2)], ("corridor",))
    wrong = TripletBehavior("enter", ("corridor",), lambda: [Scripted(2)], ("room",))
    arbiter = Arbiter([ok, wrong], ArbiterConfig(verify_frames=2))
    reports = [arbiter.step(frame(0.2 * k)) for k in range(12)]
    statuses = [r.status for _, r in reports]
    assert "verifying" in statuses
    assert [r.status for r in arbiter.results] == ["succeeded", "failed"]
    assert "commanded room" in arbiter.results[1].message
    assert reports[-1][1].status == "finished" and reports[-1][0] == Command(0.0, 0.0)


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
