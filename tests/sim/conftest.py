"""Small hand-built worlds for the sensor, trajectory and simulator tests.

* :func:`box_room`: an empty rectangular room (floor, ceiling, four walls with their own
  materials) as a :class:`Scene`;
* :func:`normal_shader`: a world-fixed stand-in for ``appearance.shade`` (material colour,
  a checker of the hit point, brighter on horizontal surfaces);
* :class:`GridWorld`: a two-room-and-corridor building with doorways that offers the
  ``Building`` interface (``scene``, ``place_at``, ``is_free``, maps, waypoints, doors), with
  exact geometric collision checks against its wall boxes.
"""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import PLACE, SEMANTIC
from omnideep.sim.scene import MeshPart, Scene, box_part

FLOOR, VERTICAL, CLUTTER, CEILING = (
    SEMANTIC.index(k) for k in ("floor", "vertical", "clutter", "ceiling")
)

_COLOURS = np.array(
    [
        [0.5, 0.4, 0.3],
        [0.9, 0.9, 0.9],
        [0.8, 0.2, 0.2],
        [0.2, 0.8, 0.2],
        [0.2, 0.2, 0.8],
        [0.8, 0.8, 0.2],
        [0.3, 0.6, 0.7],
    ],
    np.float32,
)


def box_room_parts(
    width: float = 8.0, depth: float = 6.0, height: float = 2.8, t: float = 0.1
) -> list[MeshPart]:
    """Floor (material 0), ceiling (1), walls x=0 (2), x=width (3), y=0 (4), y=depth (5)."""
    return [
        box_part(
            (-t, -t, -t), (width + t, depth + t, 0.0), semantic=FLOOR, object_id=0, material=0
        ),
        box_part(
            (-t, -t, height),
            (width + t, depth + t, height + t),
            semantic=CEILING,
            object_id=0,
            material=1,
        ),
        box_part((-t, 0, 0), (0, depth, height), semantic=VERTICAL, object_id=0, material=2),
        box_part(
            (width, 0, 0), (width + t, depth, height), semantic=VERTICAL, object_id=0, material=3
        ),
        box_part((0, -t, 0), (width, 0, height), semantic=VERTICAL, object_id=0, material=4),
        box_part(
            (0, depth, 0), (width, depth + t, height), semantic=VERTICAL, object_id=0, material=5
        ),
    ]


def box_room(
    width: float = 8.0, depth: float = 6.0, height: float = 2.8, extra: list[MeshPart] | None = None
) -> Scene:
    return Scene(box_room_parts(width, depth, height) + list(extra or []), nthreads=1)


def normal_shader(hits, origins, directions, rng) -> np.ndarray:
    """World-fixed radiance: material colour x (checker of the hit point) x (brighter if horizontal)."""
    c = _COLOURS[np.clip(hits.material, 0, len(_COLOURS) - 1)]
    p = hits.point
    checker = (np.floor(p[:, 0] * 2) + np.floor(p[:, 1] * 2) + np.floor(p[:, 2] * 2)) % 2
    r = c * (0.35 + 0.25 * checker + 0.4 * np.abs(hits.normal[:, 2]))[:, None]
    r[~hits.hit] = 0.0
    return r.astype(np.float32)


@pytest.fixture
def room() -> Scene:
    return box_room()


@pytest.fixture
def shader():
    return normal_shader


@pytest.fixture(scope="session")
def make_box_room():
    """:func:`box_room` (a factory fixture, so that tests need not import this module)."""
    return box_room


