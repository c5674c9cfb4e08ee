"""Stop conditions: "until the end" of a corridor is a wall ahead or the corridor opening into a hall;
"until door N" counts doors followed for frames, and the door stage finds its door again."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.classes import PLACE
from omnideep.navigation.command import DEFAULT_LIMITS
from omnideep.navigation.door_ekf import DoorEKFConfig
from omnideep.navigation.door_passing import DoorPassingConfig
from omnideep.navigation.missions import _DoorAfter
from omnideep.navigation.perception import Percept, panorama_azimuths
from omnideep.navigation.stops import FirstOf, UntilDoor, UntilPlace, UntilWall


def _percept(place: str, free: np.ndarray | None = None) -> Percept:
    p = np.zeros(len(PLACE))
    p[PLACE.index(place)] = 1.0
    return Percept(
        time=0.0,
        odometry=np.zeros(3),
        free=np.ones((120, 120), np.float32) if free is None else free,
        place=p,
    )


def test_first_of_holds_when_any_condition_holds():
    stop = FirstOf(UntilWall(1.2), UntilPlace("open_space", frames=2))
    assert stop.ahead and "wall" in stop.description and "open_space" in stop.description
    assert not stop.update(_percept("corridor"))
    assert not stop.update(_percept("open_space"))  # one frame of open space is not enough
    assert stop.update(_percept("open_space")) and isinstance(stop.fired, UntilPlace)
    stop.reset()
    assert stop.fired is None and not stop.update(_percept("open_space"))
    wall = np.ones((120, 120), np.float32)
    wall[:45] = 0.0  # blocked from 0.75 m ahead
    assert stop.update(_percept("corridor", wall)) and isinstance(stop.fired, UntilWall)
    with pytest.raises(ValueError, match="at least one"):
        FirstOf()


def test_following_the_corridor_until_the_end_stops_in_a_hall():
    from omnideep.navigation.corridor import CorridorFollowing
    from omnideep.navigation.missions import BackIntoPlace, MissionStep, build_behavior

    behavior = build_behavior(MissionStep("follow_corridor"))
    stage, back = behavior.stages()
    assert isinstance(stage, CorridorFollowing) and isinstance(stage.stop, FirstOf)
    assert isinstance(back, BackIntoPlace) and back.places == ("corridor", "open_space")
    assert "doorway or room" in stage.stop.description
    assert behavior.end == ("corridor", "open_space")


def test_until_place_holds_for_any_of_several_places():
    stop = UntilPlace(("doorway", "room"), frames=2)
    assert stop.description == "until doorway or room"
    assert not stop.update(_percept("doorway"))
    assert stop.update(_percept("room"))  # doorway then room: two frames out of the corridor
    assert not stop.update(_percept("corridor"))
    with pytest.raises(ValueError, match="kitchen"):
        UntilPlace(("doorway", "kitchen"))


def _door_percept(doors: list[tuple[float, float]], odometry=(0.0, 0.0, 0.0)) -> Percept:
    """A percept whose door columns cover each ``(centre, aperture)`` (radians)."""
    az = panorama_azimuths(256)
    prob = np.zeros(256)
    for centre, aperture in doors:
        prob[np.abs(np.angle(np.exp(1j * (az - centre)))) <= aperture / 2] = 0.9
    return Percept(
        time=0.0, odometry=np.asarray(odometry, float), door_prob=prob, door_azimuth=az
    )


def test_until_door_counts_a_door_followed_for_frames_and_finds_it_again_from_elsewhere():
    """A run of columns subtending 3 deg abreast is no door beside the robot (tuning building
    20086), nor is a door seen abreast for one frame (20025); a door followed for
    ``confirm_frames`` frames fires, and is looked for, after the robot moved, where it is."""

    stop = UntilDoor("left", confirm_frames=3)
    # A door 1 m to the left: its aperture for the EKF's width prior.
    width = DoorEKFConfig().width_prior
    door = (math.radians(90), 2 * math.atan(width / 2))
    sliver = (math.radians(90), math.radians(3))
    frames = [[], [sliver], [sliver], [sliver], [sliver], [], [door], [], [door], [door]]
    assert not any(stop.update(_door_percept(f)) for f in frames)
    assert stop.count == 0 and stop.bearing_from(np.zeros(3)) is None
    assert stop.update(_door_percept([door]))  # the third frame in a row
    assert stop.count == 1 and not stop.ekf.initialized
    assert stop.bearing_from(np.zeros(3)) == pytest.approx(math.radians(90), abs=math.radians(2))
    # Backed up 0.5 m and turned 0.5 rad left: the door is at atan2(1, 0.5) - 0.5.
    seen = stop.bearing_from(np.array([-0.5, 0.0, 0.5]))
    assert seen == pytest.approx(math.atan2(1.0, 0.5) - 0.5, abs=math.radians(3))
    with pytest.raises(ValueError, match="confirm_frames"):
        UntilDoor("left", confirm_frames=0)


def test_a_door_passing_after_until_door_looks_for_the_door_from_where_the_robot_is():
    """The door stage of "enter the first room on the left" takes the door from the
    condition that stopped the corridor following, seen from the robot's pose when it starts
    (on a retry: after turning and backing up), not at the bearing it had when it fired."""

    stop = UntilDoor("left", confirm_frames=1)
    door = (math.radians(90), 2 * math.atan(DoorEKFConfig().width_prior / 2))  # 1 m away
    assert not stop.update(_door_percept([]))
    assert stop.update(_door_percept([door]))
    stage = _DoorAfter(stop, DoorPassingConfig(), DEFAULT_LIMITS)
    stage.reset()
    moved = np.array([-0.5, 0.0, 0.5])
    stage.step(_door_percept([], odometry=moved))
    assert stage.expected == pytest.approx(math.atan2(1.0, 0.5) - 0.5, abs=math.radians(3))
