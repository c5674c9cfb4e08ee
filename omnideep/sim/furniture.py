"""Clutter and wall objects, each a function that builds :class:`MeshPart` s.

Every builder places an object at a floor pose ``(x, y, yaw)`` (world metres, radians) with a
size ``(w, d, h)``: in the object's own frame it spans ``x`` in ``[-w/2, w/2]`` (its width),
``y`` in ``[-d/2, d/2]`` with its **front towards -y** and its back towards +y (so an object
against a wall has its local +y pointing into the wall), and ``z`` in ``[0, h]``.
It returns a :class:`Piece`: the mesh parts plus the footprint that blocks the floor.

Semantic classes (thesis ch. 4 and 7.4): furniture, plants, people, boxes and bins are
``clutter``; pillars are structure (``vertical``, object id 0); boards, placards and posters
hang on walls and are ``vertical`` too (each with its own object id). Triangle counts stay
small (a chair is 6 boxes, a person 7 parts, a plant a pot plus two blobs).

:data:`CATALOGUE` lists the free-standing kinds with their size ranges and where they go;
the placer in :mod:`omnideep.sim.building` draws from it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from omnideep.classes import SEMANTIC
from omnideep.sim.appearance import Surface
from omnideep.sim.scene import MeshPart, box_part

__all__ = [
    "Footprint",
    "Piece",
    "FurnitureSpec",
    "CATALOGUE",
    "prism_part",
    "blob_part",
    "table",
    "chair",
    "cabinet",
    "shelf",
    "plant",
    "person",
    "cardboard_boxes",
    "bin_",
    "pillar",
    "wall_panel",
]

CLUTTER = SEMANTIC.index("clutter")
VERTICAL = SEMANTIC.index("vertical")


@dataclass(frozen=True)
class Footprint:
    """An oriented rectangle on the floor: centre ``(x, y)``, half sizes along the object's
    own axes, ``yaw`` (metres, radians)."""

    x: float
    y: float
    half_w: float
    half_d: float
    yaw: float

    def corners(self) -> np.ndarray:
        """``(4, 2)`` world corners."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], np.float64) * (
            self.half_w,
            self.half_d,
        )
        return np.stack(
            [
                self.x + c * local[:, 0] - s * local[:, 1],
                self.y + s * local[:, 0] + c * local[:, 1],
            ],
            1,
        )


@dataclass
class Piece:
    """A built object: its mesh parts and the floor area it blocks (None: blocks nothing)."""

    parts: list[MeshPart]
    footprint: Footprint | None


Materials = Mapping[Surface, int]


class _Frame:
    """Boxes in an object's local frame (see the module docstring), placed in the world."""

    def __init__(self, x: float, y: float, yaw: float) -> None:
        self.x, self.y, self.yaw = x, y, yaw

    def box(self, lo, hi, *, semantic: int, object_id: int, material: int) -> MeshPart:
        return box_part(
            (self.x + lo[0], self.y + lo[1], lo[2]),
            (self.x + hi[0], self.y + hi[1], hi[2]),
            semantic=semantic,
            object_id=object_id,
            material=material,
            yaw=self.yaw,
            pivot=(self.x, self.y),
        )

    def place(self, part: MeshPart, dx: float = 0.0, dy: float = 0.0) -> MeshPart:
        """Move a part built around the local origin to local ``(dx, dy)`` and into the world."""
        v = part.vertices.astype(np.float64)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        lx, ly = v[:, 0] + dx, v[:, 1] + dy
        v[:, 0], v[:, 1] = self.x + c * lx - s * ly, self.y + s * lx + c * ly
        return MeshPart(
            v.astype(np.float32), part.triangles, part.semantic, part.object_id, part.material
        )


