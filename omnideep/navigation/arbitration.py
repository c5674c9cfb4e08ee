"""Behavior arbitration (thesis 7.3, 7.6): triplets checked against the place recogniser,
obstacle avoidance always active, the safety supervisor above all, status reports.

A high-level behavior is a :class:`TripletBehavior` ``<start places, stages, end places>``.
The :class:`Arbiter` runs a mission (a list of them) one frame at a time:

1. **safety** (:class:`omnideep.navigation.safety.SafetySupervisor`): missing or stale
   perception, an odometry spike or an unknown front stops the robot, with the reason; a
   spike is absorbed into an odometry correction so the behaviors see continuous odometry;
   the laser's hits are marked as obstacles (``laser_safety``) and the blind disc of the
   bird's-eye grid is then filled from earlier frames (``memory``);
2. **activation**: before a behavior starts, the place recogniser (place probabilities
   averaged over the last ``place_window`` frames) must report one of its start places;
   if it does not, the robot turns in place once around (``look_turn_rate``, at most
   ``look_frames`` frames: the place model sees the rotated image of the same place) and
   the place averaged over the whole turn decides; still not one of them, the behavior is
   *rejected* (reported, and the mission moves on);
3. **stages**: the active stage runs every frame; **obstacle avoidance**
   (:class:`omnideep.navigation.avoidance.ObstacleAvoidance`) overrides its command while the
   path along the heading the stage steers to (its turn rate times ``steer_horizon``) is
   blocked and the stage asks to move forward (a turn in place
   cannot hit anything with the robot's disc footprint, so it passes and ends a manoeuvre);
   a stage stuck on the spot first backs the robot up along the way it came
   (:mod:`omnideep.navigation.recovery`, ``recoveries`` times per behavior) and starts again;
   a stage and obstacle avoidance turning the robot in place against each other
   (:class:`TugOfWar`, ``tug_turns``) hand it to obstacle avoidance alone for a short way;
   last, the **footprint guard** (:mod:`omnideep.navigation.footprint`) refuses a forward
   command whose next frame brings the robot's disc within ``footprint_margin`` of an
   obstacle it approaches (a grid cell or a sonar echo beside it, outside the avoidance's
   strip) and turns the robot away from it in place instead;
4. **end check**: after the last stage the robot stands still for ``verify_frames`` frames
   and the place recogniser's answer is compared with the commanded end places (a
   disagreeing answer gets the same second look as at activation): the behavior
   *succeeded* or *failed* (also on a stage failure or after ``max_frames``);
5. **retry**: a failed stage, or a wrong end place where the attempt ended in one of the
   behavior's start places (no progress), is tried again ``retries`` times (a behavior
   tree's retry node): the stage starts afresh, after backing up along the way the robot
   came when a stage failed; only then the behavior fails. A stage that fails where the
   place recogniser already reports an end place the behavior did not start in goes to
   the end check instead (``goal_check``).

Each frame returns the command and a :class:`Report`; finished behaviors are listed in
:attr:`Arbiter.results`.
"""

from __future__ import annotations

import dataclasses
import math
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from omnideep.classes import PLACE
from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.avoidance import AvoidanceConfig, ObstacleAvoidance, with_laser_obstacles
from omnideep.navigation.behavior import Stage
from omnideep.navigation.command import (
    DEFAULT_LIMITS,
    STOP,
    Command,
    RobotLimits,
    odometry_held,
    saturate,
)
from omnideep.navigation.footprint import grid_obstacles, guard_command, sonar_echoes
from omnideep.navigation.legs import leg_gaps, scan_legs
from omnideep.navigation.perception import FreeSpaceMemory, Percept
from omnideep.navigation.recovery import PathHistory, Retreat, RetreatConfig
from omnideep.navigation.safety import SafetyConfig, SafetySupervisor
from omnideep.sim.robot import PIONEER_RADIUS, pose_between, pose_compose, wrap_angle

__all__ = [
    "ArbiterConfig",
    "TripletBehavior",
    "Report",
    "BehaviorResult",
    "ProgressMonitor",
    "BumpMemory",
    "Arbiter",
]

#: Growth of the laser's hits, and of the gaps between furniture legs, in the bird's-eye grid
#: the behaviors see (the hits are grown by ``ArbiterConfig.narrow_laser_inflate`` instead
#: while a stage threads a doorway), metres.
_LASER_INFLATE = 0.08

Status = Literal[
    "running",
    "avoiding",
    "stopped",
    "verifying",
    "retrying",
    "rejected",
    "succeeded",
    "failed",
    "finished",
]


