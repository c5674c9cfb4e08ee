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
   robot ``exit_past`` beyond the door line, on along the way through (heading hold on
   odometry) until ``exit_distance`` is driven along it, or (``exit_beyond``) until the
   robot is that far beyond the door line.

A door seen closed (:data:`omnideep.classes.DOOR_STATE` ``closed``) or lost for
``lost_frames`` frames before the exit ends the traversal with a failure. Once the EKF
has localised the door, a door not seen (the model's door columns drop out at close range)
is **held**: the EKF runs its prediction step alone (odometry) and its predicted post
bearings stand in for the sighting for up to ``hold_frames`` frames; while it is
localised, the sighting followed is the one nearest the EKF's predicted centre.

**The way back** (:class:`DoorMemory`): every traversal records the door it went through
(the door frame in the odom frame, from the EKF, else from the robot's pose where it
crossed the door line); a traversal with ``back=True`` ("get out of the room") starts its
EKF from that door, turned round (:meth:`DoorEKF.start_from`), instead of taking the most
probable door in view: from inside a room with several doors, the most probable door is
often an interior one, into another room. That EKF then runs on odometry alone, uncorrected
by the posts seen from inside the room: corrected by their sightings there, its door moved
0.6-0.8 m along the normal, past the real door line, in four of the tuning buildings
20096-20191 (20097, 20100, 20146, 20166), and the exit, ``exit_beyond`` past that line,
ended across the corridor in the doorway opposite. The
remembered door is the one the EKF triangulated on the way in (0.08 m from the true door in
20100), and the odometry drifts a few centimetres in the few metres between.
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

__all__ = [
    "DoorPassingConfig",
    "DoorMemory",
    "servo_control",
    "normal_pursuit",
    "select_door",
    "DoorTraversal",
]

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
        exit_beyond: if given, the exit also ends once the robot is this far beyond the
            door line (the door as recorded when the exit began), metres.
        exit_clear: in the exit, once the robot's centre is this far beyond the recorded door
            line it is clear of the opening (``past_opening``: the 0.26 m footprint clears a
            0.15 m wall 0.34 m from its centre line), metres.
        exit_past: the traversal is also through once the door EKF (predicted by odometry
            while servoing) puts the robot this far beyond the door line, metres (the
            perception may keep reporting a door ahead from inside the doorway).
        lost_frames: frames without the door (before the exit) that end in failure.
        closed_frames: consecutive frames the tracked door must be seen closed before the
            traversal fails ("the door is closed"); one frame's closed answer of a door-state
            head is not enough (tuning building 20030 lost its mission to one such frame).
        approach_frames: the approach gives up homing to the door's normal after this many
            frames and turns to the opening (a goal behind furniture: obstacle avoidance and
            homing took turns for the rest of the mission).
        exit_heading: while servoing, the robot must head within this angle of the way
            through the door (:meth:`DoorTraversal._facing`), else it turns back to it first
            (the exit conditions count only then), radians.
        back_lateral: going back through a remembered door, the approach is skipped within
            this offset from the door's normal, metres.
        normal_range: while servoing a door the EKF has localised, within this distance
            before the door line the robot steers along the door's normal by the EKF
            (:func:`normal_pursuit`) instead of the posts' bisector, metres: there the posts
            stand beside the robot, their bisector is ill-conditioned, and bisector and
            :meth:`DoorTraversal._facing` turned the robot back and forth on the spot.
        hold_frames: once the EKF has localised the door, frames without the door that its
            prediction stands in for (before the servo phase) until the traversal fails.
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
    exit_beyond: float | None = None
    exit_clear: float = 0.45
    exit_past: float = 0.3
    lost_frames: int = 5
    closed_frames: int = 3
    hold_frames: int = 75
    approach_frames: int = 60
    back_lateral: float = 0.5
    normal_range: float = 0.6
    exit_heading: float = math.radians(60.0)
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
                "exit_beyond": self.exit_beyond is None or self.exit_beyond > 0,
                "exit_past": self.exit_past > 0,
                "exit_clear": self.exit_clear > 0,
                "lost_frames": self.lost_frames >= 1,
                "closed_frames": self.closed_frames >= 1,
                "hold_frames": self.hold_frames >= 1,
                "approach_frames": self.approach_frames >= 1,
                "back_lateral": self.back_lateral >= 0,
                "normal_range": self.normal_range >= 0,
                "exit_heading": 0 < self.exit_heading <= math.pi,
                "match_gate": self.match_gate > 0,
                "threshold": 0 < self.threshold < 1,
            },
        )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "door_passing"
    ) -> DoorPassingConfig:
        return config_from_dict(cls, data, source=source)