def prism_part(
    radius_x: float,
    radius_y: float,
    z0: float,
    z1: float,
    *,
    sides: int,
    semantic: int,
    object_id: int,
    material: int,
    top_scale: float = 1.0,
) -> MeshPart:
    """A closed ``sides``-gon prism (or frustum, ``top_scale`` != 1) around the origin's
    vertical axis from ``z0`` to ``z1`` metres; faces wind outwards."""
    if sides < 3 or z1 <= z0:
        raise ValueError(
            f"prism_part: need sides >= 3 and z1 > z0, got sides={sides}, z0={z0}, z1={z1}"
        )
    a = np.arange(sides) * 2 * np.pi / sides
    ring = np.stack([radius_x * np.cos(a), radius_y * np.sin(a)], 1)
    bottom = np.concatenate([ring, np.full((sides, 1), z0)], 1)
    top = np.concatenate([ring * top_scale, np.full((sides, 1), z1)], 1)
    verts = np.concatenate([bottom, top, [[0, 0, z0], [0, 0, z1]]])
    k = np.arange(sides)
    k1 = (k + 1) % sides
    cb, ct = 2 * sides, 2 * sides + 1
    tris = np.concatenate(
        [
            np.stack([k, k1, sides + k1], 1),
            np.stack([k, sides + k1, sides + k], 1),
            np.stack([np.full(sides, cb), k1, k], 1),
            np.stack([np.full(sides, ct), sides + k, sides + k1], 1),
        ]
    )
    return MeshPart(verts, tris, semantic, object_id, material)


_ICO_V = None
_ICO_F = None


def _icosahedron() -> tuple[np.ndarray, np.ndarray]:
    global _ICO_V, _ICO_F
    if _ICO_V is None:
        p = (1 + 5**0.5) / 2
        v = np.array(
            [
                [-1, p, 0],
                [1, p, 0],
                [-1, -p, 0],
                [1, -p, 0],
                [0, -1, p],
                [0, 1, p],
                [0, -1, -p],
                [0, 1, -p],
                [p, 0, -1],
                [p, 0, 1],
                [-p, 0, -1],
                [-p, 0, 1],
            ],
            np.float64,
        )
        _ICO_V = v / np.linalg.norm(v, axis=1, keepdims=True)
        _ICO_F = np.array(
            [
                [0, 11, 5],
                [0, 5, 1],
                [0, 1, 7],
                [0, 7, 10],
                [0, 10, 11],
                [1, 5, 9],
                [5, 11, 4],
                [11, 10, 2],
                [10, 7, 6],
                [7, 1, 8],
                [3, 9, 4],
                [3, 4, 2],
                [3, 2, 6],
                [3, 6, 8],
                [3, 8, 9],
                [4, 9, 5],
                [2, 4, 11],
                [6, 2, 10],
                [8, 6, 7],
                [9, 8, 1],
            ],
            np.int32,
        )
    return _ICO_V, _ICO_F


def blob_part(
    center: tuple[float, float, float],
    radii: tuple[float, float, float],
    *,
    semantic: int,
    object_id: int,
    material: int,
) -> MeshPart:
    """A low-poly ellipsoid (an icosahedron, 20 triangles) at ``center`` with ``radii``."""
    v, f = _icosahedron()
    return MeshPart(v * np.asarray(radii) + np.asarray(center), f, semantic, object_id, material)


# --------------------------------------------------------------------------------------
# free-standing objects
# --------------------------------------------------------------------------------------

Size = tuple[float, float, float]


def _footprint(x: float, y: float, yaw: float, w: float, d: float) -> Footprint:
    return Footprint(x, y, w / 2, d / 2, yaw)