@dataclass(frozen=True)
class ArbiterConfig:
    """Parameters of the arbitration.

    Attributes:
        place_window: frames of place probabilities averaged for a place decision.
        verify_frames: frames the robot stands still before the end-place check.
        max_frames: frames after which a behavior fails (a timeout).
        abort_on_failure: stop the whole mission at the first rejected or failed behavior.
        memory: fill the unknown bird's-eye cells (the blind disc under the robot) from
            earlier frames (:class:`omnideep.navigation.perception.FreeSpaceMemory`).
        steer_horizon: the heading a stage steers to is its turn rate times this, seconds
            (what obstacle avoidance checks the path along).
        laser_safety: the laser's hits (a percept with ``laser_azimuth``) are marked as
            obstacles in the bird's-eye grid the behaviors and obstacle avoidance see (and
            remembered into the blind disc with it): they place overhanging furniture where
            the floor-only view cannot
            (:func:`omnideep.navigation.avoidance.with_laser_obstacles`); the maps still
            use vision only.
        loop_frames: a behavior fails ("going round in circles") when over its last
            ``loop_frames`` frames the robot turned more than ``loop_turn`` one way while
            staying within ``loop_radius`` of where it was (:class:`ProgressMonitor`); the
            mission goes on with the next behavior instead of running out of frames.
        loop_turn: radians.
        loop_radius: metres.
        stuck_frames: a behavior whose robot stays within ``stuck_radius`` for this many
            frames is stuck (:class:`ProgressMonitor`): it fails, or, in a stage that only
            carries the robot on (``stuck_is_done``), that stage ends.
        stuck_radius: metres.
        narrow_laser_inflate: the laser's hits are grown by this (instead of 0.08 m) while
            the stage threads a doorway (``narrow``), metres.
        leg_gaps: with ``laser_safety``, the gaps between furniture legs in the scan
            (:mod:`omnideep.navigation.legs`: a table top or a chair seat overhangs them) are
            marked as obstacles too (grown by 0.08 m), except while the stage threads a
            doorway and is not yet ``past_opening`` (door passing's exit went on into the
            room and drove 20118 and 40011 at tables 0.5-1.2 m past the door line).
        bump_frames: a forward command the odometry did not follow (the robot is held
            against something it does not see: a table top above the laser, beyond where the
            floor-only view puts it) marks an obstacle just ahead of where the robot stood,
            for this many frames (:class:`BumpMemory`; 0 turns it off).
        recoveries: a stuck stage (not ``stuck_is_done``) first backs the robot up along
            the way it came (:class:`omnideep.navigation.recovery.Retreat`) and restarts,
            this many times per behavior, before it fails (0: it fails at once).
        retreat_distance: how far back along its path the robot backs up, metres.
        look_frames: when the start place disagrees with a behavior's start places (or the
            end place with its end places), the robot turns in place once around (its
            odometry's yaw), for at most this many frames, and decides on the place averaged
            over the turn (0: decide at once).
        look_turn_rate: the turn rate of that look around, rad/s.
        footprint_margin: the footprint guard keeps this clearance beyond the robot's disc
            (``radius``) to the obstacles (grid cells, sonar echoes) a forward command
            approaches (:mod:`omnideep.navigation.footprint`), metres; None turns it off.
        footprint_horizon: how far ahead the guard predicts a command, seconds (one frame
            at the loop's 5 Hz).
        radius: the robot's footprint radius, metres.
        tug_turns: a stage and obstacle avoidance turning the robot in place against each
            other this many times in a row (:class:`TugOfWar`) hand the robot to obstacle
            avoidance alone, which turns it to the nearest clear heading and drives on ...
            (0 turns it off)
        commit_frames: ... for at most this many frames ...
        commit_distance: ... or this far, metres; then the stage, which kept running
            unheard, steers again from there.
        retries: a behavior that fails (a stage fails, or stays stuck after its
            ``recoveries``, or the end check finds a place not among its end places) tries
            again this many times before it fails, as a behavior tree's retry node does
            (nav2's ``RecoveryNode``): a failed stage is started afresh, after backing the
            robot up along its path (``retreat_distance``) where the path allows. A wrong end
            place is retried only where the attempt made no progress, i.e. it ended in one of
            the behavior's start places other than a doorway (a doorway is half-way, and
            going through the door again from there led back); the behavior's last stage
            that can take the robot into another place (not one that only carries it on,
            ``retry_from`` False) starts again where the robot stands. Timeouts and
            rejections are not retried. 0 turns it off.
        goal_check: a stage that fails while the place recogniser reports one of the
            behavior's end places (neither one of its start places nor the place the
            behavior started in: "traverse the doorway" starts anywhere and may end in a
            corridor, so a corridor is no progress from a corridor) does not fail the behavior:
            the end check decides (a door traversal that "lost the door" once inside the
            room; :meth:`Arbiter._stage_failed`).
    """

    place_window: int = 5
    verify_frames: int = 3
    max_frames: int = 1500
    abort_on_failure: bool = False
    memory: bool = True
    steer_horizon: float = 1.0
    laser_safety: bool = True
    loop_frames: int = 150
    loop_turn: float = 4.0 * math.pi
    loop_radius: float = 1.0
    stuck_frames: int = 100
    stuck_radius: float = 0.25
    bump_frames: int = 150
    narrow_laser_inflate: float = 0.02
    leg_gaps: bool = True
    recoveries: int = 1
    retreat_distance: float = 0.5
    look_frames: int = 60
    look_turn_rate: float = 0.8
    footprint_margin: float | None = 0.08
    footprint_horizon: float = 0.2
    radius: float = PIONEER_RADIUS
    tug_turns: int = 4
    commit_frames: int = 20
    commit_distance: float = 0.4
    retries: int = 1
    goal_check: bool = True

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "place_window": self.place_window >= 1,
                "verify_frames": self.verify_frames >= 1,
                "max_frames": self.max_frames >= 1,
                "steer_horizon": self.steer_horizon > 0,
                "loop_frames": self.loop_frames >= 2,
                "loop_turn": self.loop_turn > 0,
                "loop_radius": self.loop_radius > 0,
                "stuck_frames": 2 <= self.stuck_frames <= self.loop_frames,
                "stuck_radius": self.stuck_radius > 0,
                "bump_frames": self.bump_frames >= 0,
                "narrow_laser_inflate": self.narrow_laser_inflate >= 0,
                "recoveries": self.recoveries >= 0,
                "retreat_distance": self.retreat_distance > 0,
                "look_frames": self.look_frames >= 0,
                "look_turn_rate": self.look_turn_rate > 0,
                "footprint_margin": self.footprint_margin is None or self.footprint_margin >= 0,
                "footprint_horizon": self.footprint_horizon > 0,
                "radius": self.radius > 0,
                "tug_turns": self.tug_turns >= 0,
                "commit_frames": self.commit_frames >= 1,
                "commit_distance": self.commit_distance > 0,
                "retries": self.retries >= 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "arbiter") -> ArbiterConfig:
        return config_from_dict(cls, data, source=source)


