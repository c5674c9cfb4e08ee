"""What the behaviors perceive at one step: :class:`Percept`, and readers of its parts.

Inputs are plain numpy, produced by the perception models (or by ground truth in tests):

* a bird's-eye free-space probability grid ``(H_b, W_b)`` in the robot frame (forward up, left
  left, ``resolution`` metres per cell, docs/CONVENTIONS.md); ``NaN`` marks unknown cells
  (outside the mirror annulus, e.g. the blind disc under the robot);
* place probabilities over :data:`omnideep.classes.PLACE` (room, corridor, doorway,
  open_space);
* per-azimuth door probabilities and states, one per polar-panorama column, with the column
  azimuths of :func:`omnideep.geometry.panorama.panorama_angles` (``phi_j = pi - 2 pi (j + 0.5) / W_p``);
* the odometry pose ``(x, y, yaw)`` in the odom frame, and the laser scan (optional).

A missing part is ``None`` (a dropped frame gives ``free=None``); the safety supervisor
(:mod:`omnideep.navigation.safety`) stops the robot then.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from omnideep.classes import PLACE
from omnideep.sim.robot import pose_between

__all__ = [
    "Percept",
    "DoorSighting",
    "FreeSpaceMemory",
    "birdseye_xy",
    "door_sightings",
    "panorama_azimuths",
]


def _check(array: np.ndarray | None, shape: tuple[int | None, ...], name: str) -> None:
    if array is None:
        return
    a = np.asarray(array)
    if a.ndim != len(shape) or any(
        s is not None and s != d for s, d in zip(shape, a.shape, strict=True)
    ):
        want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ")"
        raise ValueError(f"Percept.{name} must have shape {want}, got {a.shape}")


@dataclass(frozen=True)
class Percept:
    """One step of perception.

    Attributes:
        time: seconds (the frame's time stamp).
        odometry: ``(3,)`` odometry pose ``(x, y, yaw)`` in the odom frame, metres, radians.
        free: ``(H_b, W_b)`` float free-space probability in ``[0, 1]``, ``NaN`` unknown; None
            when the frame was dropped.
        resolution: metres per bird's-eye cell.
        place: ``(4,)`` probabilities over :data:`omnideep.classes.PLACE`, or None.
        door_prob: ``(W_p,)`` door probability per panorama column, or None.
        door_azimuth: ``(W_p,)`` azimuth of each column, radians (``panorama_azimuths``).
        door_state: ``(W_p,)`` :data:`omnideep.classes.DOOR_STATE` id per column, or None.
        laser: ``(181,)`` ranges, metres, or None.
        laser_azimuth: ``(181,)`` beam azimuths, robot frame, radians, or None (then the
            scan is not used for obstacle avoidance).
        laser_mount_x: the scanner's position on the robot's ``x`` axis, metres.
        laser_max_range: readings at or beyond this hit nothing, metres.
        sonar: ``(16,)`` sonar ring ranges in ring order (:data:`omnideep.sim.sonar.SONAR_RING`),
            metres, or None (then the footprint guard uses the grid alone).
        sonar_max_range: sonar readings at or beyond this are no echo, metres.
    """

    time: float
    odometry: np.ndarray
    free: np.ndarray | None = None
    resolution: float = 0.05
    place: np.ndarray | None = None
    door_prob: np.ndarray | None = None
    door_azimuth: np.ndarray | None = None
    door_state: np.ndarray | None = None
    laser: np.ndarray | None = None
    laser_azimuth: np.ndarray | None = None
    laser_mount_x: float = 0.0
    laser_max_range: float = math.inf
    sonar: np.ndarray | None = None
    sonar_max_range: float = math.inf

    def __post_init__(self) -> None:
        _check(self.odometry, (3,), "odometry")
        _check(self.free, (None, None), "free")
        _check(self.place, (len(PLACE),), "place")
        _check(self.door_prob, (None,), "door_prob")
        if self.door_prob is not None:
            n = len(self.door_prob)
            if self.door_azimuth is None:
                raise ValueError("Percept.door_azimuth is required with door_prob")
            _check(self.door_azimuth, (n,), "door_azimuth")
            _check(self.door_state, (n,), "door_state")
        if self.laser is not None and self.laser_azimuth is not None:
            _check(self.laser_azimuth, (len(self.laser),), "laser_azimuth")
        _check(self.sonar, (16,), "sonar")
        if not self.resolution > 0:
            raise ValueError(f"Percept.resolution must be > 0 m, got {self.resolution}")

    @property
    def place_name(self) -> str | None:
        """The most probable place (a :data:`PLACE` name), or None without place input."""
        return None if self.place is None else PLACE[int(np.argmax(self.place))]


def panorama_azimuths(width: int) -> np.ndarray:
    """``(W_p,)`` azimuth of each polar-panorama column, radians: ``pi - 2 pi (j + 0.5) / W_p``."""
    if width < 1:
        raise ValueError(f"panorama width must be >= 1, got {width}")
    return math.pi - 2.0 * math.pi * (np.arange(width) + 0.5) / width


def birdseye_xy(shape: tuple[int, int], resolution: float) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame floor coordinates ``x, y`` ``(H_b, W_b)`` of the bird's-eye cell centres, metres.

    ``x = ((H_b - 1) / 2 - row) * resolution`` (forward), ``y = ((W_b - 1) / 2 - col) * resolution``
    (left), as :func:`omnideep.geometry.birdseye.birdseye_points`.
    """
    rows, cols = shape
    r = np.arange(rows, dtype=np.float64)[:, None]
    c = np.arange(cols, dtype=np.float64)[None, :]
    x = np.broadcast_to(((rows - 1) / 2.0 - r) * resolution, (rows, cols))
    y = np.broadcast_to(((cols - 1) / 2.0 - c) * resolution, (rows, cols))
    return x, y


@dataclass(frozen=True)
class DoorSighting:
    """A door seen in the panorama: a run of columns whose door probability passes a threshold.

    Attributes:
        left: bearing of the left door post (the run's counter-clockwise edge), radians.
        right: bearing of the right door post (the clockwise edge), radians.
        probability: mean door probability over the run.
        state: the most common :data:`omnideep.classes.DOOR_STATE` id over the run (-1 unknown).
    """

    left: float
    right: float
    probability: float
    state: int = -1

    @property
    def centre(self) -> float:
        """Bearing of the door's centre (the bisector of the two posts), radians."""
        half = _wrap(self.left - self.right) / 2.0
        return _wrap(self.right + half)

    @property
    def aperture(self) -> float:
        """Angle the door subtends, radians (0..2 pi)."""
        return float(np.mod(self.left - self.right, 2 * math.pi))


def _wrap(a: float) -> float:
    return float(math.atan2(math.sin(a), math.cos(a)))


def door_sightings(
    door_prob: np.ndarray,
    azimuth: np.ndarray,
    *,
    threshold: float = 0.5,
    state: np.ndarray | None = None,
    min_columns: int = 2,
) -> list[DoorSighting]:
    """Doors in a per-column door probability: runs of columns above ``threshold``.

    Steps: (1) threshold; (2) runs of consecutive columns, joined across the panorama's
    wrap-around (column ``W_p - 1`` neighbours column 0); (3) each run's posts at its outer
    column edges (half a column beyond the first and last column centres).

    Args:
        door_prob: ``(W_p,)`` probabilities.
        azimuth: ``(W_p,)`` column azimuths, radians, one column step apart (either direction).
        threshold: probability above which a column shows a door.
        state: ``(W_p,)`` door-state ids, optional.
        min_columns: runs shorter than this are ignored.

    Returns:
        Sightings, in column order.
    """
    p = np.asarray(door_prob, np.float64)
    az = np.asarray(azimuth, np.float64)
    if p.ndim != 1 or az.shape != p.shape:
        raise ValueError(f"door_prob and azimuth must both be (W_p,), got {p.shape} and {az.shape}")
    n = len(p)
    on = p > threshold
    if n == 0 or not on.any():
        return []
    if on.all():
        return []  # a door everywhere is no door: nothing to localise
    # Step 2: start the scan at an "off" column so runs never straddle the scan's ends.
    start = int(np.flatnonzero(~on)[0])
    order = (np.arange(n) + start) % n
    step = _wrap(az[1 % n] - az[0]) if n > 1 else 2 * math.pi
    out: list[DoorSighting] = []
    run: list[int] = []
    for j in list(order) + [start]:
        if on[j]:
            run.append(int(j))
            continue
        if len(run) >= min_columns:
            a0, a1 = az[run[0]] - step / 2.0, az[run[-1]] + step / 2.0
            left, right = (a0, a1) if step < 0 else (a1, a0)
            st = -1
            if state is not None:
                vals = np.asarray(state)[run].astype(np.int64)
                vals = vals[vals >= 0]
                st = int(np.bincount(vals).argmax()) if len(vals) else -1
            out.append(DoorSighting(_wrap(left), _wrap(right), float(p[run].mean()), st))
        run = []
    return out


class FreeSpaceMemory:
    """Fills the unknown cells of each bird's-eye grid with what earlier grids saw there.

    The omni camera cannot see the floor right around the robot (its blind disc, 0.57 m for
    the default rig): an obstacle passed at close range vanishes from the view exactly when
    it matters. Each frame, the previous (already filled) grid is moved into the current robot
    frame with the odometry increment (nearest cell) and copied into the current grid's
    ``NaN`` cells; cells seen now always win. A remembered cell is forgotten after
    ``max_age`` frames without being seen (moving a grid by nearest cells every frame smears
    it, most of all while the robot turns in place).

    Args:
        max_age: frames a cell is remembered without being seen again.
    """

    def __init__(self, max_age: int = 15) -> None:
        if max_age < 1:
            raise ValueError(f"FreeSpaceMemory.max_age must be >= 1 frame, got {max_age}")
        self.max_age = max_age
        self._grid: np.ndarray | None = None
        self._age: np.ndarray | None = None
        self._odom: np.ndarray | None = None
        self._key: tuple[tuple[int, int], float] | None = None

    def reset(self) -> None:
        self._grid = self._age = self._odom = self._key = None

    def update(self, free: np.ndarray, resolution: float, odometry: np.ndarray) -> np.ndarray:
        """The grid with its unknown cells filled from memory.

        Args:
            free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
            resolution: metres per cell.
            odometry: ``(3,)`` odometry pose of this grid.

        Returns:
            ``(H_b, W_b)`` float32 filled grid (a new array).
        """
        f = np.asarray(free, np.float32)
        o = np.asarray(odometry, np.float64)
        out = f.copy()
        age = np.zeros(f.shape, np.int32)
        key = (f.shape, float(resolution))
        if self._grid is not None and self._age is not None and self._key == key:
            rel = pose_between(self._odom, o)  # current robot pose in the previous robot frame
            x, y = birdseye_xy(f.shape, resolution)
            c, s = math.cos(rel[2]), math.sin(rel[2])
            px = rel[0] + c * x - s * y
            py = rel[1] + s * x + c * y
            rows, cols = f.shape
            row = np.rint((rows - 1) / 2.0 - px / resolution).astype(np.int64)
            col = np.rint((cols - 1) / 2.0 - py / resolution).astype(np.int64)
            inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
            prev = np.full(f.shape, np.nan, np.float32)
            prev[inside] = self._grid[row[inside], col[inside]]
            prev_age = np.zeros(f.shape, np.int32)
            prev_age[inside] = self._age[row[inside], col[inside]] + 1
            fill = ~np.isfinite(out) & (prev_age <= self.max_age)
            out[fill] = prev[fill]
            age[fill] = prev_age[fill]
        self._grid, self._age, self._odom, self._key = out, age, o, key
        return out
