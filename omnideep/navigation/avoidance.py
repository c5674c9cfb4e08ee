"""Obstacle avoidance in the frontal sector (thesis 7.6.3, eq. 7.6.8).

The avoidance region ``R`` is the frontal sector of aperture ``psi`` (``|azimuth| <= psi / 2``)
out to the activation distance ``d_a``, on the bird's-eye free-space grid (robot frame),
narrowed to the strip the robot sweeps (``|y| <= path_half_width``), so that walls beside a
corridor and door posts beside the path do not trigger it.
Cells nearer than ``min_range`` (the footprint) are left out; unknown (``NaN``) cells are
never obstacles: the floor around the robot lies in the omni camera's blind disc (its own
reflection; 0.57 m for the default rig at 1.1 m with 27.5 deg from the nadir), which the
arbiter fills from earlier frames (:class:`omnideep.navigation.perception.FreeSpaceMemory`).
A cell is an obstacle when its free probability is below ``free_threshold``.

Steps per frame:

1. **perceive**: the run ``d(theta)`` the strip the robot sweeps (footprint plus a margin,
   ``path_half_width`` each side) is clear along heading ``theta`` (:func:`clear_runs`), for
   the heading the active behavior steers to (``desired``) and for candidate headings every
   ``heading_step`` within ``max_heading``; the behavior keeps control while
   ``d(desired) >= d_a``;
2. **latch**: on activation the turn direction ``sign(w_o)`` is the side of ``desired`` whose
   nearest clear heading (``d >= d_a``) is nearer; it is memorised for the whole manoeuvre
   and released after ``release_frames`` consecutive clear frames (an obstacle reappearing
   sooner is avoided on the same side, so the robot does not oscillate between two turns);
3. **act**: steer to ``theta*``, the clear heading on the latched side nearest ``desired``::

       v = v_a min(d(0), d_a) / d_a      (0 when d(0) < stop_distance or |theta*| >
                                          max_drive_heading: turn in place)
       w = clip(k_heading theta*, -w_a, w_a)

Departure from the thesis (7.6.8, ``w = sign(w_o) w_a sin(phi_obst)`` while an obstacle is in
the frontal sector): with the thesis's law the robot turns away only until the obstacle
leaves the sector, the active behavior (corridor centering) then turns it straight back, and
the two alternate until the robot is wedged beside the obstacle (the default building's
corridor box, docs/navigation.md). Steering to the nearest clear heading of the swept strip
passes the obstacle instead; the frontal sector ``R`` (:func:`closest_obstacle`) still names
the obstacle in the status reports, and the latch and ``v`` proportional to the clear
distance are the thesis's.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.navigation.command import DEFAULT_LIMITS, Command, RobotLimits, saturate
from omnideep.navigation.perception import birdseye_xy

__all__ = [
    "AvoidanceConfig",
    "FrontalObstacle",
    "frontal_sector",
    "closest_obstacle",
    "clear_runs",
    "with_laser_obstacles",
    "ObstacleAvoidance",
]


@dataclass(frozen=True)
class AvoidanceConfig:
    """Parameters of obstacle avoidance.

    Attributes:
        aperture: sector aperture ``psi``, radians.
        activation_distance: ``d_a``, metres (thesis: 1 m).
        min_range: cells nearer than this are ignored (the robot's own footprint), metres.
        free_threshold: free probability below which a cell is an obstacle.
        v_a: avoidance forward speed at ``d_m = d_a``, m/s.
        w_a: avoidance turn rate, rad/s.
        stop_distance: an obstacle nearer than this stops forward motion, metres.
        release_frames: consecutive clear frames that end a manoeuvre (and its latch).
        min_cells: an obstacle needs at least this many cells in ``R`` (rejects single-cell noise).
        path_half_width: half-width of the swept strip, metres (the footprint radius
            0.26 m plus a margin: the bird's-eye view places an overhang (a chair's seat, a
            plant's foliage) beyond its true edge, so the margin is wide).
        near_half_width: the strip's half-width at the robot, widening to
            ``path_half_width`` at ``taper`` metres ahead (:func:`clear_runs`), metres.
        taper: see ``near_half_width``, metres.
        ignore_within: obstacle cells this near the robot's centre (inside its 0.26 m
            footprint) are ignored as noise, metres.
        narrow_half_width: the strip's half-width while a stage threads a narrow passage
            (a stage with ``narrow = True``: door passing in the doorway; a 0.9 m door
            leaves 0.17 m either side of the centre line), metres.
        squeeze_heading: when no heading within ``max_drive_heading`` clears the wide strip
            but one within this of the desired heading clears the narrow strip, the
            manoeuvre checks the narrow strip (squeezes past), radians.
        heading_step: spacing of the candidate headings, radians.
        max_heading: candidate headings lie within this of straight ahead, radians.
        max_drive_heading: steering to a heading farther off than this turns in place, radians.
        k_heading: turn-rate gain on the clear heading, 1/s.
        line_cells: obstacle cells that block a strip (rejects single-cell noise).
    """

    aperture: float = math.radians(70.0)
    activation_distance: float = 1.0
    min_range: float = 0.3
    free_threshold: float = 0.5
    v_a: float = 0.25
    w_a: float = 0.7
    stop_distance: float = 0.5
    release_frames: int = 3
    min_cells: int = 3
    path_half_width: float = 0.42
    near_half_width: float = 0.30
    taper: float = 0.5
    ignore_within: float = 0.22
    narrow_half_width: float = 0.28
    squeeze_heading: float = math.radians(45.0)
    heading_step: float = math.radians(5.0)
    max_heading: float = math.radians(150.0)
    max_drive_heading: float = math.radians(60.0)
    k_heading: float = 1.5
    line_cells: int = 2

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "aperture": 0 < self.aperture < math.pi,
                "activation_distance": self.activation_distance > self.min_range,
                "min_range": self.min_range >= 0,
                "free_threshold": 0 < self.free_threshold < 1,
                "v_a": self.v_a >= 0,
                "w_a": self.w_a > 0,
                "stop_distance": self.stop_distance >= 0,
                "release_frames": self.release_frames >= 1,
                "min_cells": self.min_cells >= 1,
                "path_half_width": self.path_half_width > 0,
                "narrow_half_width": 0 < self.narrow_half_width <= self.path_half_width,
                "near_half_width": 0 < self.near_half_width <= self.path_half_width,
                "taper": self.taper > 0,
                "ignore_within": 0 <= self.ignore_within < self.near_half_width,
                "squeeze_heading": 0 <= self.squeeze_heading <= math.pi,
                "heading_step": 0 < self.heading_step <= math.pi / 4,
                "max_heading": 0 < self.max_heading <= math.pi,
                "max_drive_heading": 0 < self.max_drive_heading <= math.pi / 2,
                "k_heading": self.k_heading > 0,
                "line_cells": self.line_cells >= 1,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "avoidance") -> AvoidanceConfig:
        return config_from_dict(cls, data, source=source)


@dataclass(frozen=True)
class FrontalObstacle:
    """The closest obstacle in the avoidance region.

    Attributes:
        distance: ``d_m``, metres from the robot centre.
        azimuth: radians, 0 ahead, left positive.
        cells: obstacle cells in the region.
    """

    distance: float
    azimuth: float
    cells: int


def frontal_sector(
    shape: tuple[int, int],
    resolution: float,
    *,
    aperture: float,
    max_range: float,
    min_range: float = 0.0,
    half_width: float = np.inf,
) -> np.ndarray:
    """``(H_b, W_b)`` bool mask of the frontal sector ``|azimuth| <= aperture / 2``,
    ``min_range <= r <= max_range`` and ``|y| <= half_width`` (metres) on a bird's-eye grid."""
    x, y = birdseye_xy(shape, resolution)
    r = np.hypot(x, y)
    return (
        (np.abs(np.arctan2(y, x)) <= aperture / 2)
        & (r <= max_range)
        & (r >= min_range)
        & (np.abs(y) <= half_width)
    )


def closest_obstacle(
    free: np.ndarray, resolution: float, config: AvoidanceConfig = AvoidanceConfig()
) -> FrontalObstacle | None:
    """The closest obstacle cell in the avoidance region ``R``, or None when ``R`` is clear.

    Unknown (``NaN``) cells are not obstacles (the safety supervisor handles an unknown front).

    Args:
        free: ``(H_b, W_b)`` free probability.
        resolution: metres per cell.
        config: the region and threshold.
    """
    f = np.asarray(free, np.float64)
    if f.ndim != 2:
        raise ValueError(f"free must be a (H_b, W_b) grid, got shape {f.shape}")
    region = frontal_sector(
        f.shape,
        resolution,
        aperture=config.aperture,
        max_range=config.activation_distance,
        min_range=config.min_range,
        half_width=config.path_half_width,
    )
    with np.errstate(invalid="ignore"):
        hit = region & np.isfinite(f) & (f < config.free_threshold)
    n = int(hit.sum())
    if n < config.min_cells:
        return None
    x, y = birdseye_xy(f.shape, resolution)
    r = np.where(hit, np.hypot(x, y), np.inf)
    k = np.unravel_index(int(np.argmin(r)), r.shape)
    return FrontalObstacle(float(r[k]), float(math.atan2(y[k], x[k])), n)


def clear_runs(
    free: np.ndarray,
    resolution: float,
    headings: np.ndarray,
    *,
    half_width: float,
    max_range: float,
    near_half_width: float | None = None,
    taper: float = 0.5,
    ignore_within: float = 0.0,
    free_threshold: float = 0.5,
    min_cells: int = 1,
) -> np.ndarray:
    """How far the strip the robot sweeps is clear along each heading, metres.

    The strip along heading ``theta`` starts at the robot's centre and is ``2 half_width``
    wide (narrower at the robot, ``near_half_width``): an obstacle cell (free probability below ``free_threshold``; unknown cells are not)
    at forward distance ``f >= 0`` and lateral offset ``|l| <= half_width`` in the heading's
    frame blocks it at ``f``. A cell beside the robot nearer than ``near_half_width`` blocks
    every heading towards its side at once.

    Args:
        free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
        resolution: metres per cell.
        headings: ``(K,)`` robot-frame headings, radians (0 ahead, left positive).
        half_width: half the strip's width (footprint radius plus a margin), metres.
        max_range: the run is capped here, metres.
        near_half_width: the strip's half-width at the robot (None: ``half_width``); it
            widens linearly to ``half_width`` at ``taper`` metres ahead, so an obstacle
            the robot is passing, beside it, does not block the way on (metres).
        taper: see ``near_half_width``, metres.
        ignore_within: cells nearer the robot's centre than this are ignored: inside the
            footprint they are perception noise (or remembered noise), not obstacles, metres.
        free_threshold: see above.
        min_cells: a strip with fewer obstacle cells counts as clear (single-cell noise).

    Returns:
        ``(K,)`` forward distance to the nearest blocking cell, ``max_range`` when none.
    """
    f = np.asarray(free, np.float64)
    x, y = birdseye_xy(f.shape, resolution)
    with np.errstate(invalid="ignore"):
        r = np.hypot(x, y)
        hit = (
            np.isfinite(f)
            & (f < free_threshold)
            & (r <= max_range + half_width)
            & (r >= ignore_within)
        )
    h = np.asarray(headings, np.float64).reshape(-1, 1)
    if not hit.any():
        return np.full(h.shape[0], float(max_range))
    ox, oy = x[hit][None, :], y[hit][None, :]
    fwd = ox * np.cos(h) + oy * np.sin(h)
    lat = -ox * np.sin(h) + oy * np.cos(h)
    near = half_width if near_half_width is None else near_half_width
    limit = near + (half_width - near) * np.clip(fwd / max(taper, 1e-9), 0.0, 1.0)
    inside = (np.abs(lat) <= limit) & (fwd >= 0.0) & (fwd <= max_range)
    run = np.where(inside, fwd, np.inf).min(axis=1)
    run = np.where(inside.sum(axis=1) >= min_cells, run, np.inf)
    return np.minimum(run, max_range)


def with_laser_obstacles(
    free: np.ndarray,
    resolution: float,
    ranges: np.ndarray,
    azimuths: np.ndarray,
    *,
    mount_x: float = 0.0,
    max_range: float = math.inf,
    inflate: float = 0.08,
    gaps: np.ndarray | None = None,
    gap_inflate: float | None = None,
) -> np.ndarray:
    """The bird's-eye grid with the laser's hits, grown by ``inflate``, marked as obstacles
    (free probability 0), and optionally segments between them (the gaps between furniture
    legs, :func:`omnideep.navigation.legs.leg_gaps`).

    The floor-only bird's-eye view places an overhang (a plant's foliage, a chair's seat)
    beyond its true edge, and not at all once it is in the camera's blind disc; the scan
    (0.3 m above the floor) sees the pot or the legs underneath where they are.

    Args:
        free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
        resolution: metres per cell.
        ranges: ``(N,)`` laser ranges, metres.
        azimuths: ``(N,)`` beam azimuths, robot frame, radians.
        mount_x: the scanner's position on the robot's ``x`` axis, metres.
        max_range: readings at or beyond this are no hit, metres.
        inflate: each hit marks the cells within this distance, metres (what overhangs the
            scan plane: a plant's foliage beyond its pot).
        gaps: ``(G, 2, 2)`` robot-frame segment end points, metres, marked as the hits are.
        gap_inflate: the gaps are grown by this, metres (None: ``inflate``).

    Returns:
        ``(H_b, W_b)`` float32 grid (a new array).
    """
    out = np.array(free, np.float32, copy=True)
    r = np.asarray(ranges, np.float64)
    a = np.asarray(azimuths, np.float64)
    if r.shape != a.shape:
        raise ValueError(f"laser ranges {r.shape} and azimuths {a.shape} must have the same shape")
    hit = np.isfinite(r) & (r < max_range - 1e-6)
    _mark(out, mount_x + r[hit] * np.cos(a[hit]), r[hit] * np.sin(a[hit]), resolution, inflate)
    if gaps is not None and len(gaps):
        g = np.asarray(gaps, np.float64).reshape(-1, 2, 2)
        n = int(np.ceil(np.hypot(*(g[:, 1] - g[:, 0]).T).max() / (0.5 * resolution))) + 1
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = (g[:, :1] + t * (g[:, 1:] - g[:, :1])).reshape(-1, 2)
        _mark(out, pts[:, 0], pts[:, 1], resolution, inflate if gap_inflate is None else gap_inflate)
    return out


def _mark(out: np.ndarray, px: np.ndarray, py: np.ndarray, resolution: float, inflate: float) -> None:
    """Set the cells of ``out`` within ``inflate`` of the robot-frame points ``(px, py)`` to 0."""
    rows, cols = out.shape
    row = np.rint((rows - 1) / 2.0 - px / resolution).astype(np.int64)
    col = np.rint((cols - 1) / 2.0 - py / resolution).astype(np.int64)
    k = int(math.floor(inflate / resolution + 1e-9))
    dr, dc = np.mgrid[-k : k + 1, -k : k + 1]
    disc = np.hypot(dr, dc) * resolution <= inflate + 1e-9
    row = (row[:, None] + dr[disc][None, :]).ravel()
    col = (col[:, None] + dc[disc][None, :]).ravel()
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    out[row[inside], col[inside]] = 0.0


def _candidate_headings(config: AvoidanceConfig, desired: float) -> np.ndarray:
    """``(K,)`` the desired heading first, then every ``heading_step`` within ``max_heading``."""
    grid = np.arange(-config.max_heading, config.max_heading + 1e-9, config.heading_step)
    return np.concatenate([[desired], grid])


class ObstacleAvoidance:
    """The always-active avoidance behavior: steer to the nearest clear heading, latched side.

    Args:
        config: parameters.
        limits: velocity limits.
    """

    name = "obstacle avoidance"

    def __init__(
        self, config: AvoidanceConfig = AvoidanceConfig(), limits: RobotLimits = DEFAULT_LIMITS
    ) -> None:
        self.config = config
        self.limits = limits
        self.turn_sign = 0  # sign(w_o): 0 while inactive
        self._clear = 0
        self.obstacle: FrontalObstacle | None = None
        self.heading: float | None = None  # the clear heading steered to, robot frame
        self.squeezing = False  # the manoeuvre checks the narrow strip (step 2a)

    @property
    def active(self) -> bool:
        """Whether a manoeuvre is under way."""
        return self.turn_sign != 0

    def reset(self) -> None:
        """Forget the manoeuvre and its latch."""
        self.turn_sign = 0
        self._clear = 0
        self.obstacle = None
        self.heading = None
        self.squeezing = False

    def step(
        self, free: np.ndarray, resolution: float, desired: float = 0.0, *, narrow: bool = False
    ) -> Command | None:
        """The avoidance command for this frame, or None when the behavior is inactive.

        Args:
            free: ``(H_b, W_b)`` free probability, ``NaN`` unknown.
            resolution: metres per cell.
            desired: the heading the active behavior steers to, robot frame, radians
                (0: straight on).
            narrow: check the narrow strip (``narrow_half_width``): threading a doorway.
        """
        c = self.config
        f = np.asarray(free, np.float64)
        if f.ndim != 2:
            raise ValueError(f"free must be a (H_b, W_b) grid, got shape {f.shape}")
        desired = float(np.clip(desired, -c.max_heading, c.max_heading))
        half_width = c.narrow_half_width if narrow or self.squeezing else c.path_half_width

        # Step 1: perceive: the clear run of the swept strip along every candidate heading.
        def runs_along(headings: np.ndarray, width: float) -> np.ndarray:
            return clear_runs(
                f,
                resolution,
                headings,
                half_width=width,
                near_half_width=min(c.near_half_width, width),
                taper=c.taper,
                ignore_within=c.ignore_within,
                max_range=c.activation_distance,
                free_threshold=c.free_threshold,
                min_cells=c.line_cells,
            )

        headings = _candidate_headings(c, desired)
        runs = runs_along(headings, half_width)
        drivable = np.abs(headings) <= c.max_drive_heading
        if (
            not self.active
            and half_width > c.narrow_half_width
            and runs[0] < c.activation_distance
            and not (drivable & (runs >= c.activation_distance)).any()
        ):
            # Step 2a: squeeze: no heading the robot can drive along clears the wide strip (a
            # box in a corridor can leave less than the wide strip's 0.84 m beside it). If
            # the narrow strip passes near the desired heading, the whole manoeuvre checks
            # the narrow strip, as threading a doorway does.
            near_way = drivable & (np.abs(headings - desired) <= c.squeeze_heading)
            narrow_runs = runs_along(headings, c.narrow_half_width)
            if (near_way & (narrow_runs >= c.activation_distance)).any():
                self.squeezing = True
                half_width, runs = c.narrow_half_width, narrow_runs
        wanted = runs[0]  # headings[0] is the desired one
        if wanted >= c.activation_distance:
            self.obstacle = None
            if not self.active:
                if self.squeezing:
                    # The desired heading clears the narrow strip: squeeze along it.
                    self.turn_sign = 1 if desired >= 0 else -1
                    self.heading = desired
                    return self._act(runs_along(np.zeros(1), half_width)[0])
                return None
            # Clear: the active behavior drives again; the latch holds for release_frames.
            self._clear += 1
            if self._clear >= c.release_frames:
                self.reset()
            return None
        self._clear = 0
        obstacle = closest_obstacle(f, resolution, c)
        self.obstacle = FrontalObstacle(
            float(wanted),
            obstacle.azimuth if obstacle is not None else desired,
            obstacle.cells if obstacle is not None else 0,
        )
        # Step 2: latch: the side of the desired heading to turn to, kept for the manoeuvre.
        offsets = headings - desired
        ok = runs >= c.activation_distance
        if not self.active:
            if ok.any():
                best = int(np.argmin(np.where(ok, np.abs(offsets), np.inf)))
                self.turn_sign = 1 if offsets[best] > 0 else -1
            else:
                self.turn_sign = -1 if self.obstacle.azimuth > 0 else 1
        side = np.sign(offsets) == self.turn_sign
        pick = ok & side
        if pick.any():
            best = int(np.argmin(np.where(pick, np.abs(offsets), np.inf)))
            self.heading = float(headings[best])
        else:
            # Nothing clear on the latched side: turn in place towards it.
            self.heading = float(self.turn_sign * c.max_heading)
        return self._act(float(runs_along(np.zeros(1), half_width)[0]))

    def _act(self, ahead: float) -> Command:
        """Step 3: turn towards the clear heading; forward only as the run ``ahead`` allows."""
        c = self.config
        v = (
            0.0
            if ahead < c.stop_distance or abs(self.heading) > c.max_drive_heading
            else c.v_a * min(ahead, c.activation_distance) / c.activation_distance
        )
        w = float(np.clip(c.k_heading * self.heading, -c.w_a, c.w_a))
        return saturate(v, w, self.limits)