@dataclass
class TripletBehavior:
    """``<start places, behavior, end places>``.

    Attributes:
        name: what the behavior is called in reports ("enter the second room on the left").
        start: places (:data:`omnideep.classes.PLACE` names) it may start in; None: anywhere.
        stages: factory of its stages, in order (called at activation, so a behavior can be
            retried with fresh state).
        end: places it must end in; None: anywhere.
    """

    name: str
    start: tuple[str, ...] | None
    stages: Callable[[], Sequence[Stage]]
    end: tuple[str, ...] | None

    def __post_init__(self) -> None:
        for places, what in ((self.start, "start"), (self.end, "end")):
            bad = [p for p in places or () if p not in PLACE]
            if bad:
                raise ValueError(
                    f"TripletBehavior {self.name!r}: unknown {what} place(s) {bad}; known: {PLACE}"
                )


@dataclass(frozen=True)
class Report:
    """The status of one frame.

    Attributes:
        time: the percept's time, seconds.
        behavior: index of the active high-level behavior (``len(mission)`` once finished).
        name: its name ("" once finished).
        stage: the active stage's name ("" outside stages).
        status: what happened this frame.
        message: why (the safety reason, a stage message, the place check).
        place: the place recogniser's current answer, or None without place input.
        command: the command sent.
    """

    time: float
    behavior: int
    name: str
    stage: str
    status: Status
    message: str
    place: str | None
    command: Command


@dataclass(frozen=True)
class BehaviorResult:
    """How a high-level behavior ended.

    Attributes:
        name: the behavior.
        status: ``"succeeded"``, ``"failed"`` or ``"rejected"``.
        message: why.
        start_place, end_place: the recogniser's answer at activation and at the end.
        frames: frames it was active.
        retried: why each earlier attempt failed (``ArbiterConfig.retries``); empty when
            the first attempt ended it.
    """

    name: str
    status: Literal["succeeded", "failed", "rejected"]
    message: str
    start_place: str | None
    end_place: str | None
    frames: int
    retried: tuple[str, ...] = ()


class TugOfWar:
    """Detects a stage and obstacle avoidance turning the robot in place against each other.

    Near a door the stage turns the robot towards the opening; the wide strip along that
    heading is blocked by the door's posts, so obstacle avoidance turns it back to the nearest
    clear heading; there the stage turns it towards the door again, and the robot turns back
    and forth on the spot until the stuck rule fails the behavior (tuning building 20029
    leaving its room, 160 frames of +0.65 / -0.26 rad/s in place). Each turn in place whose
    sign is opposite to the previous one's, by the other party, with the robot still within
    ``radius`` of where the tugging began, is one tug.

    Args:
        tugs: tugs in a row that make a tug of war.
        radius: the robot moving this far ends the count, metres.
    """

    def __init__(self, tugs: int, radius: float = 0.05) -> None:
        if tugs < 1 or not radius > 0:
            raise ValueError(f"TugOfWar needs tugs >= 1 and radius > 0; got {tugs}, {radius}")
        self.tugs, self.radius = tugs, radius
        self.reset()

    def reset(self) -> None:
        self._count = 0
        self._last: tuple[str, float] | None = None  # (who, sign) of the last turn in place
        self._anchor: np.ndarray | None = None

    def update(self, who: str, command: Command, odometry: np.ndarray) -> bool:
        """Record this frame's command (``who``: ``"stage"`` or ``"avoidance"``); True once
        ``tugs`` tugs came in a row."""
        xy = np.asarray(odometry, np.float64)[:2]
        if self._anchor is None or math.hypot(*(xy - self._anchor)) > self.radius:
            self._count, self._last, self._anchor = 0, None, xy.copy()
        if command.v != 0.0 or command.w == 0.0:
            self._count, self._last = 0, None
            return False
        sign = math.copysign(1.0, command.w)
        if self._last is not None and self._last[0] != who and self._last[1] != sign:
            self._count += 1
        elif self._last is not None and self._last[0] != who:
            self._count = 0
        self._last = (who, sign)
        return self._count >= self.tugs


