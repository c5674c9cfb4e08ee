"""Door passing (thesis 7.6.4): localise the door with the EKF, line up in front of it, then
traverse it by visual servoing on the two posts.

Visual servoing keeps the posts equiangular: with the left post at bearing ``beta1`` and the
right one at ``beta2`` (radians, left positive), the robot is centred on the opening when
``beta1 = -beta2``, i.e. when the bisector ``e = (beta1 + beta2) / 2`` is zero::

    v = v0 max(1 - |e| / e_max, 0),   w = K_s e              (servo_control)

The traversal runs in phases (:class:`DoorTraversal`):

1. **localise**: servo towards the door at the creep speed until the EKF
   (:class:`omnideep.navigation.door_ekf.DoorEKF`) has triangulated the posts; a door
   approached head-on gives little parallax, so once it subtends ``servo_aperture`` the
   traversal servos through it without the EKF;
2. **approach**: goal-point homing (:mod:`omnideep.navigation.homing`) to the point on the
   door's normal ``align_distance`` in front of it (or as far as the robot already is, if
   nearer), facing the door (skipped when already
   within ``lateral_tolerance`` of the normal and heading through the opening);
   The robot turns in place to face the opening once it is on the normal (**rotate**).
3. **servo**: visual servoing through the opening; the EKF is no longer used at short range;
4. **exit**: once the posts pass beside the robot (the door's aperture exceeds
   ``exit_aperture``), drop out of view, or the door EKF predicted by odometry puts the
   robot ``exit_past`` beyond the door line, straight on for ``exit_distance`` by odometry.

A door seen closed (:data:`omnideep.classes.DOOR_STATE` ``closed``) or lost for
``lost_frames`` frames before the exit ends the traversal with a failure.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omnideep.classes import DOOR_STATE
from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.behavior import StageOutput
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, saturate
from omnideep.navigation.door_ekf import DoorEKF, DoorEKFConfig
from omnideep.navigation.homing import HomingConfig, homing_control
from omnideep.navigation.perception import DoorSighting, Percept, door_sightings
from omnideep.sim.robot import pose_compose, wrap_angle

__all__ = ["DoorPassingConfig", "servo_control", "select_door", "DoorTraversal"]

_CLOSED = DOOR_STATE.index("closed")


@dataclass(frozen=True)
class DoorPassingConfig:
    """Parameters of door passing.

    Attributes:
        v0: forward speed while servoing through the door, m/s.
        creep_speed: forward speed while the EKF localises the door, m/s.
        k_servo: servo gain ``K_s``, 1/s.
        align_distance: the approach goal's distance in front of the door, metres.
        lateral_tolerance: skip the approach within this offset from the normal, metres.
        heading_tolerance: ...and this heading error from the normal, radians.
        servo_aperture: a door subtending more than this is servoed through even before the
            EKF has localised it, radians.
        exit_aperture: the door subtending more than this means the robot is in it, radians.
        exit_distance: distance driven straight on after the posts pass, metres.
        exit_past: the traversal is also through once the door EKF (predicted by odometry
            while servoing) puts the robot this far beyond the door line, metres (the
            perception may keep reporting a door ahead from inside the doorway).
        lost_frames: frames without the door (before the exit) that end in failure.
        match_gate: a sighting must lie this close to the door's expected bearing, radians.
        threshold: door-probability threshold of a sighting.
        ekf: the door EKF's noise and gating.
        homing: gains of the approach.
    """

    v0: float = 0.25
    creep_speed: float = 0.15
    k_servo: float = 1.2
    align_distance: float = 1.0
    lateral_tolerance: float = 0.2
    heading_tolerance: float = math.radians(12.0)
    servo_aperture: float = math.radians(50.0)
    exit_aperture: float = math.radians(150.0)
    exit_distance: float = 1.0
    exit_past: float = 0.3
    lost_frames: int = 5
    match_gate: float = math.radians(35.0)
    threshold: float = 0.5
    ekf: DoorEKFConfig = field(default_factory=DoorEKFConfig)
    homing: HomingConfig = field(
        default_factory=lambda: HomingConfig(position_tolerance=0.06, use_heading=False)
    )

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "v0": self.v0 > 0,
                "creep_speed": self.creep_speed > 0,
                "k_servo": self.k_servo > 0,
                "align_distance": self.align_distance > 0,
                "lateral_tolerance": self.lateral_tolerance > 0,
                "heading_tolerance": self.heading_tolerance > 0,
                "servo_aperture": 0 < self.servo_aperture < self.exit_aperture,
                "exit_aperture": 0 < self.exit_aperture < 2 * math.pi,
                "exit_distance": self.exit_distance >= 0,
                "exit_past": self.exit_past > 0,
                "lost_frames": self.lost_frames >= 1,
                "match_gate": self.match_gate > 0,
                "threshold": 0 < self.threshold < 1,
            },
        )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "door_passing"
    ) -> DoorPassingConfig:
        return config_from_dict(cls, data, source=source)


def servo_control(
    left: float,
    right: float,
    v0: float,
    k_servo: float,
    limits: RobotLimits = DEFAULT_LIMITS,
    max_error: float = math.radians(30.0),
) -> Command:
    """Visual servoing that keeps the two door posts equiangular.

    Args:
        left, right: bearings of the left and right posts, radians.
        v0: forward speed when centred, m/s (scaled by ``1 - |e| / max_error``, so the robot
            turns in place towards a door more than ``max_error`` off its heading).
        k_servo: gain on the bisector's bearing, 1/s.
        limits: velocity limits.
        max_error: bisector error at which the forward speed reaches 0, radians.
    """
    e = float(wrap_angle(right + float(wrap_angle(left - right)) / 2.0))
    return saturate(v0 * max(1.0 - abs(e) / max_error, 0.0), k_servo * e, limits)


def select_door(
    sightings: list[DoorSighting], expected: float | None, gate: float
) -> DoorSighting | None:
    """The sighting nearest the expected bearing (within ``gate`` radians); when nothing is
    expected, the not-closed one with the largest ``probability x aperture`` (the most
    probable, nearest door: a door just traversed, behind the robot, wins over one across
    the room)."""
    if not sightings:
        return None
    if expected is None:
        candidates = [s for s in sightings if s.state != _CLOSED] or sightings
        return max(candidates, key=lambda s: s.probability * s.aperture)
    best = min(sightings, key=lambda s: abs(float(wrap_angle(s.centre - expected))))
    return best if abs(float(wrap_angle(best.centre - expected))) <= gate else None


class DoorTraversal:
    """Door passing as a stage: localise, approach, servo, exit.

    Args:
        bearing: expected bearing of the door's centre at the start, radians (robot frame),
            or None for the most probable, nearest open door in view (:func:`select_door`).
        config: parameters.
        limits: velocity limits.
    """

    name = "door traversing"

    @property
    def narrow(self) -> bool:
        """Whether the robot is threading the opening (obstacle avoidance checks the narrow
        strip then, :class:`omnideep.navigation.avoidance.AvoidanceConfig`)."""
        return self.phase in ("servo", "exit")

    def __init__(
        self,
        bearing: float | None = None,
        config: DoorPassingConfig = DoorPassingConfig(),
        limits: RobotLimits = DEFAULT_LIMITS,
    ) -> None:
        self.initial_bearing = bearing
        self.config = config
        self.limits = limits
        self.reset()

    def reset(self) -> None:
        self.ekf = DoorEKF(self.config.ekf)
        self.phase = "localise"
        self.expected: float | None = self.initial_bearing
        self._last_odom: np.ndarray | None = None
        self._lost = 0
        self._exit_from: np.ndarray | None = None
        self._goal_x: float | None = None
        self._servo_from: np.ndarray | None = None
        self._servo_range: float | None = None

    def _track(self, percept: Percept) -> DoorSighting | None:
        # Step: the expected bearing follows the robot's rotation since the last frame.
        o = np.asarray(percept.odometry, np.float64)
        if self.expected is not None and self._last_odom is not None:
            self.expected = float(wrap_angle(self.expected - (o[2] - self._last_odom[2])))
        self._last_odom = o
        if percept.door_prob is None:
            return None
        sightings = door_sightings(
            percept.door_prob,
            percept.door_azimuth,
            threshold=self.config.threshold,
            state=percept.door_state,
        )
        s = select_door(sightings, self.expected, self.config.match_gate)
        if s is not None:
            self.expected = s.centre
        return s

    def step(self, percept: Percept) -> StageOutput:
        """The command for this frame."""
        c = self.config
        o = np.asarray(percept.odometry, np.float64)
        s = self._track(percept)
        if self.phase == "exit":
            assert self._exit_from is not None
            if math.hypot(*(o[:2] - self._exit_from[:2])) >= c.exit_distance:
                return StageOutput(Command(0.0, 0.0), done=True, message="through the door")
            return StageOutput(saturate(c.v0, 0.0, self.limits), message="leaving the doorway")
        if s is not None and s.state == _CLOSED:
            return StageOutput(
                Command(0.0, 0.0), done=True, failed=True, message="the door is closed"
            )
        if s is None:
            self._lost += 1
            if self.phase == "servo" and self._past_door(o):
                self._enter_exit(o)
                return StageOutput(saturate(c.v0, 0.0, self.limits), message="past the door line")
            if self.phase == "servo":
                if self._lost >= 2:
                    self._enter_exit(o)
                return StageOutput(
                    saturate(c.v0, 0.0, self.limits), message="posts out of view: straight on"
                )
            if self._lost >= c.lost_frames:
                return StageOutput(
                    Command(0.0, 0.0), done=True, failed=True, message="lost the door"
                )
            self.ekf.update(o, None)
            return StageOutput(Command(0.0, 0.0), message="looking for the door")
        self._lost = 0
        state = self.ekf.update(o, (s.left, s.right)) if self.phase != "servo" else None
        if self.phase == "servo" and self._past_door(o):
            self._enter_exit(o)
            return StageOutput(saturate(c.v0, 0.0, self.limits), message="past the door line")
        if self.phase == "servo" and s.aperture >= c.exit_aperture:
            self._enter_exit(o)
            return StageOutput(saturate(c.v0, 0.0, self.limits), message="in the doorway")
        if self.phase == "localise":
            if state is None:
                if s.aperture >= c.servo_aperture and abs(s.centre) < math.radians(30.0):
                    self.phase = "servo"
                    # No EKF: the door's distance from its aperture and the width prior.
                    half = max(s.aperture / 2.0, 1e-3)
                    self._servo_from = o.copy()
                    self._servo_range = c.ekf.width_prior / 2.0 / math.tan(half)
                    return StageOutput(
                        servo_control(s.left, s.right, c.v0, c.k_servo, self.limits),
                        message="traversing the door",
                    )
                return StageOutput(
                    servo_control(s.left, s.right, c.creep_speed, c.k_servo, self.limits),
                    message="localising the door",
                )
            aligned = (
                abs(state[1]) < c.lateral_tolerance
                and abs(float(wrap_angle(state[2]))) < c.heading_tolerance
            )
            self.phase = "servo" if aligned else "approach"
        if self.phase == "approach":
            assert state is not None
            if abs(state[1]) >= c.lateral_tolerance:
                if self._goal_x is None:
                    # Not farther back than the robot already is (a narrow corridor's far wall).
                    self._goal_x = max(-c.align_distance, min(float(state[0]), -0.4))
                goal = pose_compose(self.ekf.door_in_odom(o), np.array([self._goal_x, 0.0, 0.0]))
                command, reached = homing_control(o, goal, c.homing, self.limits)
                if not reached:
                    return StageOutput(command, message="approaching the door")
            self.phase = "rotate"  # on the normal: turn to face the opening
        if self.phase == "rotate":
            heading = float(wrap_angle(-state[2])) if state is not None else 0.0
            if abs(heading) >= c.heading_tolerance:
                return StageOutput(
                    saturate(0.0, c.homing.k_gamma * heading, self.limits),
                    message="turning to the door",
                )
            self.phase = "servo"
        return StageOutput(
            servo_control(s.left, s.right, c.v0, c.k_servo, self.limits),
            message="traversing the door",
        )

    def _past_door(self, odometry: np.ndarray) -> bool:
        """Whether the door EKF, predicted by odometry alone while servoing (the posts are
        too near to triangulate), puts the robot ``exit_past`` beyond the door line; without
        an EKF (a door servoed through head-on), whether the robot has driven the door's
        range at the start of servoing (``width_prior / 2 / tan(aperture / 2)``) plus
        ``exit_past``."""
        if not self.ekf.initialized:
            if self._servo_from is None or self._servo_range is None:
                return False
            travelled = math.hypot(*(np.asarray(odometry)[:2] - self._servo_from[:2]))
            return travelled >= self._servo_range + self.config.exit_past
        pose = self.ekf.update(odometry, None)
        return pose is not None and float(pose[0]) >= self.config.exit_past

    def _enter_exit(self, odometry: np.ndarray) -> None:
        if self.phase != "exit":
            self.phase = "exit"
            self._exit_from = odometry.copy()
