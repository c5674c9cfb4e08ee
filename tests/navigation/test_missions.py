"""High-level behaviors as compositions: triplets, configs, and whole missions on a synthetic
floor (a corridor with two rooms on its left)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage
from synthetic_world import World2D

from omnideep.classes import PLACE
from omnideep.navigation.missions import (
    MissionStep,
    NavigationConfig,
    Until,
    build_behavior,
    navigator,
)
from omnideep.navigation.perception import Percept, panorama_azimuths
from omnideep.sim.robot import PIONEER_RADIUS, pose_between, pose_compose, unicycle_step

RES = 0.05


def test_triplets_of_the_high_level_behaviors():
    t = {
        k: build_behavior(MissionStep(k))
        for k in ("follow_corridor", "follow_hallway", "get_out_of_room", "traverse_doorway")
    }
    assert t["follow_corridor"].start == ("corridor",) and "corridor" in t["follow_corridor"].end
    assert t["follow_hallway"].start == ("open_space",)
    assert (
        t["get_out_of_room"].start == ("room", "doorway") and "room" not in t["get_out_of_room"].end
    )
    assert t["traverse_doorway"].start is None and "doorway" not in t["traverse_doorway"].end
    enter = build_behavior(MissionStep("enter_room", ordinal=2, side="left"))
    assert enter.end == ("room",) and "room" not in enter.start
    advance = "advancing into the place"
    assert [s.name for s in enter.stages()] == ["corridor following", "door traversing", advance]
    assert [s.name for s in build_behavior(MissionStep("enter_room", side="right")).stages()] == [
        "door traversing",
        advance,
    ]
    (out,) = t["get_out_of_room"].stages()
    assert out.name == "door traversing" and out.back
    assert out.config.exit_beyond == NavigationConfig().out_beyond
    until_door = build_behavior(MissionStep("follow_corridor", Until("door", 1, "left")))
    assert until_door.stages()[0].stop.description == "until door 1 on the left"


def test_navigation_config_from_dict_names_unknown_keys():
    c = NavigationConfig.from_dict({"corridor": {"lookahead": 1.5}, "limits": {"v_max": 0.4}})
    assert c.corridor.lookahead == 1.5 and c.limits.v_max == 0.4
    with pytest.raises(ValueError, match="lookahed"):
        NavigationConfig.from_dict({"corridor": {"lookahed": 1.5}})


class Floor(World2D):
    """A 2 m corridor (y 1..3, x 0..14) with rooms on its left (north) behind doors at
    x 3..4 and 8..9."""

    def __init__(self) -> None:
        rows, cols = int(8 / RES), int(14 / RES)
        x = (np.arange(cols) + 0.5) * RES
        y = (np.arange(rows) + 0.5) * RES
        X, Y = np.meshgrid(x, y)
        corridor = (Y > 1.0) & (Y < 3.0) & (X > 0.2) & (X < 13.8)
        rooms = [
            ((X > 0.5) & (X < 6.0) & (Y > 3.12) & (Y < 7.0)),
            ((X > 6.2) & (X < 12.0) & (Y > 3.12) & (Y < 7.0)),
        ]
        doors = [
            ((X > 3.0) & (X < 4.0) & (Y >= 2.9) & (Y <= 3.2)),
            ((X > 8.0) & (X < 9.0) & (Y >= 2.9) & (Y <= 3.2)),
        ]
        free = corridor | rooms[0] | rooms[1] | doors[0] | doors[1]
        super().__init__(
            free, RES, np.array([[[3.0, 3.06], [4.0, 3.06]], [[8.0, 3.06], [9.0, 3.06]]])
        )
        self.place = np.full(free.shape, PLACE.index("corridor"))
        for r in rooms:
            self.place[r] = PLACE.index("room")
        near_door = np.zeros_like(free)
        for d in doors:
            near_door |= ndimage.binary_dilation(d, iterations=int(0.6 / RES))
        self.place[near_door & free] = PLACE.index("doorway")
        self.clearance = ndimage.distance_transform_edt(free) * RES

    def cell(self, xy):
        return int(xy[1] / RES), int(xy[0] / RES)

    def percept_at(self, pose, odom, t, rng) -> Percept:
        p = np.full(len(PLACE), 0.02)
        p[self.place[self.cell(pose)]] = 0.94
        return Percept(
            time=t,
            odometry=odom,
            free=self.birdseye(pose),
            resolution=self.resolution,
            place=p,
            door_prob=self.door_columns(pose, noise=math.radians(0.5), rng=rng),
            door_azimuth=panorama_azimuths(256),
        )


def drive(floor: Floor, arbiter, pose, frames=700, seed=0):
    """Run the arbiter on the floor at 5 Hz (the unicycle integrated at 20 Hz); noise-free
    odometry. Returns the final pose, the smallest clearance of the robot's centre to a wall
    (metres) and the reports."""
    rng = np.random.default_rng(seed)
    odom = np.zeros(3)
    min_clearance = np.inf
    reports = []
    for k in range(frames):
        command, report = arbiter.step(floor.percept_at(pose, odom, 0.2 * k, rng))
        reports.append(report)
        if arbiter.finished:
            break
        prev = pose.copy()
        for _ in range(4):
            pose = unicycle_step(pose, command.v, command.w, 0.05)
            min_clearance = min(min_clearance, floor.clearance[floor.cell(pose)])
        odom = pose_compose(odom, pose_between(prev, pose))
    return pose, min_clearance, reports


@pytest.fixture(scope="module")
def floor() -> Floor:
    return Floor()


@pytest.mark.parametrize("ordinal, room_x", [(1, (0.5, 6.0)), (2, (6.2, 12.0))])
def test_enter_the_nth_room_on_the_left(floor, ordinal, room_x):
    nth = {1: "first", 2: "second"}[ordinal]
    arbiter = navigator(f"follow the corridor and enter the {nth} room on the left")
    pose, clearance, reports = drive(floor, arbiter, np.array([1.0, 1.8, 0.1]))
    assert arbiter.finished
    (result,) = arbiter.results
    assert result.status == "succeeded", (result, reports[-5:])
    assert result.start_place == "corridor" and result.end_place == "room"
    assert room_x[0] < pose[0] < room_x[1] and pose[1] > 3.3
    assert clearance > PIONEER_RADIUS  # never touched a wall or a door post


def test_enter_then_get_out_then_follow_to_the_end(floor):
    arbiter = navigator(
        "enter the first room on the left, get out of the room and follow the corridor until the end"
    )
    pose, clearance, _ = drive(floor, arbiter, np.array([1.0, 2.2, 0.0]), frames=1200)
    assert [r.status for r in arbiter.results] == ["succeeded", "succeeded", "succeeded"], (
        arbiter.results
    )
    assert clearance > PIONEER_RADIUS
    # At one of the corridor's ends (end walls at x = 0.2 and 13.8; the language does not say
    # which way to turn out of a room).
    assert pose[1] < 3.0 and (pose[0] < 2.2 or pose[0] > 11.8)


def test_corridor_behavior_rejected_in_a_room(floor):
    arbiter = navigator("follow the corridor until the end")
    start = np.array([3.0, 5.0, 0.0])
    pose, _, reports = drive(floor, arbiter, start, frames=60)
    assert (
        arbiter.results[0].status == "rejected" and "needs corridor" in arbiter.results[0].message
    )
    # It looked around once, on the spot, before rejecting.
    assert all(r.command.v == 0.0 for r in reports)
    assert any(r.status == "verifying" for r in reports)
    assert np.allclose(pose[:2], start[:2], atol=1e-6)


def test_corridor_ends_before_the_commanded_door(floor):
    arbiter = navigator("follow the corridor until the third door on the left")
    pose, clearance, _ = drive(floor, arbiter, np.array([1.0, 2.0, 0.0]))
    (result,) = arbiter.results
    assert result.status == "failed" and "corridor ended" in result.message
    assert "door 3 on the left" in result.message
    assert pose[0] > 11.0 and clearance > PIONEER_RADIUS


def test_backing_into_the_place_reverses_only_outside_it_and_stops_back_in_it():
    from omnideep.classes import PLACE
    from omnideep.navigation.command import RobotLimits
    from omnideep.navigation.missions import BackIntoPlace
    from omnideep.navigation.perception import Percept

    def percept(x, place, t):
        p = np.zeros(len(PLACE))
        p[PLACE.index(place)] = 1.0
        return Percept(time=t, odometry=np.array([x, 0.0, 0.0]), place=p)

    stage = BackIntoPlace(("corridor", "open_space"), 2, 1.0, RobotLimits())
    assert stage.step(percept(0.0, "open_space", 0.0)).done  # already there: nothing to do
    stage.reset()
    x, t, out = 0.0, 0.0, stage.step(percept(0.0, "doorway", 0.0))
    assert not out.done and out.command.v < 0 and abs(out.command.w) < 1e-9  # straight back
    for place in ("doorway", "corridor"):
        x, t = x + out.command.v * 0.2, t + 0.2
        out = stage.step(percept(x, place, t))
        assert not out.done  # one frame of corridor is not enough
    out = stage.step(percept(x + out.command.v * 0.2, "corridor", t + 0.2))
    assert out.done and "corridor" in out.message
    # Never back in the corridor: it stops after reversing its distance.
    stage.reset()
    x, t, frames = 0.0, 0.0, 0
    out = stage.step(percept(x, "room", t))
    while not out.done:
        x, t, frames = x + out.command.v * 0.2, t + 0.2, frames + 1
        out = stage.step(percept(x, "room", t))
    assert -1.1 < x < -0.9 and frames < 100
    with pytest.raises(ValueError, match="places"):
        BackIntoPlace(("kitchen",), 2, 1.0, RobotLimits())


def test_backing_into_the_place_reverses_from_any_heading():
    # Tuning building 20017 (session 8): at this odometry pose the line behind the robot
    # started 1.1999999999999997 m away, the retreat found no point 1.2 m back, and the
    # back-out ended at once ("backed out") in the doorway it was meant to leave.
    from omnideep.classes import PLACE
    from omnideep.navigation.command import RobotLimits
    from omnideep.navigation.missions import BackIntoPlace
    from omnideep.navigation.perception import Percept

    p = np.zeros(len(PLACE))
    p[PLACE.index("room")] = 1.0
    for yaw in (-0.6101, *np.linspace(-np.pi, np.pi, 37)):
        stage = BackIntoPlace(("corridor",), 5, 1.2, RobotLimits())
        out = stage.step(Percept(time=0.0, odometry=np.array([16.5027, -5.8228, yaw]), place=p))
        assert not out.done and out.command.v < 0, yaw


def test_advancing_into_the_place_stops_when_recognised_or_after_max_distance():
    from omnideep.classes import PLACE
    from omnideep.navigation.command import RobotLimits
    from omnideep.navigation.missions import AdvanceIntoPlace
    from omnideep.navigation.perception import Percept

    def percept(x, place):
        p = np.zeros(len(PLACE))
        p[PLACE.index(place)] = 1.0
        return Percept(time=0.0, odometry=np.array([x, 0.0, 0.0]), place=p)

    stage = AdvanceIntoPlace(("room",), 2, 1.5, 0.3, 1.0, RobotLimits())
    assert stage.step(percept(0.0, "doorway")).command.v > 0
    assert not stage.step(percept(0.1, "room")).done  # one frame is not enough
    assert stage.step(percept(0.2, "room")).done
    stage.reset()
    stage.step(percept(0.0, "doorway"))
    assert not stage.step(percept(1.4, "doorway")).done
    assert stage.step(percept(1.5, "doorway")).done
    with pytest.raises(ValueError, match="places"):
        AdvanceIntoPlace(("kitchen",), 2, 1.5, 0.3, 1.0, RobotLimits())


def test_backing_out_of_a_doorway_the_recogniser_calls_corridor():
    # A corridor ending beside a door (tuning 20019, 20021, 20026): the recogniser says
    # corridor, but the door's opening subtends 90 deg: the robot stands in its doorway and
    # reverses until the door looks narrower than 75 deg for `frames` frames in a row.
    from omnideep.classes import PLACE
    from omnideep.navigation.command import RobotLimits
    from omnideep.navigation.missions import BackIntoPlace
    from omnideep.navigation.perception import Percept, panorama_azimuths

    az = panorama_azimuths(256)
    corridor = np.zeros(len(PLACE))
    corridor[PLACE.index("corridor")] = 1.0

    def percept(x, t, door_deg):
        door = np.where(np.abs(az - np.pi / 2) <= np.radians(door_deg) / 2, 0.9, 0.05)  # on the left
        return Percept(
            time=t, odometry=np.array([x, 0.0, 0.0]), place=corridor,
            door_prob=door, door_azimuth=az, door_state=np.zeros(256, np.int64),
        )

    stage = BackIntoPlace(("corridor",), 2, 1.2, RobotLimits(), doorway_aperture=np.radians(75.0))
    x, t, out = 0.0, 0.0, stage.step(percept(0.0, 0.0, 90.0))
    assert not out.done and out.command.v < 0
    widths = [90.0, 60.0, 80.0, 60.0, 60.0]  # narrower, wider again, then narrower twice
    for k, w in enumerate(widths):
        x, t = x + out.command.v * 0.2, t + 0.2
        out = stage.step(percept(x, t, w))
        assert out.done == (k == len(widths) - 1), k
    # with the door test off, or a narrow door, a corridor needs no back-out
    off = BackIntoPlace(("corridor",), 2, 1.2, RobotLimits())
    assert off.step(percept(0.0, 0.0, 90.0)).done
    stage.reset()
    assert stage.step(percept(0.0, 0.0, 60.0)).done