class DoorMemory:
    """The last door the robot went through, kept across the behaviors of a mission.

    Attributes:
        door: ``(3,)`` the door frame's pose in the odom frame (origin at the opening's
            centre, ``x`` along the normal in the direction the robot crossed), or None.
        width: the door's width, metres, or None.
    """

    def __init__(self) -> None:
        self.door: np.ndarray | None = None
        self.width: float | None = None

    def clear(self) -> None:
        self.door = self.width = None

    def record(self, door_in_odom: np.ndarray, width: float) -> None:
        """Remember a door just traversed.

        Args:
            door_in_odom: ``(3,)`` door frame in the odom frame, ``x`` the direction crossed.
            width: metres.
        """
        d = np.asarray(door_in_odom, np.float64)
        if d.shape != (3,) or not np.all(np.isfinite(d)):
            raise ValueError(f"DoorMemory.record: door_in_odom must be a finite (3,) pose, got {d}")
        if not width > 0:
            raise ValueError(f"DoorMemory.record: width must be > 0 m, got {width}")
        self.door, self.width = d.copy(), float(width)

    def way_back(self) -> np.ndarray | None:
        """The remembered door frame turned round (``x`` pointing back the way the robot
        came), or None."""
        if self.door is None:
            return None
        return pose_compose(self.door, np.array([0.0, 0.0, math.pi]))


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


