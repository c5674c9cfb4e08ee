"""Stop conditions: "until the end" of a corridor is a wall ahead or the corridor opening into a hall."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import PLACE
from omnideep.navigation.perception import Percept
from omnideep.navigation.stops import FirstOf, UntilPlace, UntilWall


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