def table(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A table or desk: a top slab on four legs (``size`` = width, depth, height)."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    top, leg = mats[Surface.WOOD], mats[Surface.METAL]
    kw = dict(semantic=CLUTTER, object_id=object_id)
    parts = [f.box((-w / 2, -d / 2, h - 0.03), (w / 2, d / 2, h), material=top, **kw)]
    lx, ly, s = w / 2 - 0.06, d / 2 - 0.06, 0.025
    for sx in (-1, 1):
        for sy in (-1, 1):
            parts.append(
                f.box(
                    (sx * lx - s, sy * ly - s, 0.0),
                    (sx * lx + s, sy * ly + s, h - 0.03),
                    material=leg,
                    **kw,
                )
            )
    return Piece(parts, _footprint(x, y, yaw, w, d))


def chair(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A chair: seat on four legs with a backrest at its back (+y); ``size`` = width, depth,
    backrest height (the seat is at 0.45 m)."""
    w, d, h = size
    seat_h = 0.45
    f = _Frame(x, y, yaw)
    cloth, leg = mats[Surface.FABRIC], mats[Surface.METAL]
    kw = dict(semantic=CLUTTER, object_id=object_id)
    parts = [f.box((-w / 2, -d / 2, seat_h - 0.05), (w / 2, d / 2, seat_h), material=cloth, **kw)]
    s = 0.018
    for sx in (-1, 1):
        for sy in (-1, 1):
            cx, cy = sx * (w / 2 - 0.04), sy * (d / 2 - 0.04)
            parts.append(
                f.box((cx - s, cy - s, 0.0), (cx + s, cy + s, seat_h - 0.05), material=leg, **kw)
            )
    parts.append(f.box((-w / 2, d / 2 - 0.05, seat_h), (w / 2, d / 2, h), material=cloth, **kw))
    return Piece(parts, _footprint(x, y, yaw, w, d))


def cabinet(
    x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials
) -> Piece:
    """A cabinet or filing cabinet: a body, a front panel with a seam, a handle."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    body, front = mats[Surface.METAL], mats[Surface.WOOD]
    kw = dict(semantic=CLUTTER, object_id=object_id)
    parts = [
        f.box((-w / 2, -d / 2 + 0.02, 0.0), (w / 2, d / 2, h), material=body, **kw),
        f.box(
            (-w / 2 + 0.01, -d / 2, 0.08), (-0.005, -d / 2 + 0.02, h - 0.02), material=front, **kw
        ),
        f.box((0.005, -d / 2, 0.08), (w / 2 - 0.01, -d / 2 + 0.02, h - 0.02), material=front, **kw),
        f.box((0.02, -d / 2 - 0.02, h * 0.5), (0.04, -d / 2, h * 0.5 + 0.12), material=body, **kw),
    ]
    return Piece(parts, _footprint(x, y, yaw, w, d))


def shelf(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """An open shelf: two sides, a back, boards, and a row of books on each board."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    wood, books = mats[Surface.WOOD], mats[Surface.POSTER]
    kw = dict(semantic=CLUTTER, object_id=object_id)
    parts = [
        f.box((-w / 2, -d / 2, 0.0), (-w / 2 + 0.02, d / 2, h), material=wood, **kw),
        f.box((w / 2 - 0.02, -d / 2, 0.0), (w / 2, d / 2, h), material=wood, **kw),
        f.box((-w / 2 + 0.02, d / 2 - 0.015, 0.0), (w / 2 - 0.02, d / 2, h), material=wood, **kw),
    ]
    n = max(2, int(h / 0.38))
    for k in range(n + 1):
        z = 0.05 + k * (h - 0.07) / n
        parts.append(
            f.box(
                (-w / 2 + 0.02, -d / 2, z),
                (w / 2 - 0.02, d / 2 - 0.015, z + 0.02),
                material=wood,
                **kw,
            )
        )
        if k < n:
            # books: a block filling part of the board, its height a fraction of the gap
            gap = (h - 0.07) / n - 0.03
            frac = 0.35 + 0.6 * ((k * 0.618) % 1.0)
            parts.append(
                f.box(
                    (-w / 2 + 0.03, -d / 2 + 0.04, z + 0.02),
                    (
                        -w / 2 + 0.03 + frac * (w - 0.06),
                        d / 2 - 0.03,
                        z + 0.02 + gap * (0.6 + 0.35 * ((k * 0.381) % 1.0)),
                    ),
                    material=books,
                    **kw,
                )
            )
    return Piece(parts, _footprint(x, y, yaw, w, d))


def plant(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A potted plant: a tapered pot and two leafy blobs (``size``: pot width, -, height)."""
    w, _, h = size
    f = _Frame(x, y, yaw)
    kw = dict(semantic=CLUTTER, object_id=object_id)
    r = w / 2
    pot_h = min(0.45, 0.3 * h)
    parts = [
        f.place(
            prism_part(
                r * 0.75,
                r * 0.75,
                0.0,
                pot_h,
                sides=8,
                material=mats[Surface.POT],
                top_scale=1.3,
                **kw,
            )
        ),
        f.place(
            blob_part(
                (0, 0, pot_h + (h - pot_h) * 0.35),
                (r * 1.6, r * 1.5, (h - pot_h) * 0.4),
                material=mats[Surface.PLANT],
                **kw,
            )
        ),
        f.place(
            blob_part(
                (0.05, -0.03, pot_h + (h - pot_h) * 0.75),
                (r * 1.1, r * 1.2, (h - pot_h) * 0.3),
                material=mats[Surface.PLANT],
                **kw,
            )
        ),
    ]
    return Piece(parts, _footprint(x, y, yaw, 3.2 * r, 3.2 * r))  # the foliage overhangs the pot


def person(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A standing person facing -y: legs, torso, arms, neck and head (``size``: shoulder
    width, body depth, height)."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    kw = dict(semantic=CLUTTER, object_id=object_id)
    cloth, skin, trousers = mats[Surface.CLOTHING], mats[Surface.SKIN], mats[Surface.FABRIC]
    leg_h, torso_h, head_r = 0.47 * h, 0.30 * h, 0.065 * h
    parts = [
        f.box((-w * 0.3, -d * 0.3, 0.0), (-0.02, d * 0.3, leg_h), material=trousers, **kw),
        f.box((0.02, -d * 0.3, 0.0), (w * 0.3, d * 0.3, leg_h), material=trousers, **kw),
        f.place(
            prism_part(
                w * 0.38,
                d * 0.5,
                leg_h,
                leg_h + torso_h,
                sides=8,
                material=cloth,
                top_scale=1.1,
                **kw,
            )
        ),
        f.box(
            (-w / 2, -d * 0.25, leg_h * 0.9),
            (-w * 0.4, d * 0.25, leg_h + torso_h * 0.95),
            material=cloth,
            **kw,
        ),
        f.box(
            (w * 0.4, -d * 0.25, leg_h * 0.9),
            (w / 2, d * 0.25, leg_h + torso_h * 0.95),
            material=cloth,
            **kw,
        ),
        f.place(
            prism_part(
                0.05, 0.05, leg_h + torso_h, h - 2 * head_r + 0.02, sides=6, material=skin, **kw
            )
        ),
        f.place(
            blob_part((0, 0, h - head_r), (head_r * 0.9, head_r, head_r * 1.1), material=skin, **kw)
        ),
    ]
    return Piece(parts, _footprint(x, y, yaw, w, max(d, 0.3)))


def cardboard_boxes(
    x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials
) -> Piece:
    """A stack of one to three cardboard boxes, each a bit smaller and turned (``size`` of the
    bottom one; the stack height is ``h`` times the number of boxes)."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    kw = dict(semantic=CLUTTER, object_id=object_id, material=mats[Surface.CARDBOARD])
    count = 1 + int((w * 97.0 + d * 31.0) % 3)  # deterministic in the drawn size
    parts, z = [], 0.0
    for k in range(count):
        s = 1.0 - 0.12 * k
        off = 0.03 * (k % 2)
        parts.append(
            f.box((-w * s / 2 + off, -d * s / 2, z), (w * s / 2 + off, d * s / 2, z + h * s), **kw)
        )
        z += h * s
    return Piece(parts, _footprint(x, y, yaw, w, d))


def bin_(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A waste bin: an octagonal, slightly flared tub."""
    w, _, h = size
    part = prism_part(
        w / 2 * 0.85,
        w / 2 * 0.85,
        0.0,
        h,
        sides=8,
        semantic=CLUTTER,
        object_id=object_id,
        material=mats[Surface.PLASTIC],
        top_scale=1.15,
    )
    return Piece([_Frame(x, y, yaw).place(part)], _footprint(x, y, yaw, w, w))


def pillar(x: float, y: float, yaw: float, size: Size, *, object_id: int, mats: Materials) -> Piece:
    """A structural pillar from the floor to height ``h``: round (12 sides) when ``w == d``
    is below 0.4 m, else square. Structure: semantic ``vertical``, object id 0 by convention
    (``object_id`` is accepted for a uniform signature and stored)."""
    w, d, h = size
    f = _Frame(x, y, yaw)
    kw = dict(semantic=VERTICAL, object_id=object_id, material=mats[Surface.PILLAR])
    if w < 0.4:
        part = f.place(prism_part(w / 2, d / 2, 0.0, h, sides=12, **kw))
    else:
        part = f.box((-w / 2, -d / 2, 0.0), (w / 2, d / 2, h), **kw)
    return Piece([part], _footprint(x, y, yaw, w, d))


def wall_panel(
    x: float,
    y: float,
    yaw: float,
    width: float,
    height: float,
    z0: float,
    *,
    object_id: int,
    material: int,
    frame_material: int | None = None,
    thickness: float = 0.015,
) -> Piece:
    """A board, placard or poster on a wall: a thin box whose back is at ``(x, y)`` on the wall
    face, facing along ``yaw`` (the wall's normal), from ``z0`` to ``z0 + height``; with
    ``frame_material`` a whiteboard-style rim. Semantic ``vertical``; blocks no floor."""
    # local frame: front towards -y, so turn the object to face yaw: local -y = (cos yaw, sin yaw)
    f = _Frame(x, y, yaw + np.pi / 2)
    kw = dict(semantic=VERTICAL, object_id=object_id)
    parts = [
        f.box((-width / 2, -thickness, z0), (width / 2, 0.0, z0 + height), material=material, **kw)
    ]
    if frame_material is not None:
        r = 0.025
        for lo, hi in (
            ((-width / 2 - r, -thickness - 0.01, z0 - r), (width / 2 + r, 0.0, z0)),
            (
                (-width / 2 - r, -thickness - 0.01, z0 + height),
                (width / 2 + r, 0.0, z0 + height + r),
            ),
            ((-width / 2 - r, -thickness - 0.01, z0), (-width / 2, 0.0, z0 + height)),
            ((width / 2, -thickness - 0.01, z0), (width / 2 + r, 0.0, z0 + height)),
        ):
            parts.append(f.box(lo, hi, material=frame_material, **kw))
    return Piece(parts, None)


# --------------------------------------------------------------------------------------
# the catalogue the placer draws from
# --------------------------------------------------------------------------------------

Builder = Callable[..., Piece]


@dataclass(frozen=True)
class FurnitureSpec:
    """A kind of free-standing object for the placer.

    Attributes:
        builder: the function building it.
        width, depth, height: ``(lo, hi)`` size ranges, metres.
        wall: True if it stands with its back against a wall; False if it stands free.
        weight: relative frequency in rooms.
        corridor: True if it may stand in corridors (shallow objects only).
        hall: True if it may stand in halls.
    """

    builder: Builder
    width: tuple[float, float]
    depth: tuple[float, float]
    height: tuple[float, float]
    wall: bool
    weight: float
    corridor: bool = False
    hall: bool = False

    def draw_size(self, rng: np.random.Generator) -> Size:
        return (
            float(rng.uniform(*self.width)),
            float(rng.uniform(*self.depth)),
            float(rng.uniform(*self.height)),
        )


DESK = FurnitureSpec(table, (1.2, 1.8), (0.6, 0.85), (0.72, 0.76), wall=True, weight=3.0)
TABLE = FurnitureSpec(
    table, (1.4, 2.4), (0.8, 1.1), (0.72, 0.76), wall=False, weight=0.0, hall=True
)
CHAIR = FurnitureSpec(
    chair, (0.42, 0.5), (0.42, 0.5), (0.8, 0.95), wall=False, weight=0.0, hall=True
)
CABINET = FurnitureSpec(
    cabinet, (0.8, 1.2), (0.4, 0.6), (0.75, 2.0), wall=True, weight=2.0, corridor=True
)
SHELF = FurnitureSpec(shelf, (0.8, 1.6), (0.3, 0.42), (1.5, 2.1), wall=True, weight=2.0)
PLANT = FurnitureSpec(
    plant, (0.3, 0.5), (0.3, 0.5), (0.8, 1.7), wall=True, weight=1.0, corridor=True, hall=True
)
PERSON = FurnitureSpec(
    person, (0.42, 0.5), (0.24, 0.3), (1.55, 1.9), wall=False, weight=0.0, hall=True
)
BOXES = FurnitureSpec(
    cardboard_boxes, (0.3, 0.7), (0.3, 0.6), (0.25, 0.5), wall=True, weight=1.0, hall=True
)
BIN = FurnitureSpec(
    bin_, (0.28, 0.4), (0.28, 0.4), (0.35, 0.55), wall=True, weight=1.0, corridor=True, hall=True
)
PILLAR = FurnitureSpec(
    pillar, (0.3, 0.6), (0.3, 0.6), (2.0, 2.0), wall=False, weight=0.0, hall=True
)

#: Every free-standing kind.
CATALOGUE: tuple[FurnitureSpec, ...] = (
    DESK,
    TABLE,
    CHAIR,
    CABINET,
    SHELF,
    PLANT,
    PERSON,
    BOXES,
    BIN,
    PILLAR,
)
