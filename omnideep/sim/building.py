"""Procedural indoor buildings: walls with door openings, doors, clutter, lights and maps.

:func:`generate_building` turns a :class:`BuildingConfig`, a seed and an appearance style into
a :class:`Building`: every triangle of the world (for :class:`omnideep.sim.scene.Scene`) plus
the rasters and lists the simulator, the trajectory generator and the labels need.

Steps (each from its own random stream, so changing one leaves the others alone):

1. **layout** (:func:`omnideep.sim.floorplan.plan_floor`): rooms, corridors with a junction,
   a hall, doors;
2. **structure**: floor and ceiling per region; walls are boxes of thickness
   ``wall_thickness`` centred on region boundaries, pierced by door openings (a gap with a
   lintel above), each face carrying the material of the region it faces; door frames
   (jambs and a header) and door leaves (open, ajar or closed, hinged on the inner face);
3. **lights**: ceiling panels on a grid per region (some rooms are dim: lights off);
4. **clutter** (:mod:`omnideep.sim.furniture`): along walls and in rooms, never in the
   swing or approach of a door nor in a junction, each piece kept only if a robot disc
   (:data:`ROBOT_CLEARANCE`) still links every door and junction of its region;
5. **wall objects**: posters, boards and door placards;
6. **maps**: region, place and free rasters and waypoints.

Semantics: walls, door frames, **doors** (leaves), pillars, boards and posters are
``vertical`` (the thesis's vertical class holds walls, doors and boards); furniture, plants,
people, boxes and bins are ``clutter``; floors are ``floor`` and ceilings and light panels
``ceiling``. Object ids: 0 is structure (walls, frames, floor, ceiling, pillars, lights);
door leaves are ``1..K`` (``doors[:, 0]``); furniture and wall objects follow.

Map conventions (docs/CONVENTIONS.md): rasters are indexed ``[j, i]``, column ``i`` covering
``x0 + i * res .. x0 + (i + 1) * res`` and row ``j`` counted from the bottom (``y`` grows
with ``j``); ``map_origin`` is the lower-left corner.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
from scipy import ndimage

from omnideep.classes import DOOR_STATE, PLACE, SEMANTIC
from omnideep.sim import furniture as fu
from omnideep.sim.appearance import Material, MaterialTable, Surface, get_style
from omnideep.sim.floorplan import (
    CORRIDOR,
    OPEN_SPACE,
    ROOM,
    DoorSlot,
    FloorPlan,
    plan_floor,
    shared_edge,
)
from omnideep.sim.scene import MeshPart, Scene, box_part

__all__ = ["BuildingConfig", "Building", "generate_building", "ROBOT_CLEARANCE", "DOORWAY_RADIUS"]

FLOOR, VERTICAL, CLUTTER, CEILING = (
    SEMANTIC.index(n) for n in ("floor", "vertical", "clutter", "ceiling")
)
DOORWAY = PLACE.index("doorway")
CLOSED, AJAR, OPEN = (DOOR_STATE.index(n) for n in ("closed", "ajar", "open"))

#: Radius of the disc (metres) that must pass between clutter: 0.8 m clear passages, the
#: clear width accessibility rules ask of a route, and what the Pioneer's 0.52 m needs with
#: the margin its obstacle avoidance keeps (0.30 m until generator 0.4: 0.6 m gaps beside a
#: box in a corridor, which the robot could not pass and circled in front of).
ROBOT_CLEARANCE = 0.40
#: Cells within this distance (metres) of a door opening are labelled ``doorway``.
DOORWAY_RADIUS = 0.6

_JAMB = 0.05  # metres, door frame jamb width along the wall (floorplan's gap = width + 2 jambs)
_FRAME_DEPTH = 0.02  # metres a frame protrudes from each wall face
_LEAF = 0.04  # metres, door leaf thickness
_HEADER = 0.05  # metres, door frame header height
_OPEN_DEG = (85.0, 110.0)  # opening of an open door, degrees
_AJAR_DEG = (15.0, 50.0)  # opening of an ajar door, degrees
_KEEPOUT_SIDE = 0.3  # metres of keep-out beyond a door's swing on each side of the wall
_JUNCTION_KEEPOUT = 1.2  # metres of keep-out on each side of a junction / hall opening
_PANEL = 0.03  # metres, light panel thickness
_WALL_GAP = 0.03  # metres between a wall and the back of the furniture against it


@dataclass(frozen=True)
class BuildingConfig:
    """How to draw a building. Lengths in metres; ``(lo, hi)`` ranges are drawn uniformly;
    probabilities in [0, 1].

    Attributes:
        corridor_width: clear (wall-to-wall) corridor width.
        corridor_length: length of the main corridor.
        room_width: room size along its corridor (between wall centre lines).
        room_depth: room size away from its corridor.
        second_side_prob: chance of a band of rooms on the main corridor's second side.
        junction_prob: chance of a branch corridor at a T junction.
        junction_length: length of the branch corridor.
        hall_prob: chance of a hall (open space) at the main corridor's end.
        hall_size: hall side lengths (keep the low end above 6 m + a wall).
        door_width: clear width of a door opening.
        door_height: height of a door opening.
        extra_door_prob: chance of a connecting door between two adjacent rooms.
        door_state_probs: (closed, ajar, open) probabilities of connecting doors; a room's
            main door is always open, so every room is reachable.
        wall_thickness: wall thickness.
        ceiling_height: floor-to-ceiling height.
        clutter_density: scales how much furniture stands along walls (0 = none).
        people_prob: chance of people standing in a region.
        poster_density: posters and boards per metre of wall.
        light_spacing: spacing of ceiling lights.
        dim_room_prob: chance that a room's lights are off.
        map_resolution: metres per cell of the rasters.
    """

    corridor_width: tuple[float, float] = (1.6, 2.6)
    corridor_length: tuple[float, float] = (16.0, 22.0)
    room_width: tuple[float, float] = (3.2, 5.0)
    room_depth: tuple[float, float] = (3.6, 5.5)
    second_side_prob: float = 1.0
    junction_prob: float = 1.0
    junction_length: tuple[float, float] = (8.0, 12.0)
    hall_prob: float = 1.0
    hall_size: tuple[float, float] = (7.0, 10.0)
    door_width: tuple[float, float] = (0.9, 1.1)
    door_height: tuple[float, float] = (2.0, 2.15)
    extra_door_prob: float = 0.35
    door_state_probs: tuple[float, float, float] = (0.4, 0.3, 0.3)
    wall_thickness: float = 0.15
    ceiling_height: tuple[float, float] = (2.6, 3.2)
    clutter_density: float = 1.0
    people_prob: float = 0.3
    poster_density: float = 0.25
    light_spacing: float = 2.6
    dim_room_prob: float = 0.15
    map_resolution: float = 0.05

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, tuple):
                if any(not math.isfinite(x) for x in v):
                    raise ValueError(f"BuildingConfig.{f.name} must be finite, got {v}")
                if len(v) == 2 and v[0] > v[1]:
                    raise ValueError(
                        f"BuildingConfig.{f.name} must be a (lo, hi) range with lo <= hi, got {v}"
                    )
            elif f.name.endswith("_prob") and not 0.0 <= v <= 1.0:
                raise ValueError(
                    f"BuildingConfig.{f.name} must be a probability in [0, 1], got {v}"
                )
        if (
            len(self.door_state_probs) != 3
            or min(self.door_state_probs) < 0
            or sum(self.door_state_probs) <= 0
        ):
            raise ValueError(
                f"BuildingConfig.door_state_probs must be 3 non-negative weights, got {self.door_state_probs}"
            )
        if self.corridor_width[0] < 1.0:
            raise ValueError(
                f"BuildingConfig.corridor_width must start at >= 1.0 m, got {self.corridor_width}"
            )
        if self.room_width[0] < 2.4 or self.room_depth[0] < 2.4:
            raise ValueError("BuildingConfig.room_width and room_depth must start at >= 2.4 m")
        if not 0.05 <= self.wall_thickness <= 0.4:
            raise ValueError(
                f"BuildingConfig.wall_thickness must be in [0.05, 0.4] m, got {self.wall_thickness}"
            )
        if not 0.01 <= self.map_resolution <= 0.2:
            raise ValueError(
                f"BuildingConfig.map_resolution must be in [0.01, 0.2] m, got {self.map_resolution}"
            )
        if self.door_height[1] + _HEADER >= self.ceiling_height[0]:
            raise ValueError(
                "BuildingConfig.door_height must leave room for the frame below ceiling_height"
            )
        for name in ("clutter_density", "poster_density", "light_spacing"):
            if getattr(self, name) < 0:
                raise ValueError(f"BuildingConfig.{name} must be >= 0, got {getattr(self, name)}")
        if self.light_spacing < 1.0:
            raise ValueError(
                f"BuildingConfig.light_spacing must be >= 1.0 m, got {self.light_spacing}"
            )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "building config"
    ) -> BuildingConfig:
        """Build from a (YAML/JSON) mapping; an unknown key raises a ``ValueError`` naming it."""
        from omnideep.config import config_from_dict

        return config_from_dict(cls, data, source=source)

    def to_dict(self) -> dict[str, Any]:
        """A JSON/YAML-ready dict that :meth:`from_dict` reads back."""
        from omnideep.config import config_to_dict

        return config_to_dict(self)

    @classmethod
    def tiny(cls) -> BuildingConfig:
        """A corridor with two or three rooms on one side: no junction, no hall (for tests)."""
        return cls(
            corridor_length=(7.0, 8.5),
            room_width=(3.2, 4.0),
            room_depth=(3.2, 4.0),
            second_side_prob=0.0,
            junction_prob=0.0,
            hall_prob=0.0,
            extra_door_prob=0.5,
            people_prob=0.5,
        )


@dataclass
class Building:
    """A generated building.

    Attributes:
        seed: the seed it was drawn with.
        style: its appearance style (:data:`omnideep.sim.appearance.STYLES`).
        parts: every triangle of the world, grouped by (semantic, object id, material).
        doors: ``(K, 7)`` float32 rows ``(door_id, x, y, yaw, width, opening_rad, state)`` as
            :attr:`omnideep.frame.Frame.doors`: ``door_id`` is the leaf's object id, ``(x, y)``
            the centre of the opening, ``yaw`` its normal (towards the side the leaf swings
            into), ``width`` the clear opening, ``state`` a :data:`DOOR_STATE` id.
        map_origin: world ``(x0, y0)`` of the rasters' lower-left corner, metres.
        map_resolution: metres per cell.
        place_map: ``(rows, cols)`` uint8 :data:`PLACE` ids, 255 outside the building.
        free_map: ``(rows, cols)`` bool, True where the floor is free of walls, doors and
            furniture footprints.
        lights: ``(L, 4)`` float32 ``(x, y, z, intensity)`` of the lit ceiling lights.
        ceiling_height: metres.
        waypoints: ``(P, 3)`` float32 ``(x, y, place_id)``: points a robot disc of
            :data:`ROBOT_CLEARANCE` reaches from the main corridor, in every room, corridor,
            open doorway and hall; all in one connected component of ``free_map``.
        materials: the material table ``MeshPart.material`` indexes.
        plan: the 2D layout.
        region_map: ``(rows, cols)`` int16 index into ``plan.regions``, -1 outside.
    """

    seed: int
    style: str
    parts: list[MeshPart]
    doors: np.ndarray
    map_origin: tuple[float, float]
    map_resolution: float
    place_map: np.ndarray
    free_map: np.ndarray
    lights: np.ndarray
    ceiling_height: float
    waypoints: np.ndarray
    materials: list[Material]
    plan: FloorPlan
    region_map: np.ndarray
    _cache: dict = field(default_factory=dict, repr=False, compare=False)

    def scene(self, nthreads: int = 0) -> Scene:
        """The :class:`Scene` of :attr:`parts`, built once per ``nthreads`` and cached.

        Args:
            nthreads: threads Open3D may use per cast (0 = all cores; benchmarks use 1).
        """
        key = ("scene", nthreads)
        if key not in self._cache:
            self._cache[key] = Scene(self.parts, nthreads=nthreads)
        self._cache["last_scene"] = self._cache[key]
        return self._cache[key]

    def current_scene(self) -> Scene:
        """The scene :meth:`scene` returned last (built with all cores if none yet): what
        :func:`omnideep.sim.appearance.shade` casts its shadow rays through, so that shading
        uses as many threads as the caller's own casts."""
        return self._cache.get("last_scene") or self.scene()

    def _cells(self, xy: np.ndarray, name: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        xy = np.asarray(xy, np.float64)
        if xy.ndim != 2 or xy.shape[1] != 2:
            raise ValueError(f"Building.{name}: xy must be (N, 2) metres, got {xy.shape}")
        i = np.floor((xy[:, 0] - self.map_origin[0]) / self.map_resolution).astype(np.int64)
        j = np.floor((xy[:, 1] - self.map_origin[1]) / self.map_resolution).astype(np.int64)
        rows, cols = self.place_map.shape
        inside = (i >= 0) & (i < cols) & (j >= 0) & (j < rows)
        return np.clip(j, 0, rows - 1), np.clip(i, 0, cols - 1), inside

    def place_at(self, xy: np.ndarray) -> np.ndarray:
        """Place ids at world points.

        Args:
            xy: ``(N, 2)`` world metres.

        Returns:
            ``(N,)`` uint8 :data:`PLACE` ids, 255 outside the building.
        """
        j, i, inside = self._cells(xy, "place_at")
        return np.where(inside, self.place_map[j, i], 255).astype(np.uint8)

    def region_at(self, xy: np.ndarray) -> np.ndarray:
        """Indices into ``plan.regions`` at world points.

        Args:
            xy: ``(N, 2)`` world metres.

        Returns:
            ``(N,)`` int64 region indices, -1 outside every region (walls, outside).
        """
        j, i, inside = self._cells(xy, "region_at")
        return np.where(inside, self.region_map[j, i], -1).astype(np.int64)

    @property
    def clearance(self) -> np.ndarray:
        """``(rows, cols)`` float32 metres from each cell centre to the nearest non-free
        cell's edge (0 on non-free cells); cached."""
        if "clearance" not in self._cache:
            edt = ndimage.distance_transform_edt(np.pad(self.free_map, 1))[1:-1, 1:-1]
            self._cache["clearance"] = np.maximum(
                edt * self.map_resolution - self.map_resolution / 2, 0.0
            ).astype(np.float32)
        return self._cache["clearance"]

    def is_free(self, xy: np.ndarray, radius: float) -> np.ndarray:
        """Whether a disc of ``radius`` metres at each point touches nothing (to a cell).

        Args:
            xy: ``(N, 2)`` world metres.
            radius: disc radius, metres (the robot footprint).

        Returns:
            ``(N,)`` bool; False outside the building.
        """
        j, i, inside = self._cells(xy, "is_free")
        return inside & self.free_map[j, i] & (self.clearance[j, i] >= radius)


# --------------------------------------------------------------------------------------
# rasters
# --------------------------------------------------------------------------------------


class _Grid:
    """Cell geometry of the building's rasters."""

    def __init__(self, extent: tuple[float, float], res: float) -> None:
        self.res = res
        self.cols = int(math.ceil(extent[0] / res))
        self.rows = int(math.ceil(extent[1] / res))

    @property
    def shape(self) -> tuple[int, int]:
        return self.rows, self.cols

    def window(self, x0: float, y0: float, x1: float, y1: float):
        """Index slices and cell-centre coordinates of the cells overlapping a box."""
        i0, i1 = (
            max(0, int(math.floor(x0 / self.res))),
            min(self.cols, int(math.ceil(x1 / self.res))),
        )
        j0, j1 = (
            max(0, int(math.floor(y0 / self.res))),
            min(self.rows, int(math.ceil(y1 / self.res))),
        )
        xs = (np.arange(i0, i1) + 0.5) * self.res
        ys = (np.arange(j0, j1) + 0.5) * self.res
        return slice(j0, j1), slice(i0, i1), xs, ys

    def rect_mask(self, fp: fu.Footprint, grow: float = 0.0):
        """Slices and a mask of the cells whose centre lies in the footprint grown by
        ``grow`` plus half a cell (so that thin objects mark their cells)."""
        g = grow + self.res / 2
        r = math.hypot(fp.half_w + g, fp.half_d + g)
        sj, si, xs, ys = self.window(fp.x - r, fp.y - r, fp.x + r, fp.y + r)
        c, s = math.cos(fp.yaw), math.sin(fp.yaw)
        dx, dy = xs[None, :] - fp.x, ys[:, None] - fp.y
        lx, ly = c * dx + s * dy, -s * dx + c * dy
        return sj, si, (np.abs(lx) <= fp.half_w + g) & (np.abs(ly) <= fp.half_d + g)

    def fill_rect(
        self, mask: np.ndarray, fp: fu.Footprint, grow: float = 0.0, value: bool = True
    ) -> None:
        sj, si, m = self.rect_mask(fp, grow)
        mask[sj, si][m] = value

    def center(self, j: np.ndarray, i: np.ndarray) -> np.ndarray:
        return np.stack([(i + 0.5) * self.res, (j + 0.5) * self.res], axis=-1)


def _aabb(x0: float, y0: float, x1: float, y1: float) -> fu.Footprint:
    return fu.Footprint((x0 + x1) / 2, (y0 + y1) / 2, (x1 - x0) / 2, (y1 - y0) / 2, 0.0)


# --------------------------------------------------------------------------------------
# structure: walls, doors, floors, ceilings, lights
# --------------------------------------------------------------------------------------


@dataclass
class _WallPiece:
    """A straight wall segment on one boundary line: ``[lo, hi]`` along the line at
    coordinate ``line`` (axis 0: a wall along x at y = line; axis 1: along y at x = line),
    with the regions on its negative and positive sides (-1: outside)."""

    axis: int
    line: float
    lo: float
    hi: float
    neg: int
    pos: int


def _wall_pieces(plan: FloorPlan) -> list[_WallPiece]:
    """Every wall segment between regions (doors not yet cut), merged along each line."""
    eps = 1e-6
    lines: dict[tuple[int, float], list[tuple[float, float, int, int]]] = {}
    for k, r in enumerate(plan.regions):
        for axis, line, lo, hi, side in (
            (0, r.y0, r.x0, r.x1, +1),
            (0, r.y1, r.x0, r.x1, -1),
            (1, r.x0, r.y0, r.y1, +1),
            (1, r.x1, r.y0, r.y1, -1),
        ):
            lines.setdefault((axis, round(line, 6)), []).append((lo, hi, side, k))
    pieces: list[_WallPiece] = []
    for (axis, line), entries in sorted(lines.items()):
        cuts = sorted({e[0] for e in entries} | {e[1] for e in entries})
        run: _WallPiece | None = None
        for a, b in zip(cuts[:-1], cuts[1:], strict=True):
            m = (a + b) / 2
            neg = next((k for lo, hi, s, k in entries if s < 0 and lo - eps <= m <= hi + eps), -1)
            pos = next((k for lo, hi, s, k in entries if s > 0 and lo - eps <= m <= hi + eps), -1)
            wall = (neg >= 0 or pos >= 0) and not (neg >= 0 and pos >= 0 and plan.is_open(neg, pos))
            if (
                wall
                and run is not None
                and run.neg == neg
                and run.pos == pos
                and abs(run.hi - a) < eps
            ):
                run.hi = b
                continue
            if run is not None:
                pieces.append(run)
                run = None
            if wall:
                run = _WallPiece(axis, line, a, b, neg, pos)
        if run is not None:
            pieces.append(run)
    return pieces


def _open_ends(plan: FloorPlan) -> set[tuple[int, float, float]]:
    """(axis, line, coordinate) of the ends of the walls-free boundaries (no wall extension
    into a junction or hall opening)."""
    ends = set()
    for a, b in plan.open_pairs:
        edge = shared_edge(plan.regions[a], plan.regions[b])
        if edge is not None:
            axis, line, lo, hi, _ = edge
            ends.add((axis, round(line, 6), round(lo, 6)))
            ends.add((axis, round(line, 6), round(hi, 6)))
    return ends


def _wall_box(
    axis: int,
    line: float,
    lo: float,
    hi: float,
    t: float,
    z0: float,
    z1: float,
    mat_neg: int,
    mat_pos: int,
) -> list[MeshPart]:
    """A wall box; its faces towards the negative side get ``mat_neg``, towards the positive
    side ``mat_pos`` (ends, top and bottom ``mat_neg``)."""
    # box_part's triangles: bottom, top, -y, +y, -x, +x (two each)
    if axis == 0:
        box = box_part(
            (lo, line - t / 2, z0),
            (hi, line + t / 2, z1),
            semantic=VERTICAL,
            object_id=0,
            material=mat_neg,
        )
        pos_faces = [6, 7]
    else:
        box = box_part(
            (line - t / 2, lo, z0),
            (line + t / 2, hi, z1),
            semantic=VERTICAL,
            object_id=0,
            material=mat_neg,
        )
        pos_faces = [10, 11]
    keep = [k for k in range(12) if k not in pos_faces]
    return [
        MeshPart(box.vertices, box.triangles[keep], VERTICAL, 0, mat_neg),
        MeshPart(box.vertices, box.triangles[pos_faces], VERTICAL, 0, mat_pos),
    ]


def _quad(
    x0: float, y0: float, x1: float, y1: float, z: float, *, semantic: int, material: int
) -> MeshPart:
    v = np.array([[x0, y0, z], [x1, y0, z], [x1, y1, z], [x0, y1, z]], np.float32)
    return MeshPart(v, np.array([[0, 1, 2], [0, 2, 3]], np.int32), semantic, 0, material)


def _along_across(axis: int, along: float, across: float) -> tuple[float, float]:
    return (along, across) if axis == 0 else (across, along)


def _box_aa(
    axis: int, along: tuple[float, float], across: tuple[float, float], z: tuple[float, float], **kw
):
    (x0, y0), (x1, y1) = (
        _along_across(axis, along[0], across[0]),
        _along_across(axis, along[1], across[1]),
    )
    return box_part((min(x0, x1), min(y0, y1), z[0]), (max(x0, x1), max(y0, y1), z[1]), **kw)


def _door_parts(
    d: DoorSlot,
    door_id: int,
    opening: float,
    height: float,
    t: float,
    mat_door: int,
    mat_frame: int,
) -> tuple[list[MeshPart], list[fu.Footprint], fu.Footprint]:
    """Frame (two jambs and a header, structure) and leaf of a door; the jambs' footprints and
    the leaf's footprint."""
    s, c = (d.x, d.y) if d.axis == 0 else (d.y, d.x)
    half, gap = d.width / 2, d.gap / 2
    across = (c - t / 2 - _FRAME_DEPTH, c + t / 2 + _FRAME_DEPTH)
    kw = dict(semantic=VERTICAL, object_id=0, material=mat_frame)
    parts = [
        _box_aa(d.axis, (s - gap, s - half), across, (0.0, height + _HEADER), **kw),
        _box_aa(d.axis, (s + half, s + gap), across, (0.0, height + _HEADER), **kw),
        _box_aa(d.axis, (s - half, s + half), across, (height, height + _HEADER), **kw),
    ]
    jambs = []
    for lo, hi in ((s - gap, s - half), (s + half, s + gap)):
        (x0, y0), (x1, y1) = (
            _along_across(d.axis, lo, across[0]),
            _along_across(d.axis, hi, across[1]),
        )
        jambs.append(_aabb(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1)))
    # the leaf: closed, it fills the opening against the inner face; it turns about the
    # hinge's vertical axis into the inner region
    face = c + d.normal * t / 2
    hinge_along = s + d.hinge * (half - 0.005)
    leaf_len = d.width - 0.01
    lo_al, hi_al = sorted((hinge_along, hinge_along - d.hinge * leaf_len))
    lo_ac, hi_ac = sorted((face, face - d.normal * _LEAF))
    px, py = _along_across(d.axis, hinge_along, face)
    sign = -d.hinge * d.normal * (1 if d.axis == 0 else -1)
    yaw = sign * opening
    leaf = _box_aa(
        d.axis,
        (lo_al, hi_al),
        (lo_ac, hi_ac),
        (0.005, height - 0.005),
        semantic=VERTICAL,
        object_id=door_id,
        material=mat_door,
    )
    if opening:
        leaf = box_part(
            leaf.vertices.min(0),
            leaf.vertices.max(0),
            semantic=VERTICAL,
            object_id=door_id,
            material=mat_door,
            yaw=yaw,
            pivot=(px, py),
        )
    parts.append(leaf)
    # leaf footprint: centre of the rotated leaf rectangle
    cx0, cy0 = (lo_al + hi_al) / 2, (lo_ac + hi_ac) / 2
    wx, wy = _along_across(d.axis, cx0, cy0)
    cyaw, syaw = math.cos(yaw), math.sin(yaw)
    fx, fy = px + cyaw * (wx - px) - syaw * (wy - py), py + syaw * (wx - px) + cyaw * (wy - py)
    hw, hd = (leaf_len / 2, _LEAF / 2) if d.axis == 0 else (_LEAF / 2, leaf_len / 2)
    return parts, jambs, fu.Footprint(fx, fy, hw, hd, yaw)