class ProgressMonitor:
    """Detects a behavior going round in circles: over the last ``frames`` odometry poses
    the robot turned more than ``turn`` radians one way (the heading changes summed with
    their signs: turning back and forth in a doorway while obstacle avoidance and door
    passing take turns is slow progress, not a loop) while every pose stayed within
    ``radius`` metres of their centroid.

    It also reports a robot **stuck**: every one of the last ``stuck_frames`` poses within
    ``stuck_radius`` of their centroid (a stage and obstacle avoidance turning the robot
    back and forth on the spot, e.g. pressed against furniture it does not see).

    Args:
        frames: the window, frames.
        turn: total turning that counts as a loop, radians.
        radius: metres.
        stuck_frames: frames (at most ``frames``).
        stuck_radius: metres.
    """

    def __init__(
        self,
        frames: int,
        turn: float,
        radius: float,
        stuck_frames: int = 100,
        stuck_radius: float = 0.25,
    ) -> None:
        if frames < 2 or not turn > 0 or not radius > 0:
            raise ValueError(
                f"ProgressMonitor needs frames >= 2, turn > 0, radius > 0; got {frames}, {turn}, {radius}"
            )
        if not 2 <= stuck_frames <= frames or not stuck_radius > 0:
            raise ValueError(
                f"ProgressMonitor needs 2 <= stuck_frames <= frames and stuck_radius > 0; got "
                f"{stuck_frames}, {stuck_radius}"
            )
        self.frames, self.turn, self.radius = frames, turn, radius
        self.stuck_frames, self.stuck_radius = stuck_frames, stuck_radius
        self.reset()

    def reset(self) -> None:
        self._xy: deque[np.ndarray] = deque(maxlen=self.frames)
        self._dyaw: deque[float] = deque(maxlen=self.frames - 1)
        self._yaw: float | None = None

    def update(self, odometry: np.ndarray) -> str | None:
        """Add a pose; returns why there is no progress, or None."""
        o = np.asarray(odometry, np.float64)
        if self._yaw is not None:
            self._dyaw.append(float(wrap_angle(o[2] - self._yaw)))
        self._yaw = float(o[2])
        self._xy.append(o[:2].copy())
        if len(self._xy) >= self.stuck_frames:
            spread = _spread(list(self._xy)[-self.stuck_frames :])
            if spread <= self.stuck_radius:
                return f"stuck: within {spread:.2f} m for {self.stuck_frames} frames"
        if len(self._xy) < self.frames:
            return None
        turned = abs(float(sum(self._dyaw)))
        spread = _spread(self._xy)
        if turned > self.turn and spread <= self.radius:
            return (
                f"going round in circles: turned {math.degrees(turned):.0f} deg within {spread:.2f} m "
                f"in {self.frames} frames"
            )
        return None


def _mean_place(probabilities: Sequence[np.ndarray]) -> str:
    """The place of the highest mean probability over frames."""
    return PLACE[int(np.argmax(np.mean(probabilities, axis=0)))]


def _spread(xy: Sequence[np.ndarray]) -> float:
    """The largest distance of the points ``xy`` (each ``(2,)``) from their centroid, metres."""
    a = np.stack(list(xy))
    return float(np.max(np.hypot(*(a - a.mean(axis=0)).T)))


