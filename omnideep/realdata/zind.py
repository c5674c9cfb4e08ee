"""Zillow Indoor Dataset (ZInD) tours as catadioptric frames with ground truth from the layout.

ZInD (Cruz et al., CVPR 2021; academic / non-commercial use only) ships real equirectangular
panoramas of empty homes with hand-annotated room layouts. This module turns each panorama into
an :class:`omnideep.frame.Frame` seen through an omni camera model (the rig's unified-model
mirror by default) at the tour's own camera height, in four named steps:

1. **read** (:func:`read_tour`): ``zind_data.json`` -> one :class:`ZindPano` per panorama
   (``layout_complete``: the merged room polygon, internal polygons, door / window / opening
   boxes; ceiling height; metres per layout unit = ``floor_plan_transformation.scale *
   scale_meters_per_coordinate``; the layout unit is the camera height).
2. **synthesise** (:func:`equirect_to_omni`): every omni pixel's ray (``supersample**2`` rays
   per pixel, averaged) is looked up in the panorama (``cv2.remap``, bilinear, wrapping in
   azimuth).
3. **cast** (:func:`cast_rays`): the same rays (pixel centres) against the layout: vertical walls
   between the floor (``z = 0``) and the flat ceiling, the floor and ceiling inside the polygon.
4. **label** (:func:`zind_frame`): semantic floor / vertical / ceiling / void, layout plane-x /
   plane-y / plane-z with each wall's normal snapped to the room's Manhattan axes, per-door
   records for the per-azimuth door targets of :mod:`omnideep.labels.doors`, and the place.

Frames. ZInD's local frame has the camera at the origin and ``z`` up, and a point's panorama
column grows with ``theta = atan2(-x, y)``; a panorama column that grows to the right turns
clockwise seen from above, so the robot frame (``x`` forward = the panorama's centre column,
``y`` left, ``z`` up from the floor, docs/CONVENTIONS.md) is ``x_r = y * m``, ``y_r = x * m``,
``z_r = (z + 1) * m`` with ``m`` metres per unit. The frame's "world" is this robot frame: the
pose is ``(0, 0, 0)``.

What is unknown is ``IGNORE`` (never guessed): the rooms are unfurnished but not annotated for
clutter, so there is no clutter ground truth; surfaces seen through a door box or an opening
(the door may be open), internal polygons (kitchen islands: their height is not annotated),
the floor and ceiling outside the annotated polygon (the camera of an ``is_inside = False``
panorama stands in an unannotated room), and the tripod at the nadir (pixels within
``tripod_deg + tripod_margin_deg`` of the nadir are outside ``omni_valid``).

Place: ``doorway`` where the camera is within :data:`omnideep.sim.building.DOORWAY_RADIUS` of a
door segment (as the simulator's place map), else ZInD's ``hallway`` -> ``corridor`` and every
other room label (:data:`ROOM_LABELS`) -> ``room``. Door states are not annotated: every door
record says ``open`` (ignore door-state scores on ZInD).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from omnideep.classes import DOOR_STATE, IGNORE, PLACE, SEMANTIC, layout_from_normals
from omnideep.frame import Frame

__all__ = [
    "ZindPano",
    "ZindTour",
    "ZindConversion",
    "RayHits",
    "RoomLayout",
    "room_layout",
    "read_tour",
    "local_to_robot",
    "equirect_pixels",
    "equirect_to_omni",
    "manhattan_angle",
    "cast_rays",
    "visible_doors",
    "place_of",
    "zind_frame",
    "convert_tour",
    "ROOM_LABELS",
    "TRIPOD_DEG",
]

#: ZInD room labels mapped to :data:`omnideep.classes.PLACE` (before the doorway rule).
ROOM_LABELS: dict[str, str] = {
    "hallway": "corridor",
    "living room": "room",
    "kitchen": "room",
    "dining room": "room",
    "closet": "room",
    "pantry": "room",
    "bonus room": "room",
    "bedroom": "room",
    "bathroom": "room",
    "laundry": "room",
    "garage": "room",
}
#: Angle from the nadir (degrees) that the tripod and camera base cover in a ZInD panorama
#: (the bottom ~7 % of the image rows).
TRIPOD_DEG = 12.6
_DOOR_TOL_M = 0.05  # metres: a wall hit this close to a door / opening segment is in its box
_VISIBLE_MARGIN_M = 0.25  # metres a wall must be in front of a door point to hide it
_FLOOR, _WALL, _CEILING, _DOOR, _UNKNOWN, _NONE = range(6)


@dataclass(frozen=True)
class ZindPano:
    """One panorama's annotation, in ZInD's local layout units (1 unit = the camera height).

    Attributes:
        name: ``complete_room_XX/partial_room_YY/pano_N``.
        image: the panorama file (may be absent: withheld).
        label: ZInD room label (``hallway``, ``bedroom``, ...).
        is_inside: whether the camera stands inside the annotated polygon.
        ceiling_height: ceiling above the floor, units.
        metres_per_unit: metres of one layout unit (the camera height in metres).
        vertices: ``(N, 2)`` floor polygon, local ``(x, y)`` units.
        internal: polygons inside the room not touching walls, each ``(M, 2)``.
        doors, windows, openings: ``(K, 2, 2)`` segment end points and ``(K, 2)`` bottom / top
            ``z`` (units, camera at ``z = 0``) of each box, as ``(ends, z)``.
    """

    name: str
    image: Path
    label: str
    is_inside: bool
    ceiling_height: float
    metres_per_unit: float
    vertices: np.ndarray
    internal: tuple[np.ndarray, ...]
    doors: tuple[np.ndarray, np.ndarray]
    windows: tuple[np.ndarray, np.ndarray]
    openings: tuple[np.ndarray, np.ndarray]

    @property
    def camera_height(self) -> float:
        """Camera height above the floor, metres."""
        return self.metres_per_unit


@dataclass(frozen=True)
class ZindTour:
    """The panoramas of a tour folder (``zind_data.json`` + ``panos/``)."""

    root: Path
    panos: tuple[ZindPano, ...]


@dataclass
class ZindConversion:
    """Converted frames of a tour, the panoramas they came from and what was skipped."""

    frames: list[Frame]
    names: list[str]
    camera_heights: list[float]
    warnings: list[str] = field(default_factory=list)
    skipped: list[str] = field(default_factory=list)


def _boxes(flat: list[Any], where: str) -> tuple[np.ndarray, np.ndarray]:
    """ZInD's flat ``[left, right, [bottom, top]] * K`` list -> ``((K, 2, 2), (K, 2))``."""
    if len(flat) % 3:
        raise ValueError(
            f"{where}: {len(flat)} entries, expected a multiple of 3 (left, right, [bottom, top])"
        )
    arr = np.asarray(flat, np.float64).reshape(-1, 3, 2) if flat else np.zeros((0, 3, 2))
    return arr[:, :2].copy(), arr[:, 2].copy()


