"""Corridor centering from the image moments of the bird's-eye free space (thesis 7.6.2,
eqs. 7.6.3-7.6.7).

The free-space probability grid (robot frame, docs/CONVENTIONS.md) inside a disc of
``radius`` metres around the robot is summarised by its moments, computed in robot-frame
metres (``x`` forward, ``y`` left) rather than pixels, with the free probability as weight:

1. centroid ``(x_c, y_c) = (m10 / m00, m01 / m00)``; central moments ``mu20, mu02, mu11``;
2. orientation of the major axis ``varphi = 1/2 atan2(2 mu11, mu20 - mu02)`` (7.6.3), in
   ``(-pi/2, pi/2]`` so the axis points forward; semi-axes ``a, b`` (7.6.4);
3. look-ahead point ``A = (x_c, y_c) + d (cos varphi, sin varphi)``, ``d`` ~ 2 m ahead of the
   centroid on the major axis;
4. ``beta = atan2(A_y, A_x)``, the bearing of ``A``: heading error plus the effect of the lateral
   offset; ``alpha = beta - varphi``, the angle between the axis and the line to ``A``: the
   lateral-offset part alone (7.6.5-7.6.6);
5. ``v = v0``, ``w = K_alpha alpha + K_beta beta`` (7.6.7).

The thesis writes 7.6.5-7.6.6 in image coordinates (rows down, columns right), where the
same angles carry the opposite sign and its gains are negative; in robot coordinates both
gains are positive: a robot right of the centre line (``y_c > 0``) or turned right of the
corridor (``varphi > 0``) turns left.

Clipping the free space to a disc centred on the robot keeps a straight corridor's centroid
on the perpendicular from the robot to the centre line, whatever the heading. The
:class:`CorridorFollowing` stage remembers the direction of travel in the odom frame and
picks the axis's sign closest to it, so an avoidance turn past 90 degrees does not reverse
it. With a :class:`CorridorMemory` the direction outlives the stage: the next corridor
following of the mission (after a room visit) goes on the way the robot was travelling,
and first turns in place towards it when the free space's axis points elsewhere (a robot
leaving a room faces across the corridor, where an open door opposite stretches the free
space through it; tuning building 20009 drove into that room).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.behavior import StageOutput
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, saturate
from omnideep.navigation.perception import Percept, birdseye_xy
from omnideep.navigation.stops import StopCondition, UntilDoor, UntilPlace, free_run_ahead

__all__ = [
    "CorridorConfig",
    "FreeSpaceEllipse",
    "free_space_ellipse",
    "corridor_control",
    "centering_command",
    "CorridorMemory",
    "CorridorFollowing",
]


@dataclass(frozen=True)
class CorridorConfig:
    """Parameters of corridor centering.

    Attributes:
        lookahead: distance ``d`` of the look-ahead point from the centroid, metres (thesis: 2 m).
        radius: free space farther than this from the robot is ignored, metres.
        v0: constant forward speed, m/s.
        k_alpha: lateral-offset gain, 1/s (> 0 in robot coordinates).
        k_beta: look-ahead bearing gain, 1/s (> 0).
        min_free_area: less free area than this (m^2) inside the disc gives no estimate.
        weight_sigma: cells are weighted by ``exp(-r^2 / (2 sigma^2))`` of their distance ``r``
            to the robot (the thesis's remedy for far, less reliable pixels, and for a room
            seen through an open door pulling the ellipse), metres; 0 turns it off.
    """

    lookahead: float = 2.0
    radius: float = 3.0
    v0: float = 0.35
    k_alpha: float = 0.6
    k_beta: float = 1.0
    min_free_area: float = 1.0
    weight_sigma: float = 1.5

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "lookahead": self.lookahead > 0,
                "radius": self.radius > 0,
                "v0": self.v0 > 0,
                "k_alpha": self.k_alpha > 0,
                "k_beta": self.k_beta > 0,
                "min_free_area": self.min_free_area >= 0,
                "weight_sigma": self.weight_sigma >= 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "corridor") -> CorridorConfig:
        return config_from_dict(cls, data, source=source)


@dataclass(frozen=True)
class FreeSpaceEllipse:
    """The moment ellipse of the free space, robot frame.

    Attributes:
        centroid: ``(x_c, y_c)`` metres.
        orientation: ``varphi``, the major axis direction, radians in ``(-pi/2, pi/2]``.
        major, minor: semi-axes ``a >= b``, metres.
        area: free area inside the disc (unweighted ``m00``), m^2.
    """

    centroid: tuple[float, float]
    orientation: float
    major: float
    minor: float
    area: float

    def lookahead_point(self, d: float) -> tuple[float, float]:
        """Point ``A`` on the major axis ``d`` metres ahead of the centroid, robot frame."""
        return (
            self.centroid[0] + d * math.cos(self.orientation),
            self.centroid[1] + d * math.sin(self.orientation),
        )


def free_space_ellipse(
    free: np.ndarray,
    resolution: float,
    *,
    radius: float = 3.0,
    min_area: float = 0.0,
    weight_sigma: float = 0.0,
) -> FreeSpaceEllipse | None:
    """Moments of the bird's-eye free space (eqs. 7.6.3-7.6.4), in robot-frame metres.

    Args:
        free: ``(H_b, W_b)`` free probability, ``NaN`` unknown (weight 0).
        resolution: metres per cell.
        radius: only cells within this distance of the robot count, metres.
        min_area: below this free area (m^2) the result is None.
        weight_sigma: Gaussian distance weighting of the cells, metres (0: none).

    Returns:
        The ellipse, or None with too little free space.
    """
    f = np.asarray(free, np.float64)
    if f.ndim != 2:
        raise ValueError(f"free must be a (H_b, W_b) grid, got shape {f.shape}")
    x, y = birdseye_xy(f.shape, resolution)
    r2 = x * x + y * y
    w = np.where(np.isfinite(f) & (r2 <= radius * radius), np.clip(f, 0.0, 1.0), 0.0)
    cell = resolution * resolution
    area = float(w.sum()) * cell
    if area <= max(min_area, 0.0) or not w.any():
        return None
    if weight_sigma > 0:
        w = w * np.exp(-r2 / (2.0 * weight_sigma**2))
    m00 = float(w.sum())
    xc = float((w * x).sum() / m00)
    yc = float((w * y).sum() / m00)
    dx, dy = x - xc, y - yc
    mu20 = float((w * dx * dx).sum())
    mu02 = float((w * dy * dy).sum())
    mu11 = float((w * dx * dy).sum())
    orientation = 0.5 * math.atan2(2.0 * mu11, mu20 - mu02)
    root = math.sqrt((mu20 - mu02) ** 2 + 4.0 * mu11 * mu11)
    major = math.sqrt(max(2.0 * (mu20 + mu02 + root) / m00, 0.0))
    minor = math.sqrt(max(2.0 * (mu20 + mu02 - root) / m00, 0.0))
    return FreeSpaceEllipse((xc, yc), orientation, major, minor, area)


def corridor_control(
    free: np.ndarray,
    resolution: float,
    config: CorridorConfig = CorridorConfig(),
    limits: RobotLimits = DEFAULT_LIMITS,
    *,
    reference: float | None = None,
) -> tuple[Command, FreeSpaceEllipse] | None:
    """The centering command (eq. 7.6.7) and the ellipse it came from.

    Args:
        free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
        resolution: metres per cell.
        config: parameters.
        limits: velocity limits.
        reference: direction to follow the corridor in, robot frame, radians: the major
            axis's sign is chosen closest to it (None: the forward-pointing sign). The
            returned ellipse's orientation is the chosen direction.

    Returns:
        ``(command, ellipse)``, or None when the free space is too small to fit an ellipse.
    """
    e = free_space_ellipse(
        free,
        resolution,
        radius=config.radius,
        min_area=config.min_free_area,
        weight_sigma=config.weight_sigma,
    )
    if e is None:
        return None
    if (
        reference is not None
        and abs(math.remainder(e.orientation - reference, 2 * math.pi)) > math.pi / 2
    ):
        e = dataclasses.replace(e, orientation=math.remainder(e.orientation + math.pi, 2 * math.pi))
    return centering_command(e, config, limits), e


def centering_command(
    ellipse: FreeSpaceEllipse,
    config: CorridorConfig = CorridorConfig(),
    limits: RobotLimits = DEFAULT_LIMITS,
) -> Command:
    """Eq. 7.6.7 on an ellipse: the look-ahead point ``A`` ``config.lookahead`` metres ahead
    of the centroid along ``ellipse.orientation``, ``beta`` its bearing, ``alpha = beta -
    varphi``, ``w = K_alpha alpha + K_beta beta`` at ``v = v0``."""
    ax, ay = ellipse.lookahead_point(config.lookahead)
    beta = math.atan2(ay, ax)
    alpha = beta - ellipse.orientation
    return saturate(config.v0, config.k_alpha * alpha + config.k_beta * beta, limits)


class CorridorMemory:
    """The direction of travel along a corridor (odom yaw, radians), kept across the
    behaviors of a mission; None until a corridor following has run."""

    def __init__(self) -> None:
        self.direction: float | None = None


class CorridorFollowing:
    """Corridor centering as a stage, optionally until a stop condition holds.

    Args:
        stop: the stop condition (None: runs until the arbiter ends it).
        config: parameters.
        limits: velocity limits.
        align_tolerance: heading error to the corridor's axis below which the robot counts as
            lined up (and the stop condition is consulted), radians.
        end_distance: the stage fails ("the corridor ended") when the free run along the
            corridor's axis (:func:`omnideep.navigation.stops.free_run_ahead` in the ellipse's
            direction, whatever the robot's heading) is shorter than this, metres; None: never.
        memory: the mission's :class:`CorridorMemory`: the stage starts with its direction of
            travel and keeps it up to date (None: each stage picks its own).
        turn_tolerance: when the robot heads farther than ``align_tolerance`` and the free
            space's axis farther than this from the direction of travel, the robot turns in
            place towards the direction first, radians.
        axis_gate: once the corridor's axis is known (fixed in the odom frame after the
            robot has been lined up with the free space for a few frames), an ellipse whose
            axis lies farther than this from it is not the corridor's: the free space seen
            through a doorway or into a side corridor pulls it there. The stage then steers
            along the known axis (the ellipse's centroid kept), or turns in place towards it
            when the robot heads farther than ``align_tolerance`` from it, radians; None:
            the ellipse is always followed. Corridors are straight in this world (each is
            one rectangle of the floor plan), so the axis never needs to turn.
        min_elongation: an ellipse with ``major < min_elongation * minor`` is round: its
            axis is not taken as the corridor's direction (the stage steers along the known
            axis, else the direction of travel, else straight on); 1 turns this off.
        room_frames: the stage fails ("left the corridor") once the place recogniser has
            said room for this many frames in a row: the free space drew the robot through
            an open doorway, and centering on a room's free space leads nowhere (tuning
            building 20062 with ground-truth perception: 1000 frames round a room, then a
            table top); None: never.
    """

    name = "corridor following"

    def __init__(
        self,
        stop: StopCondition | None = None,
        config: CorridorConfig = CorridorConfig(),
        limits: RobotLimits = DEFAULT_LIMITS,
        align_tolerance: float = math.radians(25.0),
        end_distance: float | None = None,
        memory: CorridorMemory | None = None,
        turn_tolerance: float = math.radians(45.0),
        room_frames: int | None = None,
        axis_gate: float | None = math.radians(40.0),
        min_elongation: float = 1.3,
    ) -> None:
        if min_elongation < 1.0:
            raise ValueError(f"CorridorFollowing.min_elongation must be >= 1, got {min_elongation}")
        if room_frames is not None and room_frames < 1:
            raise ValueError(f"CorridorFollowing.room_frames must be >= 1 or None, got {room_frames}")
        self.room_frames = room_frames
        # the streak of "room" answers (the stop condition's count, used as a failure here)
        self._room = None if room_frames is None else UntilPlace("room", room_frames)
        self.stop = stop
        self.memory = memory
        self.turn_tolerance = turn_tolerance
        self.axis_gate = axis_gate
        self.min_elongation = min_elongation
        self.end_distance = end_distance
        self.align_tolerance = align_tolerance
        self.config = config
        self.limits = limits
        self.ellipse: FreeSpaceEllipse | None = None
        self._direction: float | None = None  # the corridor's direction of travel, odom yaw
        self._aligned = False
        self._axis: float | None = None  # the corridor's axis, odom yaw
        self.axis_tolerance = math.radians(8.0)
        self._axis_streak = 0

    def reset(self) -> None:
        if self.stop is not None:
            self.stop.reset()
        self.ellipse = None
        self._direction = None if self.memory is None else self.memory.direction
        self._axis = None
        self._axis_streak = 0
        self._aligned = False
        if self._room is not None:
            self._room.reset()

    def step(self, percept: Percept) -> StageOutput:
        """The centering command, or done once the stop condition holds.

        A stop condition that looks ahead (``UntilWall``) is consulted once the robot has
        first lined up with the corridor (its heading within ``align_tolerance`` of the
        axis): a robot leaving a room faces the corridor's far wall, which is not the
        corridor's end. Others (``UntilDoor``) see every frame.
        """
        if percept.free is None:
            return StageOutput(Command(0.0, 0.0), message="corridor following: no free space")
        if self._room is not None and percept.place is not None and self._room.update(percept):
            return StageOutput(
                Command(0.0, 0.0),
                done=True,
                failed=True,
                message=f"corridor following: left the corridor (a room for {self.room_frames} frames)",
            )
        if isinstance(self.stop, UntilDoor) and self._axis is not None:
            yaw = float(np.asarray(percept.odometry)[2])
            self.stop.axis = math.remainder(self._axis - yaw, 2 * math.pi)
        if (
            self.stop is not None
            and (self._aligned or not self.stop.ahead)
            and self.stop.update(percept)
        ):
            return StageOutput(
                Command(0.0, 0.0),
                done=True,
                message=f"corridor following: {self.stop.description} reached",
            )
        yaw = float(np.asarray(percept.odometry)[2])
        reference = (
            None if self._direction is None else math.remainder(self._direction - yaw, 2 * math.pi)
        )
        out = corridor_control(
            percept.free, percept.resolution, self.config, self.limits, reference=reference
        )
        if out is None:
            return StageOutput(
                Command(0.0, 0.0),
                done=True,
                failed=True,
                message="corridor following: too little free space",
            )
        command, self.ellipse = out
        measured = self.ellipse.major >= self.min_elongation * self.ellipse.minor
        hold = self._held_direction(yaw, reference, measured)
        if hold is not None:
            # The ellipse's axis says nothing of the corridor here: steer along the known
            # axis, else the direction of travel (the heading on a first frame).
            if abs(hold) > self.align_tolerance:
                return StageOutput(
                    saturate(0.0, self.config.k_beta * hold, self.limits),
                    message="turning to the corridor's axis",
                )
            self.ellipse = dataclasses.replace(self.ellipse, orientation=hold)
            command = centering_command(self.ellipse, self.config, self.limits)
        if (
            reference is not None
            and abs(reference) > self.align_tolerance
            and abs(math.remainder(self.ellipse.orientation - reference, 2 * math.pi))
            > self.turn_tolerance
        ):
            # Facing away from the way on, and the free space's axis is not it either:
            # turn towards the direction of travel first.
            return StageOutput(
                saturate(0.0, self.config.k_beta * reference, self.limits),
                message="turning to the corridor's direction",
            )
        # Keep the direction of travel (an avoidance turn past 90 deg must not reverse it).
        self._direction = yaw + self.ellipse.orientation
        if self.memory is not None:
            self.memory.direction = self._direction
        self._aligned = self._aligned or abs(self.ellipse.orientation) < self.align_tolerance
        if self._axis is None:
            # The corridor's axis, fixed in the odom frame once the robot has been well aligned
            # with a measured (elongated) ellipse for a few frames (near a corridor's end the
            # free space skews the ellipse).
            self._axis_streak = (
                self._axis_streak + 1
                if measured and hold is None and abs(self.ellipse.orientation) < self.axis_tolerance
                else 0
            )
            if self._axis_streak >= 5:
                self._axis = self._direction
        if self.end_distance is not None and self._aligned:
            run = free_run_ahead(
                percept.free, percept.resolution, direction=self.ellipse.orientation
            )
            if run < self.end_distance:
                what = (
                    self.stop.description.removeprefix("until ")
                    if self.stop is not None
                    else "stopping"
                )
                return StageOutput(
                    Command(0.0, 0.0),
                    done=True,
                    failed=True,
                    message=f"the corridor ended ({run:.2f} m ahead) before {what}",
                )
        return StageOutput(command, message="following the corridor")

    def _held_direction(self, yaw: float, reference: float | None, measured: bool) -> float | None:
        """The direction to steer along instead of the ellipse's axis, robot frame, radians;
        None to follow the ellipse.

        * the ellipse is round (``measured`` False: ``major < min_elongation * minor``, the
          free space at a corridor's end, a junction or a hall): its axis is noise, and
          following it turned the direction of travel by 120 degrees in 40 frames (tuning
          building 20069, into a room). The known axis, else the direction of travel, else
          (first frame) straight on;
        * the corridor's axis is known and the ellipse lies more than ``axis_gate`` off it:
          the known axis.
        """
        along = None
        if self._axis is not None:
            along = math.remainder(self._axis - yaw, 2 * math.pi)
            if reference is not None and abs(math.remainder(along - reference, 2 * math.pi)) > math.pi / 2:
                along = math.remainder(along + math.pi, 2 * math.pi)
        if not measured:
            if along is not None:
                return along
            return 0.0 if reference is None else reference
        assert self.ellipse is not None
        if (
            along is not None
            and self.axis_gate is not None
            and abs(math.remainder(self.ellipse.orientation - along, 2 * math.pi)) > self.axis_gate
        ):
            return along
        return None