class BumpMemory:
    """A bumper from odometry: a forward command the odometry did not follow marks an
    obstacle ahead.

    After a frame commanded at ``v`` (m/s) for ``dt`` seconds, the odometry moving less than
    ``ratio v dt`` means the robot was held (the simulated robot, like a real one against
    a table edge, only turns then). The point ``distance`` ahead of the pose it was held
    at is remembered in the odom frame for ``frames`` frames and marked as an obstacle of
    radius ``radius`` in every bird's-eye grid the behaviors see, so obstacle avoidance
    steers round what the perception missed.

    Args:
        frames: frames a bump is remembered.
        distance: metres ahead of the robot's centre (its radius and a margin).
        radius: metres marked around the point.
        ratio: fraction of the commanded travel below which the robot counts as held.
        min_speed: commands slower than this are not checked, m/s.
    """

    def __init__(
        self,
        frames: int = 50,
        distance: float = 0.34,
        radius: float = 0.15,
        ratio: float = 0.3,
        min_speed: float = 0.05,
    ) -> None:
        if frames < 1 or not distance > 0 or not radius > 0 or not 0 < ratio < 1:
            raise ValueError(
                "BumpMemory needs frames >= 1, distance > 0, radius > 0, 0 < ratio < 1; got "
                f"{frames}, {distance}, {radius}, {ratio}"
            )
        self.frames, self.distance, self.radius = frames, distance, radius
        self.ratio, self.min_speed = ratio, min_speed
        self.reset()

    def reset(self) -> None:
        self.points: list[tuple[np.ndarray, int]] = []  # (odom xy, frame index)
        self._frame = 0
        self._last: tuple[np.ndarray, float] | None = None

    def update(self, odometry: np.ndarray, time: float, commanded_v: float | None) -> bool:
        """This frame's odometry, and the forward speed commanded since the last frame;
        returns whether the robot was held (a bump is recorded then)."""
        o = np.asarray(odometry, np.float64)
        self._frame += 1
        self.points = [(p, k) for p, k in self.points if self._frame - k < self.frames]
        held = False
        if self._last is not None and commanded_v is not None:
            last, last_time = self._last
            if odometry_held(
                last, o, commanded_v, float(time) - last_time, ratio=self.ratio, min_speed=self.min_speed
            ):
                yaw = float(last[2])
                point = last[:2] + self.distance * np.array([math.cos(yaw), math.sin(yaw)])
                self.points.append((point, self._frame))
                held = True
        self._last = (o.copy(), float(time))
        return held

    def mark(self, free: np.ndarray, resolution: float, odometry: np.ndarray) -> np.ndarray:
        """``free`` with the remembered bumps marked as obstacles (a new array when any)."""
        if not self.points:
            return free
        o = np.asarray(odometry, np.float64)
        pts = np.stack([p for p, _ in self.points])
        rel = pose_between(o, np.concatenate([pts, np.zeros((len(pts), 1))], axis=1))
        ranges = np.hypot(rel[:, 0], rel[:, 1])
        azimuths = np.arctan2(rel[:, 1], rel[:, 0])
        return with_laser_obstacles(free, resolution, ranges, azimuths, inflate=self.radius)