def normal_pursuit(
    pose: np.ndarray,
    v0: float,
    k_servo: float,
    limits: RobotLimits = DEFAULT_LIMITS,
    lookahead: float = 0.8,
    max_error: float = math.radians(30.0),
) -> Command:
    """Steering through a door known only by the EKF (its posts not seen): towards the point
    on the door's normal ``lookahead`` metres beyond the robot's own ``x``, with the servo's
    gain and speed law. Near the door line the posts' bisector (:func:`servo_control`) is
    ill-conditioned (the posts stand beside the robot); the normal is not.

    Args:
        pose: ``(3,)`` the robot's pose in the door frame (:class:`DoorEKF` state).
        v0: forward speed when on course, m/s.
        k_servo: gain on the bearing of the look-ahead point, 1/s.
        limits: velocity limits.
        lookahead: metres along the normal.
        max_error: bearing error at which the forward speed reaches 0, radians.
    """
    x, y, theta = (float(a) for a in np.asarray(pose, np.float64)[:3])
    e = float(wrap_angle(math.atan2(-y, lookahead) - theta))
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
        memory: where the door traversed is recorded (and, with ``back``, read from).
        back: go back through the door ``memory`` holds (when it holds one).
    """

    name = "door traversing"

    @property
    def stuck_is_done(self) -> bool:
        """Whether the arbiter may end this stage where a stuck robot got to: in the exit
        phase only (the robot is through the door)."""
        return self.phase == "exit"

    @property
    def narrow(self) -> bool:
        """Whether the robot is threading the opening (obstacle avoidance checks the narrow
        strip then, :class:`omnideep.navigation.avoidance.AvoidanceConfig`)."""
        return self.phase in ("servo", "exit")

    @property
    def past_opening(self) -> bool:
        """Whether the exit has carried the robot ``exit_clear`` beyond the door line (as of
        the last frame): the arbiter then marks the gaps between furniture legs again
        (:class:`omnideep.navigation.arbitration.ArbiterConfig` ``leg_gaps``)."""
        return self.phase == "exit" and self._past_opening

    def __init__(
        self,
        bearing: float | None = None,
        config: DoorPassingConfig = DoorPassingConfig(),
        limits: RobotLimits = DEFAULT_LIMITS,
        *,
        memory: DoorMemory | None = None,
        back: bool = False,
    ) -> None:
        self.initial_bearing = bearing
        self.config = config
        self.limits = limits
        self.memory = memory
        self.back = back
        self.reset()

    def reset(self) -> None:
        self.ekf = DoorEKF(self.config.ekf)
        self.phase = "localise"
        self.expected: float | None = self.initial_bearing
        self._last_odom: np.ndarray | None = None
        self._lost = 0
        self._closed = 0
        self._exit_from: np.ndarray | None = None
        self._goal_x: float | None = None
        self._servo_from: np.ndarray | None = None
        self._servo_range: float | None = None
        self._started = False
        self._from_memory = False
        self._approach_frames = 0
        self._door_heading: float | None = None
        self._exit_yaw: float | None = None
        self._exit_door: np.ndarray | None = None  # (x, y, yaw) odom: yaw points the way through
        self._past_opening = False  # in the exit: exit_clear beyond the door line
        self.held = False

    def _start(self, odometry: np.ndarray) -> None:
        """First frame: start the EKF from the remembered door when going back through it."""
        self._started = True
        if self.back and self.memory is not None and self.memory.door is not None:
            way_back = self.memory.way_back()
            assert way_back is not None and self.memory.width is not None
            self.ekf.start_from(odometry, way_back, self.memory.width)
            self._from_memory = True

    def _track(self, percept: Percept) -> DoorSighting | None:
        # Step: the expected bearing follows the robot's rotation since the last frame.
        o = np.asarray(percept.odometry, np.float64)
        if self.expected is not None and self._last_odom is not None:
            self.expected = float(wrap_angle(self.expected - (o[2] - self._last_odom[2])))
        self._last_odom = o
        if self.ekf.initialized and self.phase != "servo":
            # Step: a localised door is expected where the EKF predicts it.
            posts = self.ekf.predicted_bearings(o)
            if posts is not None:
                self.expected = DoorSighting(posts[0], posts[1], 1.0).centre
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
        if not self._started:
            self._start(o)
        s = self._track(percept)
        if self.phase == "exit":
            self._past_opening = self._beyond(o) >= c.exit_clear
            # Step: on along the way through (heading hold): obstacle avoidance may turn the
            # robot while it leaves the doorway, and "straight on" then went back.
            assert self._exit_from is not None and self._exit_yaw is not None
            along = np.array([math.cos(self._exit_yaw), math.sin(self._exit_yaw)])
            if float(np.dot(o[:2] - self._exit_from[:2], along)) >= c.exit_distance:
                return StageOutput(Command(0.0, 0.0), done=True, message="through the door")
            if c.exit_beyond is not None and self._beyond(o) >= c.exit_beyond:
                return StageOutput(
                    Command(0.0, 0.0),
                    done=True,
                    message=f"through the door, {c.exit_beyond:g} m beyond it",
                )
            error = float(wrap_angle(self._exit_yaw - o[2]))
            if abs(error) > c.exit_heading:
                return StageOutput(
                    saturate(0.0, c.homing.k_gamma * error, self.limits),
                    message="turning back to the way out of the doorway",
                )
            return StageOutput(
                saturate(c.v0, c.homing.k_gamma * error, self.limits),
                message="leaving the doorway",
            )
        self._closed = self._closed + 1 if s is not None and s.state == _CLOSED else 0
        if self._closed >= c.closed_frames:
            return StageOutput(
                Command(0.0, 0.0), done=True, failed=True, message="the door is closed"
            )
        if self._closed:
            return StageOutput(Command(0.0, 0.0), message="the door looks closed: waiting")
        if self.phase == "servo" and not self._facing(o):
            # Turned away from the door (obstacle avoidance in the doorway): not through it
            # whatever the posts do; turn back towards it.
            self._lost = self._lost + 1 if s is None else 0
            if self._lost >= c.hold_frames:
                return StageOutput(
                    Command(0.0, 0.0), done=True, failed=True, message="lost the door"
                )
            return StageOutput(
                saturate(0.0, c.homing.k_gamma * self._door_direction(o), self.limits),
                message="turning back to the door",
            )
        if s is None:
            self._lost += 1
            if self.phase == "servo" and self._past_door(o):
                self._enter_exit(o, c.exit_past)
                return StageOutput(saturate(c.v0, 0.0, self.limits), message="past the door line")
            if self.phase == "servo" and not self.ekf.initialized:
                if self._lost >= 2:
                    self._enter_exit(o)
                return StageOutput(
                    saturate(c.v0, 0.0, self.limits), message="posts out of view: straight on"
                )
            held = self.ekf.initialized and self._lost < c.hold_frames
            if not held and self._lost >= (
                c.hold_frames if self.ekf.initialized else c.lost_frames
            ):
                return StageOutput(
                    Command(0.0, 0.0), done=True, failed=True, message="lost the door"
                )
            state = self.ekf.update(o, None)  # prediction only (odometry)
            if not held or state is None:
                return StageOutput(Command(0.0, 0.0), message="looking for the door")
            self.held = True
            predicted = self.ekf.predicted_bearings(o)
            assert predicted is not None
            posts = predicted
        else:
            self._lost = 0
            self.held = False
            self._door_heading = float(wrap_angle(o[2] + s.centre))
            # A remembered door is not corrected by the posts seen from inside the room
            # (module docstring, "the way back").
            seen = None if self._from_memory else (s.left, s.right)
            state = self.ekf.update(o, seen) if self.phase != "servo" else None
            posts = (s.left, s.right)
        if self.phase == "servo" and self._past_door(o):
            self._enter_exit(o, c.exit_past)
            return StageOutput(saturate(c.v0, 0.0, self.limits), message="past the door line")
        if self.phase == "servo" and s is not None and s.aperture >= c.exit_aperture:
            self._enter_exit(o)
            return StageOutput(saturate(c.v0, 0.0, self.limits), message="in the doorway")
        if self.phase == "localise":
            if state is None:
                assert s is not None  # a door is held only once localised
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
            # Back through the door just come in by, the robot stands inside the room close
            # to the door, near its normal: within ``back_lateral`` of it, it turns to the
            # opening and servos (an approach goal there is often behind furniture the
            # avoidance keeps it from).
            near = self._from_memory and abs(state[1]) < c.back_lateral
            self.phase = "servo" if aligned else ("rotate" if near else "approach")
        if self.phase == "approach":
            assert state is not None
            self._approach_frames += 1
            if abs(state[1]) >= c.lateral_tolerance and self._approach_frames <= c.approach_frames:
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
            if self._from_memory:
                heading = DoorSighting(posts[0], posts[1], 1.0).centre  # face the opening
            if abs(heading) >= c.heading_tolerance:
                return StageOutput(
                    saturate(0.0, c.homing.k_gamma * heading, self.limits),
                    message="turning to the door",
                )
            self.phase = "servo"
        if self.held and state is not None:
            return StageOutput(
                normal_pursuit(state, c.v0, c.k_servo, self.limits),
                message="traversing the door (held by the EKF)",
            )
        near = self.ekf.predicted_pose(o) if self.phase == "servo" else None
        if near is not None and float(near[0]) >= -c.normal_range:
            return StageOutput(
                normal_pursuit(near, c.v0, c.k_servo, self.limits),
                message="traversing the door (along its normal)",
            )
        return StageOutput(
            servo_control(posts[0], posts[1], c.v0, c.k_servo, self.limits),
            message="traversing the door",
        )

    def _door_direction(self, odometry: np.ndarray) -> float:
        """The turn to face through the door, radians (robot frame): to the door's normal
        by the EKF (predicted by odometry) once localised, else to where the robot last saw
        the door's centre (odom frame); 0 when neither is known."""
        pose = self.ekf.predicted_pose(odometry) if self.ekf.initialized else None
        if pose is not None:
            return float(wrap_angle(-pose[2]))
        if self._door_heading is None:
            return 0.0
        return float(wrap_angle(self._door_heading - float(np.asarray(odometry)[2])))

    def _facing(self, odometry: np.ndarray) -> bool:
        """Whether the robot faces through the door, within ``exit_heading``
        (:meth:`_door_direction`). While servoing, the posts dropping out of view or passing
        beside the robot, or the distance driven, mean the robot is through only then:
        obstacle avoidance can turn the robot round in the doorway, and "straight on" then
        led back into the corridor (or the room)."""
        return abs(self._door_direction(odometry)) <= self.config.exit_heading

    def _past_door(self, odometry: np.ndarray) -> bool:
        """Whether the door EKF, predicted by odometry alone while servoing (the posts are
        too near to triangulate), puts the robot ``exit_past`` beyond the door line; without
        an EKF (a door servoed through head-on), whether the robot has driven the door's
        range at the start of servoing (``width_prior / 2 / tan(aperture / 2)``) plus
        ``exit_past``."""
        if not self.ekf.initialized:
            if self._servo_from is None or self._servo_range is None or not self._facing(odometry):
                return False
            travelled = math.hypot(*(np.asarray(odometry)[:2] - self._servo_from[:2]))
            return travelled >= self._servo_range + self.config.exit_past
        pose = self.ekf.update(odometry, None)
        return pose is not None and float(pose[0]) >= self.config.exit_past

    def _enter_exit(self, odometry: np.ndarray, past: float = 0.0) -> None:
        """Start the exit, and record the door in the memory: from the EKF (predicted to
        now) when it localised the door, else where the robot stands, ``past`` metres
        beyond the door line, heading through it."""
        if self.phase == "exit":
            return
        self.phase = "exit"
        self._exit_from = odometry.copy()
        self._exit_yaw = float(wrap_angle(odometry[2] + self._door_direction(odometry)))
        if self.ekf.initialized:
            self.ekf.update(odometry, None)
            door = self.ekf.door_in_odom(odometry)
            assert door is not None and self.ekf.state is not None
            width = float(self.ekf.state[3])
        else:
            x, y, yaw = (float(a) for a in odometry)
            door = np.array([x - past * math.cos(yaw), y - past * math.sin(yaw), yaw])
            width = self.config.ekf.width_prior
        self._exit_door = np.asarray(door, np.float64)
        if self.memory is not None:
            self.memory.record(door, width)

    def _beyond(self, odometry: np.ndarray) -> float:
        """How far beyond the recorded door line the robot is, metres."""
        assert self._exit_door is not None
        d = self._exit_door
        return float(np.dot(odometry[:2] - d[:2], (math.cos(d[2]), math.sin(d[2]))))