def read_tour(root: str | Path, *, layout: str = "layout_complete") -> ZindTour:
    """Read a ZInD tour folder.

    Args:
        root: folder with ``zind_data.json`` (and ``panos/``).
        layout: which layout of each panorama to use (``layout_complete``: the merged room).

    Raises:
        FileNotFoundError: no folder or no ``zind_data.json``.
        ValueError: malformed annotations (the message names the panorama and field).
    """
    root = Path(root)
    if not root.is_dir():
        raise FileNotFoundError(f"{root}: no such ZInD tour folder")
    path = root / "zind_data.json"
    if not path.is_file():
        raise FileNotFoundError(f"{root}: no zind_data.json in the folder")
    data = json.loads(path.read_text())
    try:
        merger, scales = data["merger"], data["scale_meters_per_coordinate"]
    except (KeyError, TypeError) as exc:
        raise ValueError(f"{path}: missing top-level field {exc}") from exc
    panos = []
    for floor, rooms in sorted(merger.items()):
        scale = scales.get(floor)
        if scale is None:
            raise ValueError(
                f"{path}: scale_meters_per_coordinate.{floor} is missing or null (no metric scale)"
            )
        for complete, partials in sorted(rooms.items()):
            for partial, entries in sorted(partials.items()):
                for pano_id, p in sorted(entries.items(), key=lambda kv: kv[0]):
                    name = f"{complete}/{partial}/{pano_id}"
                    where = f"{path}: {floor}/{name}"
                    try:
                        lay = p[layout]
                        vertices = np.asarray(lay["vertices"], np.float64)
                        if vertices.ndim != 2 or vertices.shape[1] != 2 or len(vertices) < 3:
                            raise ValueError(
                                f"{where}: {layout}.vertices has shape {vertices.shape}, expected (N >= 3, 2)"
                            )
                        panos.append(
                            ZindPano(
                                name=name,
                                image=root / p["image_path"],
                                label=str(p["label"]),
                                is_inside=bool(p["is_inside"]),
                                ceiling_height=float(p["ceiling_height"])
                                / float(p["camera_height"]),
                                metres_per_unit=float(p["floor_plan_transformation"]["scale"])
                                * float(scale),
                                vertices=vertices,
                                internal=tuple(
                                    np.asarray(q, np.float64).reshape(-1, 2)
                                    for q in lay.get("internal", [])
                                ),
                                doors=_boxes(lay.get("doors", []), f"{where}: {layout}.doors"),
                                windows=_boxes(
                                    lay.get("windows", []), f"{where}: {layout}.windows"
                                ),
                                openings=_boxes(
                                    lay.get("openings", []), f"{where}: {layout}.openings"
                                ),
                            )
                        )
                    except KeyError as exc:
                        raise ValueError(f"{where}: missing field {exc}") from exc
    return ZindTour(root, tuple(panos))


