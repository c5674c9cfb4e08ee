"""High-level behaviors as compositions of basic ones (thesis 7.6.5), and the mission plan.

A :class:`MissionStep` is the plain description the command language
(:mod:`omnideep.navigation.language`) produces; :func:`build_behavior` turns it into a
:class:`omnideep.navigation.arbitration.TripletBehavior` ``<start, stages, end>``:

=================================  ===================  ===========================================  ===================
high-level behavior                start places         stages                                       end places
=================================  ===================  ===========================================  ===================
follow corridor (until the end)    corridor             corridor following until a wall, a hall or   corridor, open_space
                                                        a doorway; out of a doorway, back into the
                                                        corridor
follow corridor until door N [S]   corridor             corridor following until door N on side S    corridor, doorway
follow hallway                     open_space           heading hold until a wall                    open_space
enter (the N-th) room [on S]       corridor, open_space corridor following until door N on S (when   room
                                   doorway              N is given), door passing towards side S,
                                                        on until the recogniser says room
get out of the room                room, doorway        door passing back through the door the       corridor, open_space
                                                        robot came in by (else the most probable
                                                        open door), ending ``out_beyond`` metres
                                                        beyond its door line
traverse the doorway               anywhere             door passing (the door ahead, else the most  not doorway
                                                        probable open one)
=================================  ===================  ===========================================  ===================

Door passing (:class:`omnideep.navigation.door_passing.DoorTraversal`) localises the door
with the EKF, lines the robot up on its normal (the thesis's "align, then rotate until the
front coincides with the opening"), and servos through it.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.arbitration import Arbiter, ArbiterConfig, TripletBehavior
from omnideep.navigation.avoidance import AvoidanceConfig
from omnideep.navigation.behavior import Stage, StageOutput
from omnideep.navigation.command import Command, RobotLimits, saturate
from omnideep.navigation.corridor import CorridorConfig, CorridorFollowing, CorridorMemory
from omnideep.navigation.door_passing import DoorMemory, DoorPassingConfig, DoorTraversal
from omnideep.navigation.perception import Percept, door_sightings
from omnideep.navigation.recovery import Retreat, RetreatConfig
from omnideep.navigation.safety import SafetyConfig
from omnideep.navigation.stops import (
    FirstOf,
    StopCondition,
    UntilDoor,
    UntilPlace,
    UntilWall,
    place_names,
)
from omnideep.sim.robot import wrap_angle

__all__ = [
    "Until",
    "MissionStep",
    "NavigationConfig",
    "HallwayFollowing",
    "AdvanceIntoPlace",
    "BackIntoPlace",
    "build_behavior",
    "build_mission",
    "navigator",
]

Kind = Literal[
    "follow_corridor", "follow_hallway", "enter_room", "get_out_of_room", "traverse_doorway"
]
Side = Literal["left", "right", "any"]


@dataclass(frozen=True)
class Until:
    """A stop condition in words: ``"door"`` (the ``ordinal``-th door on ``side``) or ``"wall"``."""

    what: Literal["door", "wall"]
    ordinal: int = 1
    side: Side = "any"

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "what": self.what in ("door", "wall"),
                "ordinal": self.ordinal >= 1,
                "side": self.side in ("left", "right", "any"),
            },
        )

    def describe(self) -> str:
        if self.what == "wall":
            return "until the end"
        where = "" if self.side == "any" else f" on the {self.side}"
        return f"until door {self.ordinal}{where}"


@dataclass(frozen=True)
class MissionStep:
    """One high-level behavior of a mission, as the command language gives it.

    Attributes:
        kind: which behavior.
        until: the stop condition of a following behavior (None: until a wall).
        ordinal: for ``enter_room``: the ``ordinal``-th door on ``side`` (None: the door is
            already beside or ahead of the robot).
        side: for ``enter_room``: where the room is.
        text: the words it was parsed from.
    """

    kind: Kind
    until: Until | None = None
    ordinal: int | None = None
    side: Side = "any"
    text: str = ""

    def __post_init__(self) -> None:
        kinds = (
            "follow_corridor",
            "follow_hallway",
            "enter_room",
            "get_out_of_room",
            "traverse_doorway",
        )
        check_fields(
            self,
            {
                "kind": self.kind in kinds,
                "ordinal": self.ordinal is None or self.ordinal >= 1,
                "side": self.side in ("left", "right", "any"),
            },
        )

    def describe(self) -> str:
        """A canonical English description."""
        if self.kind == "follow_corridor":
            return f"follow the corridor {(self.until or Until('wall')).describe()}"
        if self.kind == "follow_hallway":
            return "follow the hallway until a wall"
        if self.kind == "enter_room":
            nth = f" {_ORDINAL_NAMES.get(self.ordinal, str(self.ordinal))}" if self.ordinal else ""
            where = "" if self.side == "any" else f" on the {self.side}"
            return f"enter the{nth} room{where}"
        if self.kind == "get_out_of_room":
            return "get out of the room"
        return "traverse the doorway"


_ORDINAL_NAMES = {1: "first", 2: "second", 3: "third", 4: "fourth", 5: "fifth", 6: "sixth"}


@dataclass(frozen=True)
class NavigationConfig:
    """Every parameter of the behaviors (the ``navigation`` section of a run config).

    Attributes:
        limits, corridor, avoidance, door, safety, arbiter: the parts' configs.
        wall_distance: "until a wall" holds within this distance ahead, metres.
        end_distance: while looking for a door, the corridor has ended (and the behavior
            fails) when the path is blocked this close ahead, metres; shorter than
            ``wall_distance`` so that a door near the corridor's end still comes abreast.
        hallway_speed: forward speed while following a hallway, m/s.
        hallway_gain: heading-hold gain in a hallway, 1/s.
        advance_frames: after door passing, the robot goes on until the place recogniser
            reports the commanded place for this many frames ...
        advance_distance: ... or this many metres (:class:`AdvanceIntoPlace`).
        open_space_frames: "until the end" of a corridor also holds once the place
            recogniser reports open space for this many frames in a row (the corridor opened
            into a hall).
        leave_frames: "until the end" also holds once the recogniser reports a doorway or a
            room for this many frames in a row (the corridor ended in a doorway the corridor
            following drove into); wherever it ends outside a corridor or a hall, the robot
            backs out until the recogniser reports one for this many frames
            (:class:`BackIntoPlace`).
        back_distance: how far that back-out reverses at most, metres.
        room_frames: corridor following that looks for a door fails once the recogniser has
            said room for this many frames in a row (it left the corridor,
            :class:`omnideep.navigation.corridor.CorridorFollowing`).
        doorway_aperture: the back-out also runs while a door sighting subtends this much
            (the robot stands in its doorway; :class:`BackIntoPlace`), radians; None: never.
        out_beyond: "get out of the room" stops this far beyond the door line, metres:
            outside the doorway (0.6 m around a door opening) with the door EKF's error
            (~0.15 m), and outside the doorway of a door facing it across a corridor 1.6 m
            wide (the generator's narrowest). Carried on until the recogniser said corridor,
            a robot leaving a room crossed the corridor into the doorway opposite.
    """

    limits: RobotLimits = field(default_factory=RobotLimits)
    corridor: CorridorConfig = field(default_factory=CorridorConfig)
    avoidance: AvoidanceConfig = field(default_factory=AvoidanceConfig)
    door: DoorPassingConfig = field(default_factory=DoorPassingConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    arbiter: ArbiterConfig = field(default_factory=ArbiterConfig)
    wall_distance: float = 1.2
    end_distance: float = 0.7
    hallway_speed: float = 0.35
    hallway_gain: float = 1.0
    open_space_frames: int = 5
    leave_frames: int = 5
    back_distance: float = 1.2
    room_frames: int = 25
    doorway_aperture: float | None = math.radians(75.0)
    advance_frames: int = 3
    advance_distance: float = 1.5
    out_beyond: float = 0.9

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "wall_distance": self.wall_distance > 0,
                "end_distance": self.end_distance > 0,
                "hallway_speed": self.hallway_speed > 0,
                "hallway_gain": self.hallway_gain > 0,
                "open_space_frames": self.open_space_frames >= 1,
                "leave_frames": self.leave_frames >= 1,
                "back_distance": self.back_distance > 0,
                "room_frames": self.room_frames >= 1,
                "doorway_aperture": self.doorway_aperture is None
                or 0 < self.doorway_aperture < 2 * math.pi,
                "advance_frames": self.advance_frames >= 1,
                "advance_distance": self.advance_distance >= 0,
                "out_beyond": self.out_beyond > 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "navigation") -> NavigationConfig:
        return config_from_dict(cls, data, source=source)


class HallwayFollowing:
    """Drive straight on in open space (heading hold on odometry) until a stop condition.

    Args:
        stop: the stop condition.
        speed: forward speed, m/s.
        gain: heading-hold gain, 1/s.
        limits: velocity limits.
    """

    name = "hallway following"

    def __init__(self, stop: StopCondition, speed: float, gain: float, limits: RobotLimits) -> None:
        self.stop = stop
        self.speed = speed
        self.gain = gain
        self.limits = limits
        self._heading: float | None = None

    def reset(self) -> None:
        self.stop.reset()
        self._heading = None

    def step(self, percept: Percept) -> StageOutput:
        yaw = float(np.asarray(percept.odometry)[2])
        if self._heading is None:
            self._heading = yaw
        if self.stop.update(percept):
            return StageOutput(
                Command(0.0, 0.0),
                done=True,
                message=f"hallway following: {self.stop.description} reached",
            )
        error = float(wrap_angle(self._heading - yaw))
        return StageOutput(
            saturate(self.speed, self.gain * error, self.limits), message="following the hallway"
        )


class AdvanceIntoPlace:
    """After a doorway: straight on (heading hold on odometry) until the place recogniser
    reports one of ``places`` for ``frames`` frames in a row, or ``max_distance`` is driven.

    Door passing ends a short way past the door line, where the recogniser can still see the
    doorway around the robot; this stage carries the robot on into the room (or the corridor)
    so that the end check sees the place it was commanded to. It never fails: the end check
    does.

    Args:
        places: :data:`omnideep.classes.PLACE` names.
        frames: consecutive frames needed.
        max_distance: metres at most.
        speed: forward speed, m/s.
        gain: heading-hold gain, 1/s.
        limits: velocity limits.
    """

    name = "advancing into the place"
    #: The arbiter ends this stage where a stuck robot got to (the end check decides).
    stuck_is_done = True
    #: A wrong end place is not retried from here: straight on from a wrong place leads to
    #: no other (the arbiter retries the stage before, ``ArbiterConfig.retries``).
    retry_from = False

    def __init__(
        self,
        places: tuple[str, ...],
        frames: int,
        max_distance: float,
        speed: float,
        gain: float,
        limits: RobotLimits,
    ) -> None:
        self.places = place_names(places, "AdvanceIntoPlace.places")
        self.frames = frames
        self._arrived = UntilPlace(self.places, frames)
        self.max_distance = max_distance
        self.speed = speed
        self.gain = gain
        self.limits = limits
        self.reset()

    def reset(self) -> None:
        self._from: np.ndarray | None = None
        self._heading: float | None = None
        self._arrived.reset()

    def step(self, percept: Percept) -> StageOutput:
        o = np.asarray(percept.odometry, np.float64)
        if self._from is None:
            self._from, self._heading = o.copy(), float(o[2])
        if self._arrived.update(percept):
            return StageOutput(Command(0.0, 0.0), done=True, message=f"in {percept.place_name}")
        if math.hypot(*(o[:2] - self._from[:2])) >= self.max_distance:
            return StageOutput(
                Command(0.0, 0.0), done=True, message=f"advanced {self.max_distance:g} m"
            )
        error = float(wrap_angle(self._heading - float(o[2])))
        return StageOutput(
            saturate(self.speed, self.gain * error, self.limits), message="advancing"
        )


class BackIntoPlace:
    """After corridor following "until the end": where the recogniser does not report one of
    ``places`` (the robot ended in a doorway or a room), or a door sighting subtends at least
    ``doorway_aperture`` (the robot stands in a door's doorway), reverse straight back until
    it reports one of them, with no such door, for ``frames`` frames in a row, or
    ``max_distance`` is reversed.

    Corridor following "until the end" drives on where the free space leads: a corridor that
    ends in an open doorway leads it into the doorway, or through it into the room (tuning
    buildings 20001, 20009, 20019), before a wall comes within ``wall_distance``; a door
    beside the corridor's end puts the robot that stops at the wall in its doorway (20019,
    20026 and 20030 with a candidate place model that recognised those doorways). This stage takes the robot back the way it just drove (straight back
    along its heading, the :class:`omnideep.navigation.recovery.Retreat` control, which also
    stops as soon as the odometry does not follow: something behind). It does nothing when
    the recogniser already reports one of ``places`` and no door is that wide, and it never
    fails: the end check does.

    The door test (session 8) is for a corridor that ends beside a door: stopped at the wall,
    the robot stood in that door's doorway (within 0.6 m of its opening) while the recogniser
    said corridor (tuning buildings 20019, 20021, 20026). From 0.6 m, a 0.9 m opening
    subtends 74 degrees; at the stop of "until the end" on tuning 20000-20031 the widest door
    sighting was 77-103 degrees in all 6 runs that stopped in a doorway, and 7-73 degrees in
    the 21 that did not.

    Args:
        places: :data:`omnideep.classes.PLACE` names to end in.
        frames: consecutive frames needed.
        max_distance: metres at most.
        limits: velocity limits.
        doorway_aperture: radians (None: no door test).
        door_threshold: door-probability threshold of a sighting.
    """

    name = "backing into the place"
    stuck_is_done = True

    def __init__(
        self,
        places: tuple[str, ...],
        frames: int,
        max_distance: float,
        limits: RobotLimits,
        doorway_aperture: float | None = None,
        door_threshold: float = 0.5,
    ) -> None:
        self.places = place_names(places, "BackIntoPlace.places")
        self.frames = frames
        self.doorway_aperture = doorway_aperture
        self.door_threshold = door_threshold
        self._back = UntilPlace(self.places, frames)
        # 0.15 m/s backwards (3 cm a frame at 5 Hz); the retreat gives up after one frame
        # per 2 cm of the distance, plus 10.
        config = RetreatConfig(distance=max_distance, speed=0.15, max_frames=int(max_distance / 0.02) + 10)
        self.retreat = Retreat(config, limits)
        self.reset()

    def reset(self) -> None:
        self.retreat.cancel()
        self._started = False
        self._back.reset()
        self._door_clear = 0  # frames in a row without a door this wide

    def in_doorway(self, percept: Percept) -> bool:
        """Whether a door sighting subtends at least ``doorway_aperture``."""
        if self.doorway_aperture is None or percept.door_prob is None:
            return False
        sightings = door_sightings(
            percept.door_prob,
            percept.door_azimuth,
            threshold=self.door_threshold,
            state=percept.door_state,
        )
        return any(s.aperture >= self.doorway_aperture for s in sightings)

    def step(self, percept: Percept) -> StageOutput:
        o = np.asarray(percept.odometry, np.float64)
        door = self.in_doorway(percept)
        self._door_clear = 0 if door else self._door_clear + 1
        if not self._started:
            self._started = True
            if percept.place_name in self.places and not door:
                return StageOutput(Command(0.0, 0.0), done=True, message=f"in {percept.place_name}")
            d = self.retreat.config.distance
            behind = o[:2] - np.outer(np.linspace(d, 0.0, 11), [math.cos(o[2]), math.sin(o[2])])
            started = self.retreat.start(behind, o)
            assert started, "the line behind the robot starts `distance` away"
        if self._back.update(percept) and self._door_clear >= self.frames:
            self.retreat.cancel()
            return StageOutput(Command(0.0, 0.0), done=True, message=f"back in {percept.place_name}")
        back = self.retreat.step(o, percept.time)
        if back is None:
            return StageOutput(Command(0.0, 0.0), done=True, message="backed out")
        return StageOutput(back, message="backing out")


def _side_bearing(side: Side) -> float | None:
    return {"left": math.pi / 2, "right": -math.pi / 2, "any": None}[side]


def build_behavior(
    step: MissionStep,
    config: NavigationConfig = NavigationConfig(),
    memory: DoorMemory | None = None,
    corridor_memory: CorridorMemory | None = None,
) -> TripletBehavior:
    """The triplet behavior of one mission step (see the module's table).

    Args:
        step: the step.
        config: parameters.
        memory: the door memory the mission's behaviors share: door passing records the door
            it went through, and "get out of the room" goes back through it.
        corridor_memory: the direction of travel along the corridor the mission's corridor
            following shares (after a room visit it goes on the way it went).
    """
    c = config
    name = step.text or step.describe()

    def advance(places: tuple[str, ...]) -> AdvanceIntoPlace:
        return AdvanceIntoPlace(
            places, c.advance_frames, c.advance_distance, c.hallway_speed, c.hallway_gain, c.limits
        )

    def the_end() -> list[StopCondition]:
        # The end of a corridor: a wall ahead, or the corridor opening into a hall.
        return [UntilWall(c.wall_distance), UntilPlace("open_space", c.open_space_frames)]

    def stop_of(until: Until | None) -> StopCondition:
        if until is None or until.what == "wall":
            return FirstOf(*the_end())
        return UntilDoor(until.side, until.ordinal)

    if step.kind == "follow_corridor" and (step.until is None or step.until.what == "wall"):

        def to_the_end() -> Sequence[Stage]:
            # ... or into a doorway at the corridor's end: then back out of it.
            stop = FirstOf(UntilPlace(("doorway", "room"), c.leave_frames), *the_end())
            return [
                CorridorFollowing(stop, c.corridor, c.limits, memory=corridor_memory),
                BackIntoPlace(
                    ("corridor", "open_space"),
                    c.leave_frames,
                    c.back_distance,
                    c.limits,
                    doorway_aperture=c.doorway_aperture,
                    door_threshold=c.door.threshold,
                ),
            ]

        return TripletBehavior(name, ("corridor",), to_the_end, ("corridor", "open_space"))
    if step.kind == "follow_corridor":
        return TripletBehavior(
            name,
            ("corridor",),
            lambda: [
                CorridorFollowing(
                    stop_of(step.until),
                    c.corridor,
                    c.limits,
                    end_distance=c.end_distance,
                    memory=corridor_memory,
                    room_frames=c.room_frames,
                )
            ],
            ("corridor", "doorway"),
        )
    if step.kind == "follow_hallway":
        return TripletBehavior(
            name,
            ("open_space",),
            lambda: [
                HallwayFollowing(stop_of(step.until), c.hallway_speed, c.hallway_gain, c.limits)
            ],
            ("open_space",),
        )
    if step.kind == "enter_room":

        def stages() -> Sequence[Stage]:
            out: list[Stage] = []
            if step.ordinal is not None:
                until = UntilDoor(step.side, step.ordinal)
                out.append(
                    CorridorFollowing(
                        until,
                        c.corridor,
                        c.limits,
                        end_distance=c.end_distance,
                        memory=corridor_memory,
                        room_frames=c.room_frames,
                    )
                )
                out.append(_DoorAfter(until, c.door, c.limits, memory))
            else:
                out.append(DoorTraversal(_side_bearing(step.side), c.door, c.limits, memory=memory))
            out.append(advance(("room",)))
            return out

        return TripletBehavior(name, ("corridor", "open_space", "doorway"), stages, ("room",))
    if step.kind == "get_out_of_room":
        return TripletBehavior(
            name,
            ("room", "doorway"),
            lambda: [
                DoorTraversal(
                    None,
                    dataclasses.replace(c.door, exit_beyond=c.out_beyond),
                    c.limits,
                    memory=memory,
                    back=True,
                ),
            ],
            ("corridor", "open_space"),
        )
    return TripletBehavior(
        name,
        None,
        lambda: [
            DoorTraversal(
                0.0, dataclasses.replace(c.door, match_gate=math.pi), c.limits, memory=memory
            )
        ],
        ("room", "corridor", "open_space"),
    )


class _DoorAfter(DoorTraversal):
    """Door passing towards the door an :class:`UntilDoor` condition stopped at."""

    def __init__(
        self,
        until: UntilDoor,
        config: DoorPassingConfig,
        limits: RobotLimits,
        memory: DoorMemory | None = None,
    ) -> None:
        self.until = until
        super().__init__(None, config, limits, memory=memory)

    def reset(self) -> None:
        super().reset()
        self._handed_over = False

    def step(self, percept: Percept) -> StageOutput:
        if not self._handed_over:
            self._handed_over = True
            # Where the door is from here: on a retry the robot has turned and backed up
            # since the condition fired.
            self.expected = self.until.bearing_from(percept.odometry)
            self.ekf = self.until.ekf  # localised while driving past the door
        return super().step(percept)


def build_mission(
    steps: Sequence[MissionStep], config: NavigationConfig = NavigationConfig()
) -> list[TripletBehavior]:
    """The triplet behaviors of a mission (sharing one :class:`DoorMemory` and one
    :class:`CorridorMemory`)."""
    memory, corridor_memory = DoorMemory(), CorridorMemory()
    return [build_behavior(s, config, memory, corridor_memory) for s in steps]


def navigator(
    mission: str | Sequence[MissionStep], config: NavigationConfig = NavigationConfig()
) -> Arbiter:
    """An :class:`Arbiter` running ``mission`` (a sentence of the command language, or steps).

    Raises:
        omnideep.navigation.language.MissionParseError: a sentence that does not parse.
    """
    if isinstance(mission, str):
        from omnideep.navigation.language import parse_mission

        mission = parse_mission(mission)
    return Arbiter(
        build_mission(mission, config),
        config.arbiter,
        avoidance=config.avoidance,
        safety=config.safety,
        limits=config.limits,
    )