class GridWorld:
    """A 12 x 8 m building: a corridor (y < 2) under two rooms, a 1 m doorway into each.

    The left room (x < 6) is a ``room``, the right one a 6 x 5.85 m ``open_space``; cells
    within 0.6 m of a doorway's centre are ``doorway``. Walls are boxes; ``is_free`` measures
    the exact distance from a point to every wall box.
    """

    width, depth, height = 12.0, 8.0, 2.8
    wall = 0.15
    map_resolution = 0.05
    map_origin = (0.0, 0.0)
    ceiling_height = 2.8

    def __init__(self) -> None:
        self._scenes: dict[int, Scene] = {}
        w, d, t = self.width, self.depth, self.wall
        y0 = 2.0  # corridor / rooms wall
        doors = [(2.5, 3.5), (8.0, 9.0)]
        boxes = [
            (-t, 0, 0, d),  # x0, x1, y0, y1 of wall footprints
            (w, w + t, 0, d),
            (0, w, -t, 0),
            (0, w, d, d + t),
            (6.0 - t / 2, 6.0 + t / 2, y0, d),  # between the rooms
            (0, doors[0][0], y0, y0 + t),
            (doors[0][1], doors[1][0], y0, y0 + t),
            (doors[1][1], w, y0, y0 + t),
        ]
        self.boxes = np.array(boxes, np.float64)
        self.door_centres = np.array([[(a + b) / 2, y0 + t / 2] for a, b in doors])
        self.parts = [
            box_part((-t, -t, -t), (w + t, d + t, 0.0), semantic=FLOOR, object_id=0, material=0),
            box_part(
                (-t, -t, self.height),
                (w + t, d + t, self.height + t),
                semantic=CEILING,
                object_id=0,
                material=1,
            ),
        ]
        for k, (x0, x1, b0, b1) in enumerate(boxes):
            self.parts.append(
                box_part(
                    (x0, b0, 0),
                    (x1, b1, self.height),
                    semantic=VERTICAL,
                    object_id=0,
                    material=2 + k % 4,
                )
            )
        self.parts.append(
            box_part((1.0, 5.0, 0), (2.0, 5.8, 0.75), semantic=CLUTTER, object_id=7, material=6)
        )
        self.boxes = np.concatenate([self.boxes, [[1.0, 2.0, 5.0, 5.8]]])
        self.doors = np.array(
            [
                [10 + k, cx, cy, np.pi / 2, 1.0, np.pi / 2, 2]
                for k, (cx, cy) in enumerate(self.door_centres)
            ],
            np.float32,
        )
        rows, cols = int(d / self.map_resolution), int(w / self.map_resolution)
        j, i = np.mgrid[0:rows, 0:cols]
        xy = np.stack(
            [(i + 0.5) * self.map_resolution, (j + 0.5) * self.map_resolution], axis=-1
        ).reshape(-1, 2)
        self.free_map = (self._box_distance(xy) > self.map_resolution / 2).reshape(rows, cols)
        self.place_map = self.place_at(xy).reshape(rows, cols)
        self.waypoints = np.array(
            [
                [1.5, 1.0, 1],
                [6.0, 1.0, 1],
                [10.5, 1.0, 1],
                [3.0, 2.1, 2],
                [8.5, 2.1, 2],
                [3.0, 4.0, 0],
                [4.5, 6.5, 0],
                [9.0, 5.0, 3],
                [10.5, 7.0, 3],
            ],
            np.float32,
        )

    def _box_distance(self, xy: np.ndarray) -> np.ndarray:
        x, y = xy[:, 0:1], xy[:, 1:2]
        b = self.boxes
        dx = np.maximum(np.maximum(b[None, :, 0] - x, x - b[None, :, 1]), 0.0)
        dy = np.maximum(np.maximum(b[None, :, 2] - y, y - b[None, :, 3]), 0.0)
        return np.hypot(dx, dy).min(axis=1)

    def scene(self, nthreads: int = 0) -> Scene:
        if nthreads not in self._scenes:
            self._scenes[nthreads] = Scene(self.parts, nthreads=nthreads)
        return self._scenes[nthreads]

    def place_at(self, xy: np.ndarray) -> np.ndarray:
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        place = np.where(
            xy[:, 1] < 2.0,
            PLACE.index("corridor"),
            np.where(xy[:, 0] < 6.0, PLACE.index("room"), PLACE.index("open_space")),
        )
        near_door = (
            np.hypot(
                xy[:, None, 0] - self.door_centres[None, :, 0],
                xy[:, None, 1] - self.door_centres[None, :, 1],
            ).min(axis=1)
            < 0.6
        )
        place = np.where(near_door, PLACE.index("doorway"), place)
        outside = (
            (xy[:, 0] < 0) | (xy[:, 0] > self.width) | (xy[:, 1] < 0) | (xy[:, 1] > self.depth)
        )
        return np.where(outside, 255, place).astype(np.uint8)

    def is_free(self, xy: np.ndarray, radius: float) -> np.ndarray:
        xy = np.asarray(xy, np.float64).reshape(-1, 2)
        inside = (
            (xy[:, 0] >= radius)
            & (xy[:, 0] <= self.width - radius)
            & (xy[:, 1] >= radius)
            & (xy[:, 1] <= self.depth - radius)
        )
        return inside & (self._box_distance(xy) >= radius)


@pytest.fixture(scope="session")
def grid_world() -> GridWorld:
    return GridWorld()