class Arbiter:
    """Runs a mission frame by frame.

    Args:
        mission: the high-level behaviors, in order.
        config: arbitration parameters.
        avoidance: obstacle avoidance parameters (default: ``AvoidanceConfig()``).
        safety: safety thresholds (default: ``SafetyConfig()``).
        limits: velocity limits.
    """

    def __init__(
        self,
        mission: Sequence[TripletBehavior],
        config: ArbiterConfig = ArbiterConfig(),
        *,
        avoidance: AvoidanceConfig | None = None,
        safety: SafetyConfig | None = None,
        limits: RobotLimits = DEFAULT_LIMITS,
    ) -> None:
        self.mission = list(mission)
        self.config = config
        self.limits = limits
        self.avoidance = ObstacleAvoidance(avoidance or AvoidanceConfig(), limits)
        self.safety = SafetySupervisor(safety or SafetyConfig(), limits)
        self.results: list[BehaviorResult] = []
        self.index = 0
        self._places: deque[np.ndarray] = deque(maxlen=config.place_window)
        self._stages: list[Stage] | None = None
        self._stage = 0
        self._frames = 0
        self._verify = 0
        self._start_place: str | None = None
        self._look: list[np.ndarray] = []  # place probabilities seen while looking around
        self._look_turned = 0.0  # radians turned in the look around
        self._look_yaw: float | None = None
        self._fix = np.zeros(3)  # odometry correction: corrected = fix (+) raw
        self._last_corrected: np.ndarray | None = None
        self._memory = FreeSpaceMemory() if config.memory else None
        self.progress = ProgressMonitor(
            config.loop_frames,
            config.loop_turn,
            config.loop_radius,
            config.stuck_frames,
            config.stuck_radius,
        )
        self.bumps = BumpMemory(config.bump_frames) if config.bump_frames > 0 else None
        self._last_command: Command | None = None
        retreat = RetreatConfig(distance=config.retreat_distance)
        self.path = PathHistory(retreat.spacing, retreat.history)
        self.retreat = Retreat(retreat, limits)
        self._recoveries = 0  # retreats of the running behavior
        self._retried: list[str] = []  # why the running behavior's earlier attempts failed
        self.tug = TugOfWar(config.tug_turns) if config.tug_turns > 0 else None
        self._commit: tuple[int, np.ndarray] | None = None  # (frames left, where it began)

    @property
    def finished(self) -> bool:
        """Whether every behavior of the mission has ended."""
        return self.index >= len(self.mission)

    @property
    def place(self) -> str | None:
        """The place recogniser's smoothed answer, or None without place input."""
        return _mean_place(self._places) if self._places else None

    def _report(
        self, percept: Percept, status: Status, message: str, command: Command
    ) -> tuple[Command, Report]:
        name = self.mission[self.index].name if not self.finished else ""
        stage = (
            self._stages[self._stage].name
            if self._stages is not None and self._stage < len(self._stages)
            else ""
        )
        self._last_command = command
        return command, Report(
            percept.time, self.index, name, stage, status, message, self.place, command
        )

    def _end(
        self,
        status: Literal["succeeded", "failed", "rejected"],
        message: str,
        end_place: str | None = None,
    ) -> None:
        b = self.mission[self.index]
        end = self.place if end_place is None else end_place
        self.results.append(
            BehaviorResult(
                b.name, status, message, self._start_place, end, self._frames, tuple(self._retried)
            )
        )
        self._retried.clear()
        self._stages = None
        self._stage = self._frames = self._verify = self._recoveries = 0
        self._drop_manoeuvres()
        self.index = (
            len(self.mission)
            if status != "succeeded" and self.config.abort_on_failure
            else self.index + 1
        )

    def _drop_manoeuvres(self) -> None:
        """Forget the running attempt's look around, avoidance manoeuvre, progress window,
        retreat and tug of war (a behavior that ends, or starts again)."""
        self._end_look()
        self.avoidance.reset()
        self.progress.reset()
        self.retreat.cancel()
        self._untug()

    def _end_look(self) -> None:
        self._look.clear()
        self._look_turned, self._look_yaw = 0.0, None

    def _checked_place(
        self, percept: Percept, places: tuple[str, ...] | None
    ) -> tuple[str | None, Command | None]:
        """The place for a triplet check against ``places`` (steps 2 and 4): the smoothed
        answer, or, once it disagreed, the look around's: ``(place, turn command)`` while
        turning, then ``(mean place over the turn, None)``."""
        place = self.place
        if places is None or not (self._look or place not in places):
            return place, None
        turn = self._look_around(percept)
        if turn is not None:
            return place, turn
        return (_mean_place(self._look) if self._look else place), None

    def _look_around(self, percept: Percept) -> Command | None:
        """Step 2's second look: the turn-in-place command while the robot has not yet turned
        once around (or ``look_frames`` frames), collecting the place probabilities; None
        once it has (or without place input, or with ``look_frames == 0``)."""
        if self.config.look_frames == 0 or percept.place is None:
            return None
        yaw = float(np.asarray(percept.odometry)[2])
        if self._look_yaw is not None:
            self._look_turned += abs(math.remainder(yaw - self._look_yaw, 2 * math.pi))
        self._look_yaw = yaw
        self._look.append(np.asarray(percept.place, np.float64))
        if self._look_turned >= 2 * math.pi or len(self._look) > self.config.look_frames:
            return None
        return saturate(0.0, self.config.look_turn_rate, self.limits)

    def _corrected(self, percept: Percept, spike: bool) -> Percept:
        raw = np.asarray(percept.odometry, np.float64)
        if spike and self._last_corrected is not None:
            # Absorb the jump: the robot is taken not to have moved during the spike.
            self._fix = pose_compose(self._last_corrected, pose_between(raw, np.zeros(3)))
        corrected = pose_compose(self._fix, raw)
        self._last_corrected = corrected
        return dataclasses.replace(percept, odometry=corrected)

    def step(self, percept: Percept, now: float | None = None) -> tuple[Command, Report]:
        """One frame: the command to send and the status report.

        Args:
            percept: this frame's perception.
            now: the loop's clock, seconds (default: the percept's time), for staleness.
        """
        # Step 1: safety.
        reason = self.safety.check(percept, now)
        percept = self._corrected(
            percept, spike=reason is not None and reason.startswith("odometry spike")
        )
        if percept.place is not None:
            self._places.append(np.asarray(percept.place, np.float64))
        if reason is None:
            self.path.update(percept.odometry)
        if self.bumps is not None and reason is None:
            self.bumps.update(
                percept.odometry,
                percept.time,
                None if self._last_command is None else self._last_command.v,
            )
        if self.finished:
            return self._report(percept, "finished", "mission finished", STOP)
        if reason is not None:
            return self._report(percept, "stopped", reason, STOP)
        if self.bumps is not None and percept.free is not None:
            percept = dataclasses.replace(
                percept,
                free=self.bumps.mark(percept.free, percept.resolution, percept.odometry),
            )
        current = self._stages[self._stage] if self._stages is not None and self._stage < len(self._stages) else None
        threading = bool(getattr(current, "narrow", False))
        past_opening = bool(getattr(current, "past_opening", False))
        if (
            self.config.laser_safety
            and percept.free is not None
            and percept.laser is not None
            and percept.laser_azimuth is not None
        ):
            percept = dataclasses.replace(
                percept,
                free=with_laser_obstacles(
                    percept.free,
                    percept.resolution,
                    percept.laser,
                    percept.laser_azimuth,
                    mount_x=percept.laser_mount_x,
                    max_range=percept.laser_max_range,
                    # Threading a doorway, the frame's hits are not grown (no overhang
                    # there): grown, they closed 0.9 m doors to the narrow strip.
                    inflate=self.config.narrow_laser_inflate if threading else _LASER_INFLATE,
                    gaps=None if not self.config.leg_gaps or (threading and not past_opening) else leg_gaps(
                        scan_legs(
                            percept.laser, percept.laser_azimuth,
                            mount_x=percept.laser_mount_x, max_range=percept.laser_max_range,
                        )
                    ),
                    gap_inflate=_LASER_INFLATE,
                ),
            )
        if self._memory is not None and percept.free is not None:
            percept = dataclasses.replace(
                percept,
                free=self._memory.update(percept.free, percept.resolution, percept.odometry),
            )
        behavior = self.mission[self.index]
        # Step 2: activation.
        if self._stages is None:
            self._start_place, turn = self._checked_place(percept, behavior.start)
            if turn is not None:
                message = f"checking the start place ({self.place}): looking around"
                return self._report(percept, "verifying", message, turn)
            if behavior.start is not None and self._start_place not in behavior.start:
                where = self._start_place or "an unknown place (no place recognition)"
                message = f"cannot start {behavior.name!r} in {where}: needs {' or '.join(behavior.start)}"
                self._end("rejected", message)
                return self._report(percept, "rejected", message, STOP)
            self._stages = list(behavior.stages())
            for s in self._stages:
                s.reset()
            self._end_look()
        self._frames += 1
        if self._frames > self.config.max_frames:
            message = f"{behavior.name!r} timed out after {self.config.max_frames} frames"
            self._end("failed", message)
            return self._report(percept, "failed", message, STOP)
        # Step 4 (after the last stage): verify the end place.
        if self._stage >= len(self._stages):
            self._verify += 1
            if self._verify < self.config.verify_frames:
                return self._report(percept, "verifying", "checking the end place", STOP)
            end, turn = self._checked_place(percept, behavior.end)
            if turn is not None:
                message = f"checking the end place ({self.place}): looking around"
                return self._report(percept, "verifying", message, turn)
            if behavior.end is None or end in behavior.end:
                message = f"{behavior.name!r} ended in {end}"
                self._end("succeeded", message, end)
                return self._report(percept, "succeeded", message, STOP)
            message = f"{behavior.name!r} ended in {end or 'an unknown place'}, commanded {' or '.join(behavior.end)}"
            if behavior.start is None or end not in behavior.start or end == "doorway":
                restart = None  # progress the stages cannot take up again: no retry
            else:
                restart = max(
                    (i for i, s in enumerate(self._stages) if getattr(s, "retry_from", True)),
                    default=len(self._stages) - 1,
                )
            return self._failed(percept, message, restart, back_up=False, end_place=end)
        # Step 3: the stage, with obstacle avoidance above it (unless the behavior loops).
        stage = self._stages[self._stage]
        if self.retreat.active:
            back = self.retreat.step(percept.odometry, percept.time)
            if back is not None:
                return self._guarded(percept, "running", f"{stage.name}: backing up", back)
            # Backed up: the stage starts again from there.
            stage.reset()
            self.avoidance.reset()
            self.progress.reset()
        stuck = self.progress.update(percept.odometry)
        on_the_spot = stuck is not None and stuck.startswith("stuck")  # not a loop
        if on_the_spot and getattr(stage, "stuck_is_done", False):
            # A stage that only carries the robot on (out of a doorway, into the place) ends
            # where it got to; the end check decides.
            self.progress.reset()
            self._stage += 1
            if self._stage >= len(self._stages):
                self._places.clear()
            return self._report(percept, "running", f"{stage.name}: {stuck}", STOP)
        if (
            on_the_spot
            and self._recoveries < self.config.recoveries
            and self.retreat.start(self.path.points, percept.odometry)
        ):
            self._recoveries += 1
            self.progress.reset()
            back = self.retreat.step(percept.odometry, percept.time)
            assert back is not None
            return self._guarded(percept, "running", f"{stage.name}: {stuck}; backing up", back)
        if stuck is not None:
            return self._stage_failed(percept, f"{stage.name} failed: {stuck}")
        out = stage.step(percept)
        if out.done:
            if out.failed:
                return self._stage_failed(percept, f"{stage.name} failed: {out.message}")
            self._stage += 1
            if self._stage >= len(self._stages):
                self._places.clear()  # the end check sees only frames from the end position
            return self._report(percept, "running", out.message, STOP)
        if self._commit is not None:
            committed = self._committed(percept)
            if committed is not None:
                return committed
        if out.command.v <= 0.0:
            # A turn in place cannot hit anything (a disc robot): it passes, no manoeuvre.
            if self._tugged("stage", out.command, percept):
                return self._committed(percept) or self._report(percept, "running", out.message, STOP)
            self.avoidance.reset()
            return self._guarded(percept, "running", out.message, out.command)
        desired = out.command.w * self.config.steer_horizon
        avoid = self.avoidance.step(
            percept.free,
            percept.resolution,
            desired=desired,
            narrow=bool(getattr(stage, "narrow", False)),
        )
        if avoid is not None:
            self._tugged("avoidance", avoid, percept)
            obstacle = self.avoidance.obstacle
            what = (
                f"obstacle at {obstacle.distance:.2f} m"
                if obstacle is not None
                else "clearing an obstacle"
            )
            return self._guarded(percept, "avoiding", what, avoid)
        return self._guarded(percept, "running", out.message, out.command)

    def _stage_failed(self, percept: Percept, message: str) -> tuple[Command, Report]:
        """Step 5 for a failed stage: where the place recogniser already reports one of the
        behavior's end places that is neither one of its start places nor the place it
        started in (``goal_check``), the goal is reached whatever the stage says (a behavior tree's fallback whose first
        child is the goal condition): the remaining stages are skipped and the end check
        decides. Otherwise the stage is retried (:meth:`_failed`)."""
        assert self._stages is not None
        b = self.mission[self.index]
        place = self.place
        if (
            self.config.goal_check
            and b.end is not None
            and place in b.end
            and place != self._start_place
            and (b.start is None or place not in b.start)
        ):
            self._stage = len(self._stages)
            self._drop_manoeuvres()
            self._places.clear()  # the end check sees only frames from the end position
            return self._report(
                percept, "running", f"{message}; but {place} is reached: checking it", STOP
            )
        return self._failed(percept, message, self._stage)

    def _failed(
        self,
        percept: Percept,
        message: str,
        restart: int | None,
        *,
        back_up: bool = True,
        end_place: str | None = None,
    ) -> tuple[Command, Report]:
        """A failure of the running behavior: it tries again from stage ``restart`` (after
        backing up, with ``back_up``) while it has retries left (``ArbiterConfig.retries``),
        else (or with ``restart`` None: not to be retried) it ends failed."""
        assert self._stages is not None
        if restart is None or len(self._retried) >= self.config.retries:
            self._end("failed", message, end_place)
            return self._report(percept, "failed", message, STOP)
        self._retried.append(message)
        self._stage = restart
        for s in self._stages[restart:]:
            s.reset()
        self._verify = 0
        self._drop_manoeuvres()
        attempt = f"{message}; trying again ({len(self._retried) + 1} of {self.config.retries + 1})"
        if back_up and self.retreat.start(self.path.points, percept.odometry):
            back = self.retreat.step(percept.odometry, percept.time)
            assert back is not None
            return self._guarded(percept, "retrying", f"{attempt}, backing up", back)
        return self._report(percept, "retrying", attempt, STOP)

    def _untug(self) -> None:
        if self.tug is not None:
            self.tug.reset()
        self._commit = None

    def _tugged(self, who: str, command: Command, percept: Percept) -> bool:
        """Feed the tug-of-war detector; on a tug of war, commit to obstacle avoidance."""
        if self.tug is None or not self.tug.update(who, command, percept.odometry):
            return False
        self.tug.reset()
        self.avoidance.reset()
        self._commit = (self.config.commit_frames, np.asarray(percept.odometry, np.float64)[:2].copy())
        return True

    def _committed(self, percept: Percept) -> tuple[Command, Report] | None:
        """A frame of the committed manoeuvre: obstacle avoidance alone, towards the nearest
        clear heading on its latched side and on along it; None once it is over (the stage,
        which kept running unheard, steers again from where the robot got to)."""
        assert self._commit is not None and percept.free is not None
        left, start = self._commit
        moved = math.hypot(*(np.asarray(percept.odometry, np.float64)[:2] - start))
        if left <= 0 or moved >= self.config.commit_distance:
            self._commit = None
            self.avoidance.reset()
            return None
        self._commit = (left - 1, start)
        avoid = self.avoidance.step(percept.free, percept.resolution, desired=0.0)
        if avoid is None:  # clear straight on
            avoid = saturate(self.avoidance.config.v_a, 0.0, self.limits)
        message = "stage and obstacle avoidance turned against each other: avoiding alone"
        return self._guarded(percept, "avoiding", message, avoid)

    def _guarded(
        self, percept: Percept, status: Status, message: str, command: Command
    ) -> tuple[Command, Report]:
        """Step 3's last check: the footprint guard on the command (module docstring)."""
        margin = self.config.footprint_margin
        # Only forward commands are guarded (guard_command): the obstacle points are not
        # gathered for the others, on this per-frame path.
        if margin is not None and percept.free is not None and command.v > 0.0:
            points = grid_obstacles(
                percept.free, percept.resolution, self.avoidance.config.free_threshold
            )
            if percept.sonar is not None:
                echoes = sonar_echoes(percept.sonar, max_range=percept.sonar_max_range)
                points = np.concatenate([points, echoes])
            command, why = guard_command(
                points,
                command,
                horizon=self.config.footprint_horizon,
                radius=self.config.radius,
                margin=margin,
                turn_rate=self.config.look_turn_rate,
                # inside the footprint by more than half a cell: noise, or a remembered bump
                ignore_within=self.config.radius - percept.resolution / 2.0,
            )
            if why is not None:
                status, message = "avoiding", why
        return self._report(percept, status, message, command)