def local_to_robot(xy: np.ndarray, metres_per_unit: float) -> np.ndarray:
    """ZInD local ``(..., 2)`` floor points (units) -> robot-frame ``(x, y)`` metres (module docstring)."""
    xy = np.asarray(xy, np.float64)
    if xy.shape[-1:] != (2,):
        raise ValueError(f"xy must have shape (..., 2), got {xy.shape}")
    return xy[..., ::-1] * metres_per_unit


def equirect_pixels(rays: np.ndarray, width: int, height: int) -> np.ndarray:
    """Equirectangular pixel ``(u, v)`` of robot-frame ray directions (ZInD's projection).

    Args:
        rays: ``(..., 3)`` robot-frame directions (need not be unit).
        width, height: panorama size, pixels.

    Returns:
        ``(..., 2)`` float64 ``(u, v)``; ``u`` grows clockwise from behind the robot, the
        centre column looks forward, row 0 is the zenith.
    """
    rays = np.asarray(rays, np.float64)
    if rays.shape[-1:] != (3,):
        raise ValueError(f"rays must have shape (..., 3), got {rays.shape}")
    theta = -np.arctan2(rays[..., 1], rays[..., 0])  # ZInD's atan2(-x_local, y_local)
    elevation = np.arctan2(rays[..., 2], np.hypot(rays[..., 0], rays[..., 1]))
    u = (theta + math.pi) / (2.0 * math.pi) * (width - 1)
    v = (1.0 - (elevation + math.pi / 2.0) / math.pi) * (height - 1)
    return np.stack([u, v], axis=-1)


def _robot_rays(camera: Any, pixels: np.ndarray) -> np.ndarray:
    from omnideep.geometry.frames import omni_camera_to_robot

    rays = camera.unproject(torch.as_tensor(pixels, dtype=torch.float64))
    return omni_camera_to_robot(rays, 0.0).numpy()