# --------------------------------------------------------------------------------------
# the generator
# --------------------------------------------------------------------------------------

_STREAM_LAYOUT, _STREAM_LOOK, _STREAM_DOORS, _STREAM_LIGHTS, _STREAM_CLUTTER, _STREAM_WAYPOINTS = (
    range(6)
)


def generate_building(config: BuildingConfig, *, seed: int, style: str) -> Building:
    """Draw a building.

    Args:
        config: what to draw.
        seed: the building's seed (same config, seed and style: identical building).
        style: appearance style, one of :data:`omnideep.sim.appearance.STYLES`.

    Returns:
        The :class:`Building`.
    """
    if not isinstance(config, BuildingConfig):
        raise TypeError(
            f"generate_building: config must be a BuildingConfig, got {type(config).__name__}"
        )
    get_style(style)  # fail early on an unknown style

    def stream(tag: int) -> np.random.Generator:
        return np.random.default_rng([int(seed) & 0xFFFFFFFF, tag])

    plan = plan_floor(config, stream(_STREAM_LAYOUT))
    b = _Builder(config, plan, style, stream)
    b.structure()
    b.lights()
    b.clutter()
    b.wall_objects()
    return b.finish(seed)


class _Builder:
    """The state of one :func:`generate_building` call (steps 2-6 of the module docstring)."""

    def __init__(self, config: BuildingConfig, plan: FloorPlan, style: str, stream) -> None:
        self.cfg, self.plan, self.stream = config, plan, stream
        self.t = plan.wall_thickness
        look = stream(_STREAM_LOOK)
        self.look = look
        self.table = MaterialTable(style)
        self.height = float(look.uniform(*config.ceiling_height))
        self.door_height = float(look.uniform(*config.door_height))
        self.grid = _Grid(plan.extent, config.map_resolution)
        self.parts: list[MeshPart] = []
        self.blocked = np.zeros(self.grid.shape, bool)
        self.keepout = np.zeros(self.grid.shape, bool)
        self.next_id = len(plan.doors) + 1
        self.doors = np.zeros((len(plan.doors), 7), np.float32)
        self.light_rows: list[tuple[float, float, float, float]] = []

        # region rasters
        self.region_map = np.full(self.grid.shape, -1, np.int16)
        for k, r in enumerate(plan.regions):
            sj, si, _, _ = self.grid.window(r.x0, r.y0, r.x1, r.y1)
            self.region_map[sj, si] = k

        # materials: corridors share theirs; every room and hall draws its own
        shared = {
            s: self.table.add(s, look) for s in (Surface.FLOOR, Surface.WALL, Surface.CEILING)
        }
        self.region_mats: list[dict[Surface, int]] = []
        for r in plan.regions:
            if r.kind == CORRIDOR:
                self.region_mats.append(shared)
            else:
                self.region_mats.append(
                    {
                        s: self.table.add(s, look)
                        for s in (Surface.FLOOR, Surface.WALL, Surface.CEILING)
                    }
                )
        self.mat_door = self.table.add(Surface.DOOR, look)
        self.mat_frame = self.table.add(Surface.FRAME, look)
        self.mat_light = self.table.add(Surface.LIGHT, look, emission=float(look.uniform(2.5, 4.0)))
        self.mat_light_off = self.table.add(Surface.LIGHT, look)
        self.mat_pillar = self.table.add(Surface.PILLAR, look)

    # ---- step 2: structure -----------------------------------------------------------

    def structure(self) -> None:
        plan, t, h = self.plan, self.t, self.height
        for k, r in enumerate(plan.regions):
            m = self.region_mats[k]
            self.parts.append(
                _quad(r.x0, r.y0, r.x1, r.y1, 0.0, semantic=FLOOR, material=m[Surface.FLOOR])
            )
            self.parts.append(
                _quad(r.x0, r.y0, r.x1, r.y1, h, semantic=CEILING, material=m[Surface.CEILING])
            )
        open_ends = _open_ends(plan)
        doors_on: dict[tuple[int, float], list[int]] = {}
        for k, d in enumerate(plan.doors):
            doors_on.setdefault((d.axis, round(d.y if d.axis == 0 else d.x, 6)), []).append(k)
        self.pieces = []
        pieces = _wall_pieces(plan)
        # a wall run's free ends reach half a wall into the perpendicular wall there (closing
        # corners), short of its far face by 1 mm so that the end cap never shows through it;
        # ends that abut another piece of the same line or a junction opening stay put
        starts = {(p.axis, round(p.line, 6), round(p.lo, 6)) for p in pieces}
        stops = {(p.axis, round(p.line, 6), round(p.hi, 6)) for p in pieces}
        reach = t / 2 - 1e-3
        for p in pieces:
            key = (p.axis, round(p.line, 6))
            counts_lo = (*key, round(p.lo, 6)) in stops
            counts_hi = (*key, round(p.hi, 6)) in starts
            lo = p.lo if counts_lo or (*key, round(p.lo, 6)) in open_ends else p.lo - reach
            hi = p.hi if counts_hi or (*key, round(p.hi, 6)) in open_ends else p.hi + reach
            mneg = (
                self.region_mats[p.neg][Surface.WALL]
                if p.neg >= 0
                else self.region_mats[p.pos][Surface.WALL]
            )
            mpos = self.region_mats[p.pos][Surface.WALL] if p.pos >= 0 else mneg
            gaps = []
            for k in doors_on.get(key, []):
                d = plan.doors[k]
                s = d.x if d.axis == 0 else d.y
                if p.lo < s < p.hi:
                    gaps.append((s - d.gap / 2, s + d.gap / 2))
            cursor = lo
            for g0, g1 in sorted(gaps):
                self._wall_segment(p, cursor, g0, mneg, mpos, 0.0, h)
                self._wall_segment(p, g0, g1, mneg, mpos, self.door_height + _HEADER, h)
                cursor = g1
            self._wall_segment(p, cursor, hi, mneg, mpos, 0.0, h)
            self.pieces.append((p, sorted(gaps)))
        self._doors()

    def _wall_segment(
        self, p: _WallPiece, lo: float, hi: float, mneg: int, mpos: int, z0: float, z1: float
    ) -> None:
        if hi - lo < 1e-3 or z1 - z0 < 1e-3:
            return
        self.parts += _wall_box(p.axis, p.line, lo, hi, self.t, z0, z1, mneg, mpos)
        if z0 == 0.0:
            (x0, y0), (x1, y1) = (
                _along_across(p.axis, lo, p.line - self.t / 2),
                _along_across(p.axis, hi, p.line + self.t / 2),
            )
            self.grid.fill_rect(
                self.blocked, _aabb(min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))
            )

    def _doors(self) -> None:
        rng = self.stream(_STREAM_DOORS)
        probs = np.asarray(self.cfg.door_state_probs, np.float64)
        probs = probs / probs.sum()
        self.anchors: list[list[np.ndarray]] = [[] for _ in self.plan.regions]
        for k, d in enumerate(self.plan.doors):
            state = OPEN if d.main else int(rng.choice(3, p=probs))
            deg = {OPEN: _OPEN_DEG, AJAR: _AJAR_DEG, CLOSED: (0.0, 0.0)}[state]
            opening = math.radians(rng.uniform(*deg)) if state != CLOSED else 0.0
            door_id = k + 1
            parts, jambs, leaf = _door_parts(
                d, door_id, opening, self.door_height, self.t, self.mat_door, self.mat_frame
            )
            self.parts += parts
            for j in jambs:
                self.grid.fill_rect(self.blocked, j)
            self.grid.fill_rect(self.blocked, leaf)
            self.doors[k] = (door_id, d.x, d.y, d.yaw, d.width, opening, state)
            # keep clutter out of the swing and the approach on both sides
            reach = d.width + _KEEPOUT_SIDE
            along, across = (d.gap / 2 + 0.15, reach) if d.axis == 0 else (reach, d.gap / 2 + 0.15)
            self.grid.fill_rect(self.keepout, fu.Footprint(d.x, d.y, along, across, 0.0))
            # anchors: just inside each side of the opening
            nx, ny = (0.0, float(d.normal)) if d.axis == 0 else (float(d.normal), 0.0)
            off = self.t / 2 + 0.4
            self.anchors[d.inner].append(np.array([d.x + nx * off, d.y + ny * off]))
            self.anchors[d.outer].append(np.array([d.x - nx * off, d.y - ny * off]))
        for a, b in sorted(self.plan.open_pairs):
            edge = shared_edge(self.plan.regions[a], self.plan.regions[b])
            if edge is None:
                continue
            axis, line, lo, hi, normal = edge
            mid = (lo + hi) / 2
            half = (hi - lo) / 2
            x, y = _along_across(axis, mid, line)
            along, across = (half, _JUNCTION_KEEPOUT) if axis == 0 else (_JUNCTION_KEEPOUT, half)
            self.grid.fill_rect(self.keepout, fu.Footprint(x, y, along, across, 0.0))
            nx, ny = _along_across(axis, 0.0, float(normal))
            off = 0.6
            self.anchors[b].append(np.array([x + nx * off, y + ny * off]))
            self.anchors[a].append(np.array([x - nx * off, y - ny * off]))
        # dead ends of corridors: an anchor near each end of the long axis
        for k, r in enumerate(self.plan.regions):
            if r.kind == CORRIDOR:
                if r.width >= r.height:
                    ends = [(r.x0 + 0.8, (r.y0 + r.y1) / 2), (r.x1 - 0.8, (r.y0 + r.y1) / 2)]
                else:
                    ends = [((r.x0 + r.x1) / 2, r.y0 + 0.8), ((r.x0 + r.x1) / 2, r.y1 - 0.8)]
                self.anchors[k] += [np.array(e) for e in ends]

    # ---- step 3: lights ---------------------------------------------------------------

    def lights(self) -> None:
        rng = self.stream(_STREAM_LIGHTS)
        st = self.table.style
        base = float(rng.uniform(*st.light_intensity))
        h, t, s = self.height, self.t, self.cfg.light_spacing
        for r in self.plan.regions:
            dim = r.kind == ROOM and rng.random() < self.cfg.dim_room_prob
            w, d = r.width - t, r.height - t
            nx, ny = max(1, round(w / s)), max(1, round(d / s))
            if r.kind == CORRIDOR:
                nx, ny = (nx, 1) if w >= d else (1, ny)
                size = (1.2, 0.3) if w >= d else (0.3, 1.2)
            else:
                size = (0.6, 0.6)
            for a in range(nx):
                for c in range(ny):
                    x = r.x0 + t / 2 + (a + 0.5) * w / nx
                    y = r.y0 + t / 2 + (c + 0.5) * d / ny
                    mat = self.mat_light_off if dim else self.mat_light
                    self.parts.append(
                        box_part(
                            (x - size[0] / 2, y - size[1] / 2, h - _PANEL),
                            (x + size[0] / 2, y + size[1] / 2, h),
                            semantic=CEILING,
                            object_id=0,
                            material=mat,
                        )
                    )
                    if not dim:
                        self.light_rows.append(
                            (x, y, h - _PANEL - 0.01, base * float(rng.uniform(0.9, 1.1)))
                        )

    # ---- step 4: clutter --------------------------------------------------------------

    def _region_ok(self, k: int, extra: np.ndarray | None = None) -> bool:
        """Whether a robot disc still links every anchor of region ``k``."""
        r = self.plan.regions[k]
        m = 0.6
        sj, si, xs, ys = self.grid.window(r.x0 - m, r.y0 - m, r.x1 + m, r.y1 + m)
        free = ~self.blocked[sj, si] & (self.region_map[sj, si] >= 0)
        if extra is not None:
            free &= ~extra[sj, si]
        dist = (
            ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * self.grid.res
            - self.grid.res / 2
        )
        nav = dist >= ROBOT_CLEARANCE
        labels, _ = ndimage.label(nav)
        ids = set()
        for a in self.anchors[k]:
            i = int((a[0] - xs[0]) / self.grid.res + 0.5)
            j = int((a[1] - ys[0]) / self.grid.res + 0.5)
            if not (0 <= j < labels.shape[0] and 0 <= i < labels.shape[1]):
                continue
            # the anchor's own cell or its best neighbour within 0.15 m
            win = labels[max(0, j - 3) : j + 4, max(0, i - 3) : i + 4]
            vals = win[win > 0]
            if vals.size == 0:
                return False
            ids.add(int(np.bincount(vals).argmax()))
        return len(ids) <= 1

    def _try_place(self, k: int, piece: fu.Piece, *, check: bool = True) -> bool:
        """Add ``piece`` to region ``k`` if its footprint is clear and keeps the region navigable."""
        fp = piece.footprint
        if fp is not None:
            # the cells the object covers must be inside its region and clear of walls, doors,
            # other clutter and keep-outs; it then blocks them grown by half a cell
            tj, ti, inner = self.grid.rect_mask(fp, -self.grid.res / 2)
            if not inner.any():
                return False
            if (
                (self.region_map[tj, ti][inner] != k).any()
                or self.blocked[tj, ti][inner].any()
                or self.keepout[tj, ti][inner].any()
            ):
                return False
            sj, si, m = self.grid.rect_mask(fp)
            if check:
                extra = np.zeros(self.grid.shape, bool)
                extra[sj, si] = m
                if not self._region_ok(k, extra):
                    return False
            self.blocked[sj, si] |= m
        self.parts += piece.parts
        return True

    def _object_mats(self, rng: np.random.Generator) -> dict[Surface, int]:
        surfaces = (
            Surface.WOOD,
            Surface.METAL,
            Surface.FABRIC,
            Surface.PLASTIC,
            Surface.CARDBOARD,
            Surface.PLANT,
            Surface.POT,
            Surface.POSTER,
            Surface.SKIN,
            Surface.CLOTHING,
            Surface.PILLAR,
        )
        mats = {s: self.table.add(s, rng) for s in surfaces}
        mats[Surface.PILLAR] = self.mat_pillar
        return mats

    def _faces(self, k: int) -> list[tuple[int, float, float, float, tuple[float, float]]]:
        """Wall faces inside region ``k``: (axis, face coordinate, lo, hi, inward normal),
        split at door gaps and kept clear of the region's corners."""
        r, t = self.plan.regions[k], self.t
        out = []
        for p, gaps in self.pieces:
            for side, reg in ((-1, p.neg), (+1, p.pos)):
                if reg != k:
                    continue
                face = p.line + side * t / 2
                normal = _along_across(p.axis, 0.0, float(side))
                lo_r, hi_r = (r.x0, r.x1) if p.axis == 0 else (r.y0, r.y1)
                lo, hi = max(p.lo, lo_r + t / 2), min(p.hi, hi_r - t / 2)
                cuts = [lo]
                for g0, g1 in gaps:
                    cuts += [g0 - _FRAME_DEPTH, g1 + _FRAME_DEPTH]
                cuts.append(hi)
                for a, b in zip(cuts[0::2], cuts[1::2], strict=True):
                    a, b = max(a, lo), min(b, hi)
                    if b - a > 0.2:
                        out.append((p.axis, face, a, b, normal))
        return out

    def _new_id(self) -> int:
        self.next_id += 1
        return self.next_id - 1

    def _along_wall(
        self,
        k: int,
        rng: np.random.Generator,
        specs: list[fu.FurnitureSpec],
        density: float,
        mats: dict[Surface, int],
        max_depth: float = 9.0,
    ) -> None:
        if not specs or density <= 0:
            return
        weights = np.array([s.weight for s in specs], np.float64)
        weights /= weights.sum()
        for axis, face, lo, hi, (nx, ny) in self._faces(k):
            cursor = lo + rng.uniform(0.05, 0.5)
            yaw = math.atan2(nx, -ny)  # local +y into the wall
            while cursor < hi - 0.3:
                if rng.random() > min(0.9, 0.5 * density):
                    cursor += rng.uniform(0.4, 1.2)
                    continue
                spec = specs[int(rng.choice(len(specs), p=weights))]
                w, d, h = spec.draw_size(rng)
                d = min(d, max_depth)
                if cursor + w > hi:
                    cursor += 0.3
                    continue
                along = cursor + w / 2
                x, y = _along_across(axis, along, face)
                x, y = x + nx * (d / 2 + _WALL_GAP), y + ny * (d / 2 + _WALL_GAP)
                oid = self._new_id()
                piece = spec.builder(x, y, yaw, (w, d, h), object_id=oid, mats=mats)
                if self._try_place(k, piece):
                    cursor += w + rng.uniform(0.05, 0.6)
                    if spec is fu.DESK and rng.random() < 0.85:
                        cw, cd, ch = fu.CHAIR.draw_size(rng)
                        off = d / 2 + cd / 2 + rng.uniform(0.05, 0.25)
                        cx, cy = x + nx * off, y + ny * off
                        chair_yaw = math.atan2(-nx, ny) + rng.uniform(-0.5, 0.5)
                        self._try_place(
                            k,
                            fu.chair(
                                cx, cy, chair_yaw, (cw, cd, ch), object_id=self._new_id(), mats=mats
                            ),
                        )
                else:
                    cursor += 0.3

    def _free_standing(
        self,
        k: int,
        rng: np.random.Generator,
        spec: fu.FurnitureSpec,
        mats: dict[Surface, int],
        tries: int = 8,
        margin: float = 0.5,
    ) -> bool:
        r, t = self.plan.regions[k], self.t
        for _ in range(tries):
            w, d, h = spec.draw_size(rng)
            x = rng.uniform(
                r.x0 + t / 2 + margin, max(r.x0 + t / 2 + margin, r.x1 - t / 2 - margin)
            )
            y = rng.uniform(
                r.y0 + t / 2 + margin, max(r.y0 + t / 2 + margin, r.y1 - t / 2 - margin)
            )
            piece = spec.builder(
                x, y, rng.uniform(-math.pi, math.pi), (w, d, h), object_id=self._new_id(), mats=mats
            )
            if self._try_place(k, piece):
                return True
        return False

    def _people(self, k: int, rng: np.random.Generator) -> None:
        if rng.random() < self.cfg.people_prob:
            for _ in range(
                1 + int(rng.integers(2 if self.plan.regions[k].kind == OPEN_SPACE else 1))
            ):
                mats = {
                    **self.room_objects,
                    Surface.SKIN: self.table.add(Surface.SKIN, rng),
                    Surface.CLOTHING: self.table.add(Surface.CLOTHING, rng),
                    Surface.FABRIC: self.table.add(Surface.FABRIC, rng),
                }
                self._free_standing(k, rng, fu.PERSON, mats)

    def clutter(self) -> None:
        rng = self.stream(_STREAM_CLUTTER)
        dens = self.cfg.clutter_density
        room_specs = [s for s in fu.CATALOGUE if s.wall and s.weight > 0]
        corridor_specs = [s for s in fu.CATALOGUE if s.wall and s.corridor]
        hall_specs = [s for s in fu.CATALOGUE if s.wall and s.hall] + [fu.CABINET]
        for k, r in enumerate(self.plan.regions):
            self.room_objects = mats = self._object_mats(rng)
            cw, ch = r.width - self.t, r.height - self.t
            if r.kind == ROOM:
                self._along_wall(k, rng, room_specs, dens, mats)
                if min(cw, ch) >= 3.4 and rng.random() < 0.5 * min(1.0, dens):
                    self._table_group(k, rng, mats)
            elif r.kind == CORRIDOR:
                clear = min(cw, ch)
                self._along_wall(
                    k,
                    rng,
                    corridor_specs,
                    0.35 * dens,
                    mats,
                    max_depth=max(0.25, (clear - 1.1) / 2),
                )
            else:
                self._hall(k, rng, hall_specs, mats)
            self._people(k, rng)

    def _table_group(self, k: int, rng: np.random.Generator, mats: dict[Surface, int]) -> None:
        r = self.plan.regions[k]
        w, d, h = fu.TABLE.draw_size(rng)
        long_x = r.width >= r.height
        yaw = 0.0 if long_x else math.pi / 2
        x = (r.x0 + r.x1) / 2 + rng.uniform(-0.3, 0.3)
        y = (r.y0 + r.y1) / 2 + rng.uniform(-0.3, 0.3)
        if not self._try_place(
            k, fu.table(x, y, yaw, (w, d, h), object_id=self._new_id(), mats=mats)
        ):
            return
        c, s = math.cos(yaw), math.sin(yaw)
        for side in (-1, 1):
            for along in np.linspace(-w / 4, w / 4, 2):
                if rng.random() < 0.7:
                    cw, cd, chh = fu.CHAIR.draw_size(rng)
                    off = d / 2 + cd / 2 - 0.05
                    lx, ly = along, side * off
                    cx, cy = x + c * lx - s * ly, y + s * lx + c * ly
                    # chair back away from the table: local +y points away (side * table normal)
                    cyaw = yaw + (0.0 if side > 0 else math.pi) + rng.uniform(-0.3, 0.3)
                    self._try_place(
                        k,
                        fu.chair(cx, cy, cyaw, (cw, cd, chh), object_id=self._new_id(), mats=mats),
                    )

    def _hall(
        self,
        k: int,
        rng: np.random.Generator,
        specs: list[fu.FurnitureSpec],
        mats: dict[Surface, int],
    ) -> None:
        r, t = self.plan.regions[k], self.t
        cw, ch = r.width - t, r.height - t
        if min(cw, ch) >= 7.5 and rng.random() < 0.7:
            size = float(rng.uniform(*fu.PILLAR.width))
            for fx in (1 / 3, 2 / 3):
                for fy in (1 / 3, 2 / 3):
                    x, y = r.x0 + t / 2 + fx * cw, r.y0 + t / 2 + fy * ch
                    self._try_place(
                        k, fu.pillar(x, y, 0.0, (size, size, self.height), object_id=0, mats=mats)
                    )
        self._along_wall(k, rng, specs, 0.6 * self.cfg.clutter_density, mats)
        for _ in range(int(rng.integers(0, 3))):
            bench = fu.FurnitureSpec(
                fu.table, (1.2, 2.0), (0.4, 0.5), (0.42, 0.48), wall=False, weight=0.0
            )
            self._free_standing(k, rng, bench, mats, margin=1.5)

    # ---- step 5: wall objects ---------------------------------------------------------

    def wall_objects(self) -> None:
        rng = self.stream(_STREAM_CLUTTER + 10)
        poster = self.table.add(Surface.POSTER, rng)
        posters = [poster, self.table.add(Surface.POSTER, rng), self.table.add(Surface.POSTER, rng)]
        board = self.table.add(Surface.BOARD, rng)
        rim = self.table.add(Surface.METAL, rng)
        for k, r in enumerate(self.plan.regions):
            for axis, face, lo, hi, (nx, ny) in self._faces(k):
                yaw = math.atan2(ny, nx)
                n = rng.poisson(self.cfg.poster_density * (hi - lo))
                taken: list[tuple[float, float]] = []
                for _ in range(n):
                    is_board = r.kind == ROOM and rng.random() < 0.35
                    w, hgt, z0 = (
                        (rng.uniform(1.0, 2.0), rng.uniform(0.8, 1.2), rng.uniform(0.85, 1.0))
                        if is_board
                        else (rng.uniform(0.4, 0.8), rng.uniform(0.55, 1.0), rng.uniform(1.1, 1.45))
                    )
                    if hi - lo < w + 0.2:
                        continue
                    a = rng.uniform(lo + 0.1, hi - 0.1 - w)
                    if any(a < b1 + 0.1 and a + w > b0 - 0.1 for b0, b1 in taken):
                        continue
                    taken.append((a, a + w))
                    x, y = _along_across(axis, a + w / 2, face)
                    piece = fu.wall_panel(
                        x,
                        y,
                        yaw,
                        w,
                        hgt,
                        z0,
                        object_id=self._new_id(),
                        material=board if is_board else posters[int(rng.integers(3))],
                        frame_material=rim if is_board else None,
                    )
                    self.parts += piece.parts
        # placards beside doors on the corridor side
        for d in self.plan.doors:
            if d.main and rng.random() < 0.7:
                s, c = (d.x, d.y) if d.axis == 0 else (d.y, d.x)
                along = s - d.hinge * (d.gap / 2 + 0.25)
                nrm = -d.normal
                x, y = _along_across(d.axis, along, c + nrm * self.t / 2)
                yaw = math.atan2(*reversed(_along_across(d.axis, 0.0, float(nrm))))
                piece = fu.wall_panel(
                    x,
                    y,
                    yaw,
                    rng.uniform(0.2, 0.35),
                    rng.uniform(0.1, 0.18),
                    rng.uniform(1.45, 1.65),
                    object_id=self._new_id(),
                    material=posters[0],
                )
                self.parts += piece.parts

    # ---- step 6: maps -----------------------------------------------------------------

    def finish(self, seed: int) -> Building:
        grid, plan = self.grid, self.plan
        inside = self.region_map >= 0
        free = inside & ~self.blocked
        kinds = np.array([r.kind for r in plan.regions] + [255], np.uint8)
        place = kinds[self.region_map]  # -1 indexes the trailing 255
        for d in plan.doors:
            along = d.width / 2
            sj, si, xs, ys = grid.window(
                d.x - along - DOORWAY_RADIUS,
                d.y - along - DOORWAY_RADIUS,
                d.x + along + DOORWAY_RADIUS,
                d.y + along + DOORWAY_RADIUS,
            )
            dx, dy = xs[None, :] - d.x, ys[:, None] - d.y
            a, c = (dx, dy) if d.axis == 0 else (dy, dx)
            dist = np.hypot(np.maximum(np.abs(a) - along, 0.0), c)
            m = (dist <= DOORWAY_RADIUS) & inside[sj, si]
            place[sj, si][m] = DOORWAY

        waypoints = self._waypoints(free, place)
        lights = np.array(self.light_rows, np.float32).reshape(-1, 4)
        return Building(
            seed=int(seed),
            style=self.table.style.name,
            parts=_merge(self.parts),
            doors=self.doors,
            map_origin=(0.0, 0.0),
            map_resolution=grid.res,
            place_map=place,
            free_map=free,
            lights=lights,
            ceiling_height=self.height,
            waypoints=waypoints,
            materials=list(self.table.materials),
            plan=plan,
            region_map=self.region_map,
        )

    def _waypoints(self, free: np.ndarray, place: np.ndarray) -> np.ndarray:
        rng = self.stream(_STREAM_WAYPOINTS)
        grid, plan = self.grid, self.plan
        dist = ndimage.distance_transform_edt(np.pad(free, 1))[1:-1, 1:-1] * grid.res - grid.res / 2
        nav = dist >= ROBOT_CLEARANCE
        labels, _ = ndimage.label(nav)
        # the component reached from the main corridor (region 0)
        c0 = np.flatnonzero(labels[self.region_map == 0])
        comp_ids = labels[self.region_map == 0][c0]
        main = int(np.bincount(comp_ids).argmax()) if comp_ids.size else 0
        reach = labels == main
        rows: list[tuple[float, float, int]] = []
        for k, r in enumerate(plan.regions):
            cells = reach & (self.region_map == k) & (place == r.kind)
            jj, ii = np.nonzero(cells)
            if jj.size == 0:
                continue
            pts = grid.center(jj, ii)
            score = dist[jj, ii]
            if r.kind == CORRIDOR:
                long_x = r.width >= r.height
                n = max(1, int((max(r.width, r.height)) / 2.5))
                for q in np.linspace(0.5 / n, 1 - 0.5 / n, n):
                    target = (
                        (r.x0 + q * r.width, (r.y0 + r.y1) / 2)
                        if long_x
                        else ((r.x0 + r.x1) / 2, r.y0 + q * r.height)
                    )
                    d2 = np.hypot(pts[:, 0] - target[0], pts[:, 1] - target[1])
                    best = int(np.argmin(d2 - 0.2 * score))
                    if d2[best] < 1.0:
                        rows.append((pts[best, 0], pts[best, 1], r.kind))
            else:
                count = 2 if r.kind == ROOM else 5
                chosen = [int(np.argmax(score))]
                order = rng.permutation(len(pts))
                for q in order:
                    if len(chosen) >= count:
                        break
                    if score[q] >= ROBOT_CLEARANCE + 0.15 and all(
                        np.hypot(*(pts[q] - pts[c])) >= 1.5 for c in chosen
                    ):
                        chosen.append(int(q))
                rows += [(pts[c, 0], pts[c, 1], r.kind) for c in chosen]
        for k, d in enumerate(plan.doors):
            if int(self.doors[k, 6]) == OPEN:
                j = int(d.y / grid.res)
                i = int(d.x / grid.res)
                if reach[j, i]:
                    rows.append((d.x, d.y, DOORWAY))
        return np.array(rows, np.float32).reshape(-1, 3)


def _merge(parts: list[MeshPart]) -> list[MeshPart]:
    """Concatenate parts with equal (semantic, object id, material), in first-seen order."""
    groups: dict[tuple[int, int, int], list[MeshPart]] = {}
    for p in parts:
        groups.setdefault((p.semantic, p.object_id, p.material), []).append(p)
    out = []
    for (sem, oid, mat), ps in groups.items():
        offsets = np.cumsum([0] + [len(p.vertices) for p in ps])[:-1]
        out.append(
            MeshPart(
                np.concatenate([p.vertices for p in ps]),
                np.concatenate([p.triangles + o for p, o in zip(ps, offsets, strict=True)]),
                sem,
                oid,
                mat,
            )
        )
    return out
