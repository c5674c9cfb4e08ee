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
   averaged over the last ``place_window`` frames) must report one of its start places,
   else the behavior is *rejected* (reported, and the mission moves on);
3. **stages**: the active stage runs every frame; **obstacle avoidance**
   (:class:`omnideep.navigation.avoidance.ObstacleAvoidance`) overrides its command while the
   path along the heading the stage steers to (its turn rate times ``steer_horizon``) is
   blocked and the stage asks to move forward (a turn in place
   cannot hit anything with the robot's disc footprint, so it passes and ends a manoeuvre);
4. **end check**: after the last stage the robot stands still for ``verify_frames`` frames
   and the place recogniser's answer is compared with the commanded end places: the
   behavior *succeeded* or *failed* (also on a stage failure or after ``max_frames``).

Each frame returns the command and a :class:`Report`; finished behaviors are listed in
:attr:`Arbiter.results`.
"""

from __future__ import annotations

import dataclasses
from collections import deque
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from omnideep.classes import PLACE
from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.avoidance import AvoidanceConfig, ObstacleAvoidance, with_laser_obstacles
from omnideep.navigation.behavior import Stage
from omnideep.navigation.command import DEFAULT_LIMITS, STOP, Command, RobotLimits
from omnideep.navigation.perception import FreeSpaceMemory, Percept
from omnideep.navigation.safety import SafetyConfig, SafetySupervisor
from omnideep.sim.robot import pose_between, pose_compose

__all__ = ["ArbiterConfig", "TripletBehavior", "Report", "BehaviorResult", "Arbiter"]

Status = Literal[
    "running", "avoiding", "stopped", "verifying", "rejected", "succeeded", "failed", "finished"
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
    """

    place_window: int = 5
    verify_frames: int = 3
    max_frames: int = 1500
    abort_on_failure: bool = False
    memory: bool = True
    steer_horizon: float = 1.0
    laser_safety: bool = True

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "place_window": self.place_window >= 1,
                "verify_frames": self.verify_frames >= 1,
                "max_frames": self.max_frames >= 1,
                "steer_horizon": self.steer_horizon > 0,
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
    """

    name: str
    status: Literal["succeeded", "failed", "rejected"]
    message: str
    start_place: str | None
    end_place: str | None
    frames: int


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
        self._fix = np.zeros(3)  # odometry correction: corrected = fix (+) raw
        self._last_corrected: np.ndarray | None = None
        self._memory = FreeSpaceMemory() if config.memory else None

    @property
    def finished(self) -> bool:
        """Whether every behavior of the mission has ended."""
        return self.index >= len(self.mission)

    @property
    def place(self) -> str | None:
        """The place recogniser's smoothed answer, or None without place input."""
        if not self._places:
            return None
        return PLACE[int(np.argmax(np.mean(self._places, axis=0)))]

    def _report(
        self, percept: Percept, status: Status, message: str, command: Command
    ) -> tuple[Command, Report]:
        name = self.mission[self.index].name if not self.finished else ""
        stage = (
            self._stages[self._stage].name
            if self._stages is not None and self._stage < len(self._stages)
            else ""
        )
        return command, Report(
            percept.time, self.index, name, stage, status, message, self.place, command
        )

    def _end(self, status: Literal["succeeded", "failed", "rejected"], message: str) -> None:
        b = self.mission[self.index]
        self.results.append(
            BehaviorResult(b.name, status, message, self._start_place, self.place, self._frames)
        )
        self._stages = None
        self._stage = self._frames = self._verify = 0
        self.avoidance.reset()
        self.index = (
            len(self.mission)
            if status != "succeeded" and self.config.abort_on_failure
            else self.index + 1
        )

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
        if self.finished:
            return self._report(percept, "finished", "mission finished", STOP)
        if reason is not None:
            return self._report(percept, "stopped", reason, STOP)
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
            self._start_place = self.place
            if behavior.start is not None and self._start_place not in behavior.start:
                where = self._start_place or "an unknown place (no place recognition)"
                message = f"cannot start {behavior.name!r} in {where}: needs {' or '.join(behavior.start)}"
                self._end("rejected", message)
                return self._report(percept, "rejected", message, STOP)
            self._stages = list(behavior.stages())
            for s in self._stages:
                s.reset()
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
            end = self.place
            if behavior.end is None or end in behavior.end:
                message = f"{behavior.name!r} ended in {end}"
                self._end("succeeded", message)
                return self._report(percept, "succeeded", message, STOP)
            message = f"{behavior.name!r} ended in {end or 'an unknown place'}, commanded {' or '.join(behavior.end)}"
            self._end("failed", message)
            return self._report(percept, "failed", message, STOP)
        # Step 3: the stage, with obstacle avoidance above it.
        stage = self._stages[self._stage]
        out = stage.step(percept)
        if out.done:
            if out.failed:
                message = f"{stage.name} failed: {out.message}"
                self._end("failed", message)
                return self._report(percept, "failed", message, STOP)
            self._stage += 1
            if self._stage >= len(self._stages):
                self._places.clear()  # the end check sees only frames from the end position
            return self._report(percept, "running", out.message, STOP)
        if out.command.v <= 0.0:
            # A turn in place cannot hit anything (a disc robot): it passes, no manoeuvre.
            self.avoidance.reset()
            return self._report(percept, "running", out.message, out.command)
        desired = out.command.w * self.config.steer_horizon
        avoid = self.avoidance.step(
            percept.free,
            percept.resolution,
            desired=desired,
            narrow=bool(getattr(stage, "narrow", False)),
        )
        if avoid is not None:
            obstacle = self.avoidance.obstacle
            what = (
                f"obstacle at {obstacle.distance:.2f} m"
                if obstacle is not None
                else "clearing an obstacle"
            )
            return self._report(percept, "avoiding", what, avoid)
        return self._report(percept, "running", out.message, out.command)
