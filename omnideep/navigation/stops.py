"""Stop conditions a behavior can run with ("until a door", "until a wall", "until a room").

Each condition sees every frame of its stage (``update(percept) -> bool``, True once it
holds) and queries one perception module:

* :class:`UntilDoor` (door detection): the ``ordinal``-th door to come abreast on ``side``
  (its centre within ``tolerance`` of azimuth ``axis + pi/2`` for left, ``axis - pi/2`` for
  right, either for ``any``; :attr:`UntilDoor.axis` is the direction of travel in the robot
  frame, 0 unless the running behavior sets it: corridor following sets the corridor's axis
  as last seen while the robot was well aligned, so the skewed free space at a corridor's
  end, which turns the robot, does not hide the last door); a door abreast at activation is not counted, nor one that comes abreast while the robot
  turns, and two counts need ``min_separation`` metres of travel between them.
  :meth:`UntilDoor.bearing_from` is the bearing of the door it fired at, from any later
  pose, and :attr:`UntilDoor.ekf` a door EKF
  (:class:`omnideep.navigation.door_ekf.DoorEKF`) that tracked that door while the robot
  drove past it (the thesis's "move until aligned using the EKF's estimate"): the hand-over
  to door passing.
* :class:`UntilWall` (free space): the free run ahead (:func:`free_run_ahead`) is shorter
  than ``distance``.
* :class:`UntilPlace` (place recognition): the most probable place is ``place`` (or one
  of several) for ``frames`` consecutive frames.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal, Protocol

import numpy as np

from omnideep.classes import PLACE
from omnideep.navigation.door_ekf import DoorEKF, DoorEKFConfig
from omnideep.navigation.perception import DoorSighting, Percept, door_sightings
from omnideep.sim.robot import wrap_angle

__all__ = [
    "StopCondition", "UntilDoor", "UntilWall", "UntilPlace", "FirstOf", "free_run_ahead", "place_names"
]

Side = Literal["left", "right", "any"]


class StopCondition(Protocol):
    """Something that ends a behavior.

    Attributes:
        description: what it waits for, in words.
        ahead: whether it looks at the path ahead of the robot (a behavior that starts
            turned away from its direction of travel consults it only once lined up).
    """

    description: str
    ahead: bool

    def reset(self) -> None: ...

    def update(self, percept: Percept) -> bool: ...


class UntilDoor:
    """Until the ``ordinal``-th door comes abreast on ``side``.

    Args:
        side: ``"left"``, ``"right"`` or ``"any"``.
        ordinal: which door (1 = the next one).
        tolerance: largest offset of the door centre from the side's azimuth, radians.
        min_separation: travel between two counted doors, metres.
        threshold: door-probability threshold of a sighting.
        fire_tolerance: the condition holds once the door's centre is within this angle
            before the side's azimuth (or past it), radians.
        ekf: configuration of the door EKF that tracks the door coming abreast (default:
            ``DoorEKFConfig()``).
        track_gate: a door is the same as last frame's within this bearing change, radians.
        max_turn: a door coming abreast while the robot turned more than this since the last
            frame is not counted, radians.
        min_aperture: a sighting subtending less than this is not a door beside the robot,
            radians: a door (0.9 m or wider) across a corridor (2.6 m at most) subtends 20 deg
            or more; a run of two or three columns just above the threshold (tuning building
            20086: 3 deg at 98 deg, probability 0.5) fired the condition, and the door passing
            looked for it in vain.
        confirm_frames: a door counts (and fires the condition) only once the door nearest
            abreast on the side has been seen this many frames in a row (its bearing
            following the odometry within ``track_gate``): a real door comes abreast from
            ahead over several frames; a false sighting abreast for one frame (tuning
            building 20025: 17 deg at 93 deg, no door there) fired the condition.
    """

    ahead = False

    def __init__(
        self,
        side: Side = "any",
        ordinal: int = 1,
        *,
        tolerance: float = math.radians(15.0),
        min_separation: float = 1.0,
        threshold: float = 0.5,
        fire_tolerance: float = math.radians(3.0),
        ekf: DoorEKFConfig | None = None,
        track_gate: float = math.radians(15.0),
        max_turn: float = math.radians(4.0),
        min_aperture: float = math.radians(12.0),
        confirm_frames: int = 3,
    ) -> None:
        if side not in ("left", "right", "any"):
            raise ValueError(f"UntilDoor.side must be 'left', 'right' or 'any', got {side!r}")
        if ordinal < 1:
            raise ValueError(f"UntilDoor.ordinal must be >= 1, got {ordinal}")
        if confirm_frames < 1:
            raise ValueError(f"UntilDoor.confirm_frames must be >= 1, got {confirm_frames}")
        self.side = side
        self.ordinal = ordinal
        self.tolerance = tolerance
        self.min_separation = min_separation
        self.threshold = threshold
        self.fire_tolerance = fire_tolerance
        self.ekf_config = ekf or DoorEKFConfig()
        self.track_gate = track_gate
        self.max_turn = max_turn
        self.min_aperture = min_aperture
        self.confirm_frames = confirm_frames
        where = "" if side == "any" else f" on the {side}"
        self.description = f"until door {ordinal}{where}"
        self.reset()

    def reset(self) -> None:
        self.axis = 0.0
        self.count = 0
        self._fired: tuple[np.ndarray, DoorSighting] | None = None  # (odometry, door) at firing
        self._prev: bool | None = None
        self._last_count_at: np.ndarray | None = None
        self._last_odom: np.ndarray | None = None
        self.ekf = DoorEKF(self.ekf_config)
        self._tracked: float | None = None
        self._tracked_yaw = 0.0
        self._track_age = 0  # frames in a row the tracked door has been seen

    def _track(self, percept: Percept, sightings: list[DoorSighting]) -> None:
        """Feed the EKF with the door on the side nearest abreast."""
        yaw = float(np.asarray(percept.odometry)[2])
        signs = {"left": [1.0], "right": [-1.0], "any": [1.0, -1.0]}[self.side]
        candidates = [
            s for s in sightings if any(10.0 < math.degrees(sg * s.centre) < 170.0 for sg in signs)
        ]
        # The door nearest abreast; a different door from last frame's restarts the EKF.
        chosen = min(
            candidates,
            key=lambda s: min(abs(float(wrap_angle(s.centre - sg * math.pi / 2))) for sg in signs),
            default=None,
        )
        same = False
        if self._tracked is not None:
            expected = float(wrap_angle(self._tracked - (yaw - self._tracked_yaw)))
            same = (
                chosen is not None
                and abs(float(wrap_angle(chosen.centre - expected))) < self.track_gate
            )
            if not same:
                self.ekf.reset()
        self._track_age = 0 if chosen is None else (self._track_age + 1 if same else 1)
        self._tracked = None if chosen is None else chosen.centre
        self._tracked_yaw = yaw
        self.ekf.update(percept.odometry, None if chosen is None else (chosen.left, chosen.right))

    def _abreast(self, percept: Percept) -> tuple[DoorSighting, float] | None:
        """``(sighting, lead)`` of the door nearest the side's azimuth within the tolerance;
        ``lead`` is how far its centre has moved past that azimuth towards the back (radians,
        negative while still ahead)."""
        if percept.door_prob is None:
            return None
        targets = {"left": [1.0], "right": [-1.0], "any": [1.0, -1.0]}[self.side]
        best = None
        sightings = [
            s
            for s in door_sightings(
                percept.door_prob,
                percept.door_azimuth,
                threshold=self.threshold,
                state=percept.door_state,
            )
            if s.aperture >= self.min_aperture
        ]
        self._track(percept, sightings)
        for s in sightings:
            for sign in targets:
                lead = sign * float(wrap_angle(s.centre - self.axis - sign * math.pi / 2))
                if abs(lead) <= self.tolerance and (best is None or abs(lead) < abs(best[1])):
                    best = (s, lead)
        return best

    def update(self, percept: Percept) -> bool:
        seen = self._abreast(percept)
        # A door counts once it has been followed for ``confirm_frames`` frames in a row.
        now = seen is not None and self._track_age >= self.confirm_frames
        odom = np.asarray(percept.odometry, np.float64)
        turning = (
            self._last_odom is not None
            and abs(float(wrap_angle(odom[2] - self._last_odom[2]))) > self.max_turn
        )
        self._last_odom = odom
        rising = now and self._prev is False
        self._prev = now
        # A door sweeping past the side while the robot turns (in place, or avoiding) is not
        # a new door.
        if rising and not turning:
            far = (
                self._last_count_at is None
                or math.hypot(*(odom[:2] - self._last_count_at[:2])) >= self.min_separation
            )
            if far:
                self.count += 1
                self._last_count_at = odom
        # Fire once the counted door is abreast (its centre at, or just past, the side's azimuth).
        if now and seen is not None and self.count >= self.ordinal and seen[1] >= -self.fire_tolerance:
            self._fired = (odom.copy(), seen[0])
            return True
        return False

    def bearing_from(self, odometry: np.ndarray) -> float | None:
        """The bearing of the door the condition fired at, seen from ``odometry`` (robot
        frame, radians; None before it fired): where the EKF has localised the door, the
        bisector of its predicted posts; else the door's centre placed at firing, at the range
        its aperture gives for a door of the EKF's width prior, seen from the robot's pose now.
        A door passing that starts again after backing up (``ArbiterConfig.retries``) looks
        for the door there, not at the bearing it had where the condition fired."""
        if self._fired is None:
            return None
        o = np.asarray(odometry, np.float64)
        posts = self.ekf.predicted_bearings(o) if self.ekf.initialized else None
        if posts is not None:
            return DoorSighting(posts[0], posts[1], 1.0).centre
        at, door = self._fired
        half = min(max(door.aperture / 2.0, 1e-3), math.pi / 2 - 1e-3)
        distance = self.ekf_config.width_prior / 2.0 / math.tan(half)
        heading = float(at[2]) + door.centre
        x = float(at[0]) + distance * math.cos(heading) - float(o[0])
        y = float(at[1]) + distance * math.sin(heading) - float(o[1])
        return float(wrap_angle(math.atan2(y, x) - float(o[2])))


def free_run_ahead(
    free: np.ndarray,
    resolution: float,
    *,
    direction: float = 0.0,
    width: float = 0.8,
    min_range: float = 0.6,
    row_fraction: float = 0.7,
    free_threshold: float = 0.5,
) -> float:
    """Distance along ``direction`` to the first line blocked across a path of ``width``, metres.

    Lines across the path are sampled every cell from ``min_range`` to the grid's edge; a
    line counts as blocked where at least ``row_fraction`` of its samples are obstacles (free
    probability below ``free_threshold``; unknown cells and cells off the grid are not).

    Args:
        free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
        resolution: metres per cell.
        direction: the path's direction, robot frame, radians (0 = ahead).
        width: the path's width, metres.
        min_range: nearer lines are ignored, metres.
        row_fraction: blocked fraction of a line that blocks it.
        free_threshold: free probability below which a cell is an obstacle.

    Returns:
        The distance, or ``inf`` when nothing blocks the path.
    """
    f = np.asarray(free, np.float64)
    rows, cols = f.shape
    reach = resolution * math.hypot(rows, cols) / 2.0
    r = np.arange(min_range, reach, resolution)[:, None]
    o = np.arange(-width / 2.0, width / 2.0 + 1e-9, resolution)[None, :]
    c, s = math.cos(direction), math.sin(direction)
    px, py = r * c - o * s, r * s + o * c
    row = np.rint((rows - 1) / 2.0 - px / resolution).astype(np.int64)
    col = np.rint((cols - 1) / 2.0 - py / resolution).astype(np.int64)
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    values = np.where(inside, f[np.clip(row, 0, rows - 1), np.clip(col, 0, cols - 1)], np.nan)
    with np.errstate(invalid="ignore"):
        blocked = np.isfinite(values) & (values < free_threshold)
    hit = blocked.mean(axis=1) >= row_fraction
    return float(r[hit, 0].min()) if hit.any() else math.inf


class UntilWall:
    """Until the path ahead is blocked within ``distance`` metres (a wall, the corridor's end).

    Args:
        distance: metres.
        width: width of the path checked, metres.
    """

    ahead = True

    def __init__(self, distance: float = 1.2, *, width: float = 0.8) -> None:
        if distance <= 0 or width <= 0:
            raise ValueError(f"UntilWall needs distance > 0 and width > 0, got {distance}, {width}")
        self.distance = distance
        self.width = width
        self.description = f"until a wall within {distance:g} m"
        self.run = math.inf

    def reset(self) -> None:
        self.run = math.inf

    def update(self, percept: Percept) -> bool:
        if percept.free is None:
            return False
        self.run = free_run_ahead(percept.free, percept.resolution, width=self.width)
        return self.run < self.distance


def place_names(places: str | Sequence[str], owner: str) -> tuple[str, ...]:
    """``places`` (one name or several) as a tuple of :data:`omnideep.classes.PLACE` names.

    Raises:
        ValueError: none given, or a name that is no place; the message names ``owner``.
    """
    names = (places,) if isinstance(places, str) else tuple(places)
    if not names or any(p not in PLACE for p in names):
        raise ValueError(f"{owner} must be one or more of {PLACE}, got {places!r}")
    return names


class UntilPlace:
    """Until the place recogniser reports ``place`` (or one of several places) for
    ``frames`` consecutive frames.

    Args:
        place: a :data:`omnideep.classes.PLACE` name, or several.
        frames: consecutive frames needed.
    """

    ahead = False

    def __init__(self, place: str | Sequence[str], frames: int = 3) -> None:
        places = place_names(place, "UntilPlace.place")
        if frames < 1:
            raise ValueError(f"UntilPlace.frames must be >= 1, got {frames}")
        self.places = places
        self.frames = frames
        self.description = f"until {' or '.join(places)}"
        self._streak = 0

    def reset(self) -> None:
        self._streak = 0

    def update(self, percept: Percept) -> bool:
        self._streak = self._streak + 1 if percept.place_name in self.places else 0
        return self._streak >= self.frames


class FirstOf:
    """Until any of several conditions holds ("until the end": a wall, or the corridor
    opening into a hall).

    Every condition sees every frame the stage lets it see; the combination looks ahead
    (is consulted only once the robot is lined up) when any of them does.

    Args:
        conditions: the conditions, at least one.
    """

    def __init__(self, *conditions: StopCondition) -> None:
        if not conditions:
            raise ValueError("FirstOf needs at least one stop condition")
        self.conditions = conditions
        self.ahead = any(c.ahead for c in conditions)
        self.description = " or ".join(c.description for c in conditions)
        self.fired: StopCondition | None = None

    def reset(self) -> None:
        for c in self.conditions:
            c.reset()
        self.fired = None

    def update(self, percept: Percept) -> bool:
        held = [c for c in self.conditions if c.update(percept)]
        if held:
            self.fired = held[0]
        return bool(held)
