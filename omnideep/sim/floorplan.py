"""The 2D layout of a building: rectangular regions (rooms, corridors, halls) and doors.

A :class:`FloorPlan` is pure geometry, with no meshes: :mod:`omnideep.sim.building` turns
it into walls, doors, furniture and maps. Regions are axis-aligned rectangles measured
between wall centre lines (a wall of thickness ``t`` is centred on every boundary, so a
region's clear width is its width minus ``t``); they tile the building without overlap.
Region pairs in :attr:`FloorPlan.open_pairs` (corridor-corridor junctions, corridor-hall)
share their boundary without a wall; every other shared boundary is a wall, pierced where
a :class:`DoorSlot` sits.

The generator lays out a *spine*: a long main corridor along ``x`` with a band of rooms on
its north side (and, with ``second_side_prob``, on its south side), a branch corridor
leaving it northwards at a T junction (``junction_prob``) with rooms on both sides beyond
the north band, and a hall (open space, ``hall_prob``) at the corridor's east end. Every
room has a main door to its corridor; rooms of the same band may share connecting doors.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from omnideep.classes import PLACE

if TYPE_CHECKING:
    from omnideep.sim.building import BuildingConfig

__all__ = ["Region", "DoorSlot", "FloorPlan", "plan_floor", "shared_edge"]

ROOM, CORRIDOR, OPEN_SPACE = PLACE.index("room"), PLACE.index("corridor"), PLACE.index("open_space")

_DOOR_CLEARANCE = 0.35  # metres between a door opening and the nearest wall corner
_JAMB = 0.05  # metres: width of a door frame's jamb, along the wall
_MIN_ROOM = 2.4  # metres: narrower leftovers of a band are merged into a neighbour


@dataclass(frozen=True)
class Region:
    """An axis-aligned rectangle of the layout (wall centre lines), metres.

    Attributes:
        kind: its place id (:data:`omnideep.classes.PLACE`).
        x0, y0, x1, y1: lower-left and upper-right corners.
        corridor: for a room, the index of the region its main door opens onto; else -1.
    """

    kind: int
    x0: float
    y0: float
    x1: float
    y1: float
    corridor: int = -1

    @property
    def width(self) -> float:
        return self.x1 - self.x0

    @property
    def height(self) -> float:
        return self.y1 - self.y0


@dataclass(frozen=True)
class DoorSlot:
    """A door in a wall between two regions.

    Attributes:
        outer: the region the door is entered from (a corridor for a main door).
        inner: the region its leaf swings into.
        x, y: centre of the opening on the wall's centre line, metres.
        axis: 0 if the wall runs along ``x`` (the door's normal is along ``y``), 1 if it runs
            along ``y``.
        normal: +1 or -1, the sign of the normal (along the other axis) from outer to inner.
        width: clear width of the opening between the jambs, metres.
        hinge: +1 or -1, the side (along the wall) of the hinge jamb.
        main: True for a room's main door (it is always open, so every room is reachable).
    """

    outer: int
    inner: int
    x: float
    y: float
    axis: int
    normal: int
    width: float
    hinge: int
    main: bool

    @property
    def yaw(self) -> float:
        """Direction of the normal from outer to inner, radians (world frame)."""
        if self.axis == 0:
            return float(np.pi / 2 if self.normal > 0 else -np.pi / 2)
        return 0.0 if self.normal > 0 else float(np.pi)

    @property
    def gap(self) -> float:
        """Width of the hole in the wall (opening plus both jambs), metres."""
        return self.width + 2 * _JAMB


@dataclass(frozen=True)
class FloorPlan:
    """A building's layout.

    Attributes:
        regions: the rectangles; a room's ``corridor`` indexes this tuple.
        open_pairs: index pairs ``(a, b)``, ``a < b``, of regions joined without a wall.
        doors: the doors.
        wall_thickness: metres.
        extent: ``(width, height)`` of the footprint including the outer walls, metres
            (regions lie in ``[t, width - t] x [t, height - t]``).
    """

    regions: tuple[Region, ...]
    open_pairs: frozenset[tuple[int, int]]
    doors: tuple[DoorSlot, ...]
    wall_thickness: float
    extent: tuple[float, float]

    def is_open(self, a: int, b: int) -> bool:
        return (min(a, b), max(a, b)) in self.open_pairs


def _split(
    lo: float, hi: float, widths: tuple[float, float], rng: np.random.Generator
) -> list[tuple[float, float]]:
    """Cut ``[lo, hi]`` into rooms of widths drawn from ``widths`` (rescaled to fit)."""
    length = hi - lo
    if length < _MIN_ROOM:
        return []
    cuts = [lo]
    while hi - cuts[-1] > widths[1]:
        cuts.append(cuts[-1] + rng.uniform(*widths))
    if hi - cuts[-1] < _MIN_ROOM and len(cuts) > 1:
        cuts.pop()
    cuts.append(hi)
    return list(zip(cuts[:-1], cuts[1:], strict=True))


def plan_floor(config: BuildingConfig, rng: np.random.Generator) -> FloorPlan:
    """Draw a layout (see the module docstring) from ``config`` with ``rng``."""
    t = config.wall_thickness
    regions: list[Region] = []
    open_pairs: set[tuple[int, int]] = set()

    def add(kind: int, x0: float, y0: float, x1: float, y1: float, corridor: int = -1) -> int:
        regions.append(Region(kind, x0, y0, x1, y1, corridor))
        return len(regions) - 1

    # 1. main corridor along x; bands of rooms north (and south) of it
    w0 = rng.uniform(*config.corridor_width) + t
    length = rng.uniform(*config.corridor_length)
    c0 = add(CORRIDOR, 0.0, 0.0, length, w0)
    dn = rng.uniform(*config.room_depth)
    south = rng.random() < config.second_side_prob
    ds = rng.uniform(*config.room_depth)

    # 2. branch corridor at a T junction, crossing the north band
    branch = -1
    junction = (
        rng.random() < config.junction_prob
        and length >= 2 * _MIN_ROOM + config.corridor_width[1] + t
    )
    north_spans = [(0.0, length)]
    if junction:
        w1 = rng.uniform(*config.corridor_width) + t
        xj = rng.uniform(
            max(_MIN_ROOM, 0.35 * length), min(length - _MIN_ROOM - w1, 0.65 * length - w1 / 2)
        )
        lb = max(dn, rng.uniform(*config.junction_length))
        branch = add(CORRIDOR, xj, w0, xj + w1, w0 + lb)
        open_pairs.add((c0, branch))
        north_spans = [(0.0, xj), (xj + w1, length)]
        # rooms on both sides of the branch beyond the north band
        y_lo, y_hi = w0 + dn, w0 + lb
        dw = min(rng.uniform(*config.room_depth), xj)
        de = min(rng.uniform(*config.room_depth), length - (xj + w1))
        for x0, x1 in ((xj - dw, xj), (xj + w1, xj + w1 + de)):
            if x1 - x0 >= _MIN_ROOM:
                for a, b in _split(y_lo, y_hi, config.room_width, rng):
                    add(ROOM, x0, a, x1, b, corridor=branch)
    for a, b in north_spans:
        for x0, x1 in _split(a, b, config.room_width, rng):
            add(ROOM, x0, w0, x1, w0 + dn, corridor=c0)
    if south:
        for x0, x1 in _split(0.0, length, config.room_width, rng):
            add(ROOM, x0, -ds, x1, 0.0, corridor=c0)

    # 3. a hall at the east end of the main corridor, joined without a wall
    if rng.random() < config.hall_prob:
        hx, hy = rng.uniform(*config.hall_size), rng.uniform(*config.hall_size)
        y0 = w0 / 2 - hy / 2 + rng.uniform(-0.25, 0.25) * (hy - w0)
        hall = add(OPEN_SPACE, length, y0, length + hx, y0 + hy)
        open_pairs.add((c0, hall))

    # 4. translate so that the outer walls start at the origin
    xmin = min(r.x0 for r in regions)
    ymin = min(r.y0 for r in regions)
    dx, dy = t - xmin, t - ymin
    regions = [
        Region(r.kind, r.x0 + dx, r.y0 + dy, r.x1 + dx, r.y1 + dy, r.corridor) for r in regions
    ]
    extent = (max(r.x1 for r in regions) + t, max(r.y1 for r in regions) + t)

    # 5. doors: a main door per room onto its corridor, connecting doors between rooms
    doors: list[DoorSlot] = []
    for k, room in enumerate(regions):
        if room.kind != ROOM:
            continue
        door = _door_between(regions, room.corridor, k, config, rng, main=True)
        if door is None:
            continue
        doors.append(door)
        # wide rooms may have a second door onto the corridor (its state is drawn)
        if rng.random() < config.extra_door_prob:
            second = _door_between(regions, room.corridor, k, config, rng, main=False)
            if (
                second is not None
                and abs(second.x - door.x) + abs(second.y - door.y)
                > (door.gap + second.gap) / 2 + 0.6
            ):
                doors.append(second)
    for a in range(len(regions)):
        for b in range(a + 1, len(regions)):
            ra, rb = regions[a], regions[b]
            if ra.kind == ROOM and rb.kind == ROOM and rng.random() < config.extra_door_prob:
                door = _door_between(regions, a, b, config, rng, main=False)
                if door is not None:
                    doors.append(door)
    return FloorPlan(tuple(regions), frozenset(open_pairs), tuple(doors), t, extent)


def shared_edge(a: Region, b: Region) -> tuple[int, float, float, float, int] | None:
    """The boundary segment two regions share: (axis, line coordinate, lo, hi, normal a->b)."""
    eps = 1e-6
    for axis, (a_lo, a_hi, b_lo, b_hi, s_lo, s_hi, t_lo, t_hi) in enumerate(
        (
            (a.y0, a.y1, b.y0, b.y1, a.x0, a.x1, b.x0, b.x1),  # wall along x: shared y line
            (a.x0, a.x1, b.x0, b.x1, a.y0, a.y1, b.y0, b.y1),  # wall along y: shared x line
        )
    ):
        lo, hi = max(s_lo, t_lo), min(s_hi, t_hi)
        if hi - lo <= eps:
            continue
        if abs(a_hi - b_lo) < eps:
            return axis, a_hi, lo, hi, +1
        if abs(b_hi - a_lo) < eps:
            return axis, a_lo, lo, hi, -1
    return None


def _door_between(
    regions: list[Region],
    outer: int,
    inner: int,
    config: BuildingConfig,
    rng: np.random.Generator,
    *,
    main: bool,
) -> DoorSlot | None:
    """A door on the shared edge of two regions, clear of the corners; None if none fits."""
    edge = shared_edge(regions[outer], regions[inner])
    if edge is None:
        return None
    axis, line, lo, hi, normal = edge
    width = rng.uniform(*config.door_width)
    half = width / 2 + _JAMB + config.wall_thickness / 2 + _DOOR_CLEARANCE
    if hi - lo < 2 * half:
        width = hi - lo - 2 * (half - width / 2)
        if width < config.door_width[0] - 0.05:
            return None
        half = width / 2 + _JAMB + config.wall_thickness / 2 + _DOOR_CLEARANCE
    s = rng.uniform(lo + half, hi - half)
    x, y = (s, line) if axis == 0 else (line, s)
    return DoorSlot(outer, inner, x, y, axis, normal, width, int(rng.choice((-1, 1))), main)
