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
    from omnideep.navigation.missions import MissionStep, build_behavior

    behavior = build_behavior(MissionStep("follow_corridor"))
    (stage,) = behavior.stages()
    assert isinstance(stage, CorridorFollowing) and isinstance(stage.stop, FirstOf)
    assert behavior.end == ("corridor", "open_space")