def equirect_to_omni(pano: np.ndarray, camera: Any, *, supersample: int = 3) -> np.ndarray:
    """Synthesise the omni image ``camera`` would see from the panorama's viewpoint.

    Args:
        pano: ``(Hp, Wp, 3)`` uint8 equirectangular RGB.
        camera: an omni camera model (:mod:`omnideep.geometry.camera`).
        supersample: rays per pixel along each image axis (averaged; anti-aliasing).

    Returns:
        ``(H, W, 3)`` uint8, black outside the camera's annulus.
    """
    import cv2

    pano = np.asarray(pano)
    if pano.ndim != 3 or pano.shape[2] != 3 or pano.dtype != np.uint8:
        raise ValueError(f"pano must be (Hp, Wp, 3) uint8, got {pano.shape} {pano.dtype}")
    if supersample < 1:
        raise ValueError(f"supersample must be >= 1, got {supersample}")
    h, w = camera.height, camera.width
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    offsets = (np.arange(supersample) + 0.5) / supersample - 0.5
    acc = np.zeros((h, w, 3), np.float64)
    for dv in offsets:
        for du in offsets:
            pixels = np.stack([uu + du, vv + dv], axis=-1)
            rays = _robot_rays(camera, pixels)
            uv = equirect_pixels(np.nan_to_num(rays), pano.shape[1], pano.shape[0]).astype(
                np.float32
            )
            acc += cv2.remap(
                pano, uv[..., 0], uv[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_WRAP
            )
    out = np.clip(np.rint(acc / supersample**2), 0, 255).astype(np.uint8)
    centres = torch.as_tensor(np.stack([uu, vv], axis=-1))
    out[~camera.valid_pixels(centres).numpy()] = 0
    return out


def manhattan_angle(vertices: np.ndarray) -> float:
    """The room's Manhattan orientation (radians in ``[-pi/4, pi/4)``): the length-weighted
    mean of its wall directions modulo 90 degrees."""
    v = np.asarray(vertices, np.float64)
    e = np.roll(v, -1, axis=0) - v
    length = np.hypot(e[:, 0], e[:, 1])
    a = np.arctan2(e[:, 1], e[:, 0])
    return float(
        0.25
        * math.atan2(float(np.sum(length * np.sin(4 * a))), float(np.sum(length * np.cos(4 * a))))
    )


def _segments(polygon: np.ndarray) -> np.ndarray:
    return np.stack([polygon, np.roll(polygon, -1, axis=0)], axis=1)


def _intersect(d: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Ray parameter ``t`` (``(N, M)``, ``inf`` for no hit) of rays ``0 + t d`` (``d (N, 2)``)
    against segments ``(M, 2, 2)``."""
    if len(segments) == 0:
        return np.full((len(d), 0), np.inf)
    p = segments[:, 0]
    e = segments[:, 1] - p
    denom = d[:, None, 0] * e[None, :, 1] - d[:, None, 1] * e[None, :, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (p[None, :, 0] * e[None, :, 1] - p[None, :, 1] * e[None, :, 0]) / denom
        s = (p[None, :, 0] * d[:, None, 1] - p[None, :, 1] * d[:, None, 0]) / denom
    ok = (np.abs(denom) > 1e-12) & (t > 1e-9) & (s >= 0.0) & (s <= 1.0)
    return np.where(ok, t, np.inf)


def _inside(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    from matplotlib.path import Path as MplPath

    if len(points) == 0:
        return np.zeros(0, bool)
    return MplPath(polygon).contains_points(points)


def _segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """``(N, M)`` distance of 2D points to segments."""
    p = segments[:, 0][None]
    e = (segments[:, 1] - segments[:, 0])[None]
    q = points[:, None]
    s = np.clip(np.sum((q - p) * e, -1) / np.maximum(np.sum(e * e, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(q - (p + s[..., None] * e), axis=-1)


def _in_boxes(points: np.ndarray, boxes: np.ndarray, zs: np.ndarray) -> np.ndarray:
    """``(N, K)``: whether 3D points ``(N, 3)`` lie in vertical boxes (segments ``(K, 2, 2)``,
    bottom / top ``(K, 2)``), within :data:`_DOOR_TOL_M` of the segment."""
    dist = _segment_distance(points[:, :2], boxes)
    z = points[:, 2:3]
    return (dist <= _DOOR_TOL_M) & (z >= zs[None, :, 0] - 1e-6) & (z <= zs[None, :, 1] + 1e-6)


@dataclass
class RayHits:
    """What rays hit in a layout (robot frame, metres).

    Attributes:
        kind: ``(N,)`` int: 0 floor, 1 wall, 2 ceiling, 3 door or opening box, 4 unknown
            surface, 5 nothing.
        distance: ``(N,)`` metres along the unit ray (``inf`` where nothing was hit).
        normal: ``(N, 3)`` unit surface normal (snapped to the Manhattan axes for walls).
        door: ``(N,)`` int index of the door box hit, -1 elsewhere.
    """

    kind: np.ndarray
    distance: np.ndarray
    normal: np.ndarray
    door: np.ndarray


@dataclass(frozen=True)
class RoomLayout:
    """A panorama's layout in the robot frame, metres (:func:`room_layout`).

    Attributes:
        polygon: ``(N, 2)`` floor polygon; walls: ``(N, 2, 2)`` its edges.
        internal: ``(M, 2, 2)`` edges of the internal polygons; internal_polygons: those polygons.
        ceiling: ceiling height above the floor; camera_height: the viewpoint's.
        doors, openings: ``(K, 2, 2)`` box segments; door_z, opening_z: ``(K, 2)`` bottom / top
            heights above the floor.
        manhattan: the room's Manhattan orientation, radians (:func:`manhattan_angle`).
        doors_open: rays pass through door boxes (the camera stands outside the polygon and
            looks in through a door).
    """

    polygon: np.ndarray
    walls: np.ndarray
    internal: np.ndarray
    internal_polygons: tuple[np.ndarray, ...]
    ceiling: float
    camera_height: float
    doors: np.ndarray
    door_z: np.ndarray
    openings: np.ndarray
    opening_z: np.ndarray
    manhattan: float
    doors_open: bool


def room_layout(pano: ZindPano) -> RoomLayout:
    """A panorama's annotation converted to the robot frame in metres (module docstring)."""
    m = pano.metres_per_unit
    polygon = local_to_robot(pano.vertices, m)
    polygons = tuple(local_to_robot(q, m) for q in pano.internal if len(q) >= 3)
    internal = [_segments(q) for q in polygons]

    def boxes(b: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
        return local_to_robot(b[0], m).reshape(-1, 2, 2), (b[1].reshape(-1, 2) + 1.0) * m

    doors, door_z = boxes(pano.doors)
    openings, opening_z = boxes(pano.openings)
    return RoomLayout(
        polygon=polygon,
        walls=_segments(polygon),
        internal=np.concatenate(internal) if internal else np.zeros((0, 2, 2)),
        internal_polygons=polygons,
        ceiling=pano.ceiling_height * m,
        camera_height=m,
        doors=doors,
        door_z=door_z,
        openings=openings,
        opening_z=opening_z,
        manhattan=manhattan_angle(polygon),
        doors_open=not pano.is_inside,
    )


def cast_rays(rays: np.ndarray, room: RoomLayout) -> RayHits:
    """Cast unit robot-frame rays ``(N, 3)`` from the camera against a room layout (step 3)."""
    rays = np.asarray(rays, np.float64)
    n = len(rays)
    h = room.camera_height
    dxy = rays[:, :2]
    # Walls: vertical between floor and ceiling.
    t_wall = _intersect(dxy, room.walls)
    z_wall = h + t_wall * rays[:, 2:3]
    t_wall = np.where((z_wall >= 0.0) & (z_wall <= room.ceiling), t_wall, np.inf)
    if room.doors_open and len(room.doors) and t_wall.shape[1]:
        # Seen from outside the room, its doors are open (the camera looks through one):
        # rays pass through door boxes to the next wall.
        pending = np.arange(n)
        for _ in range(len(room.doors) + 1):
            m = np.argmin(t_wall[pending], axis=1)
            t = t_wall[pending, m]
            point = rays[pending] * np.where(np.isfinite(t), t, 0.0)[:, None] + np.array(
                [0.0, 0.0, h]
            )
            through = np.isfinite(t) & _in_boxes(point, room.doors, room.door_z).any(axis=1)
            if not through.any():
                break
            t_wall[pending[through], m[through]] = np.inf
            pending = pending[through]
    wall_idx = np.argmin(t_wall, axis=1) if t_wall.shape[1] else np.zeros(n, int)
    t_w = t_wall[np.arange(n), wall_idx] if t_wall.shape[1] else np.full(n, np.inf)
    t_int = _intersect(dxy, room.internal).min(axis=1, initial=np.inf)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = np.where(rays[:, 2] < -1e-9, -h / rays[:, 2], np.inf)
        t_ceil = np.where(rays[:, 2] > 1e-9, (room.ceiling - h) / rays[:, 2], np.inf)
    cand = np.stack([t_floor, t_w, t_ceil, t_int], axis=1)
    first = np.argmin(cand, axis=1)
    distance = cand[np.arange(n), first]
    kind = np.full(n, _NONE)
    kind[(first == 0) & np.isfinite(distance)] = _FLOOR
    kind[(first == 1) & np.isfinite(distance)] = _WALL
    kind[(first == 2) & np.isfinite(distance)] = _CEILING
    kind[(first == 3) & np.isfinite(distance)] = _UNKNOWN
    points = rays * np.where(np.isfinite(distance), distance, 0.0)[:, None] + np.array(
        [0.0, 0.0, h]
    )
    for k in (_FLOOR, _CEILING):
        on = np.flatnonzero(kind == k)
        kind[on[~_inside(points[on, :2], room.polygon)]] = _UNKNOWN
    on = np.flatnonzero(kind == _FLOOR)
    for polygon in room.internal_polygons:  # the floor under a kitchen island is not free space
        kind[on[_inside(points[on, :2], polygon)]] = _UNKNOWN
    normal = np.zeros((n, 3))
    normal[kind == _FLOOR] = (0.0, 0.0, 1.0)
    normal[kind == _CEILING] = (0.0, 0.0, -1.0)
    wall = np.flatnonzero(kind == _WALL)
    e = room.walls[wall_idx[wall], 1] - room.walls[wall_idx[wall], 0]
    a = np.arctan2(e[:, 1], e[:, 0]) + math.pi / 2.0  # wall normal direction
    snapped = room.manhattan + np.round((a - room.manhattan) / (math.pi / 2.0)) * (math.pi / 2.0)
    normal[wall, 0], normal[wall, 1] = np.cos(snapped), np.sin(snapped)
    door = np.full(n, -1)
    for boxes, zs, mark in (
        (room.doors, room.door_z, True),
        (room.openings, room.opening_z, False),
    ):
        if len(boxes) == 0 or len(wall) == 0:
            continue
        in_box = _in_boxes(points[wall], boxes, zs)
        hit = in_box.any(axis=1)
        kind[wall[hit]] = _DOOR if mark else _UNKNOWN
        if mark:
            door[wall[hit]] = np.argmax(in_box[hit], axis=1)
    return RayHits(kind=kind, distance=distance, normal=normal, door=door)


def visible_doors(room: RoomLayout) -> np.ndarray:
    """Indices of the doors the camera sees: some of the points along the door lie no more than
    :data:`_VISIBLE_MARGIN_M` behind the first wall or internal polygon in their direction (plan
    view: walls span floor to ceiling; internal polygons count as full height)."""
    out = []
    obstacles = np.concatenate([room.walls, room.internal]) if len(room.internal) else room.walls
    for k, (p, q) in enumerate(room.doors):
        pts = p + np.linspace(0.1, 0.9, 9)[:, None] * (q - p)
        dist = np.linalg.norm(pts, axis=1)
        if np.all(dist < 1e-6):
            continue
        nearest = _intersect(pts / np.maximum(dist[:, None], 1e-12), obstacles).min(
            axis=1, initial=np.inf
        )
        if np.any(nearest >= dist - _VISIBLE_MARGIN_M):
            out.append(k)
    return np.asarray(out, int)


def place_of(pano: ZindPano, room: RoomLayout) -> int:
    """:data:`omnideep.classes.PLACE` id of the panorama (module docstring)."""
    from omnideep.sim.building import DOORWAY_RADIUS

    if len(room.doors):
        d = _segment_distance(np.zeros((1, 2)), room.doors)
        if float(d.min()) <= DOORWAY_RADIUS:
            return PLACE.index("doorway")
    if pano.label not in ROOM_LABELS:
        raise ValueError(
            f"{pano.name}: room label {pano.label!r} has no place mapping (known: {sorted(ROOM_LABELS)})"
        )
    return PLACE.index(ROOM_LABELS[pano.label])


def zind_frame(
    pano: ZindPano,
    image: np.ndarray,
    camera: Any,
    *,
    supersample: int = 3,
    tripod_deg: float = TRIPOD_DEG,
    tripod_margin_deg: float = 5.0,
    index: int = 0,
) -> Frame:
    """One panorama as a :class:`~omnideep.frame.Frame` (steps 2-4 of the module docstring).

    Args:
        pano: the annotation.
        image: ``(Hp, Wp, 3)`` uint8 RGB equirectangular panorama.
        camera: the omni camera model.
        supersample: rays per omni pixel along each axis for the image.
        tripod_deg, tripod_margin_deg: rays within their sum (degrees) of the nadir are not
            valid (the tripod).
        index: the frame's index (its sequence is the same number: every panorama is a
            sequence of one frame).

    Returns:
        A frame with ``omni_rgb``, ``omni_range`` (metres), ``omni_semantic``, ``omni_layout``,
        ``omni_instance`` (0 structure, ``1 + k`` door box ``k``, -1 nothing / unknown),
        ``omni_valid``, ``doors`` (visible doors, robot frame), ``place`` and ``pose = 0``;
        the other sensors are zeros.
    """
    from omnideep.geometry.frames import annulus_rays

    rgb = equirect_to_omni(image, camera, supersample=supersample)
    rays, valid = annulus_rays(camera)
    h, w = valid.shape
    nadir = np.degrees(np.arccos(np.clip(-rays[..., 2], -1.0, 1.0)))  # angle from straight down
    valid = valid & (nadir > tripod_deg + tripod_margin_deg)
    room = room_layout(pano)
    idx = np.flatnonzero(valid.ravel())
    hits = cast_rays(rays.reshape(-1, 3)[idx].astype(np.float64), room)
    void = SEMANTIC.index("void")
    sem_of_kind = np.array(
        [
            SEMANTIC.index("floor"),
            SEMANTIC.index("vertical"),
            SEMANTIC.index("ceiling"),
            IGNORE,
            IGNORE,
            void,
        ],
        np.uint8,
    )
    semantic = np.full(h * w, IGNORE, np.uint8)
    semantic[idx] = sem_of_kind[hits.kind]
    layout = np.full(h * w, IGNORE, np.uint8)
    surface = np.isin(hits.kind, (_FLOOR, _WALL, _CEILING))
    layout[idx] = layout_from_normals(hits.normal, 0.0, surface)
    rng = np.zeros(h * w, np.float32)
    known = np.isin(hits.kind, (_FLOOR, _WALL, _CEILING, _DOOR))
    rng[idx[known]] = hits.distance[known]
    instance = np.full(h * w, -1, np.int32)
    instance[idx[surface]] = 0
    instance[idx[hits.kind == _DOOR]] = 1 + hits.door[hits.kind == _DOOR]
    seen = visible_doors(room)
    open_state = DOOR_STATE.index("open")
    rows = []
    for k in seen:
        p, q = room.doors[k]
        c, t = 0.5 * (p + q), q - p
        width = float(np.hypot(*t))
        rows.append((1 + k, c[0], c[1], math.atan2(-t[0], t[1]), width, 0.0, open_state))
    doors = np.asarray(rows, np.float32).reshape(-1, 7)
    return Frame(
        omni_rgb=rgb,
        rangecam_depth=np.zeros((1, 1), np.float32),
        laser=np.zeros(181, np.float32),
        sonar=np.zeros(16, np.float32),
        odometry=np.zeros(3),
        pose=np.zeros(3),
        omni_range=rng.reshape(h, w),
        omni_semantic=semantic.reshape(h, w),
        omni_layout=layout.reshape(h, w),
        omni_instance=instance.reshape(h, w),
        omni_valid=valid,
        doors=doors,
        place=place_of(pano, room),
        sequence=index,
        index=index,
    )


def _read_rgb(path: Path) -> np.ndarray | None:
    import cv2

    bgr = cv2.imread(str(path), cv2.IMREAD_COLOR)
    return None if bgr is None else np.ascontiguousarray(bgr[..., ::-1])


def convert_tour(
    root: str | Path,
    camera: Any,
    *,
    supersample: int = 3,
    tripod_margin_deg: float = 5.0,
    max_panos: int | None = None,
    progress: bool = False,
) -> ZindConversion:
    """All panoramas of a tour as frames; a panorama whose image is absent or unreadable is
    skipped with a note in ``warnings``.

    Raises:
        FileNotFoundError, ValueError: from :func:`read_tour`.
    """
    tour = read_tour(root)
    out = ZindConversion(frames=[], names=[], camera_heights=[])
    panos = tour.panos if max_panos is None else tour.panos[:max_panos]
    from rich.progress import Progress

    with Progress(transient=True, disable=not progress) as bar:
        job = bar.add_task("zind", total=len(panos))
        for pano in panos:
            image = _read_rgb(pano.image) if pano.image.is_file() else None
            if image is None:
                why = "absent" if not pano.image.is_file() else "unreadable"
                out.warnings.append(f"{pano.name}: panorama {pano.image.name} is {why}; skipped")
                out.skipped.append(pano.name)
            else:
                out.frames.append(
                    zind_frame(
                        pano,
                        image,
                        camera,
                        supersample=supersample,
                        tripod_margin_deg=tripod_margin_deg,
                        index=len(out.frames),
                    )
                )
                out.names.append(pano.name)
                out.camera_heights.append(pano.camera_height)
            bar.advance(job)
    return out
