"""A tiny synthetic floor plan and its local views, for the mapping tests (no simulator)."""

from __future__ import annotations

import numpy as np

from omnideep.mapping.inverse_sensor import inverse_sensor_birdseye
from omnideep.mapping.occupancy import GridSpec, sample_local

RES = 0.05
LOCAL_SIZE = (80, 80)
VIEW_RADIUS = 1.9


def tiny_world() -> tuple[GridSpec, np.ndarray]:
    """A 6 x 4 m floor plan (5 cm cells) with 0.2 m walls, an interior wall with a gap and
    three boxes placed asymmetrically; returns the grid and its ``[j, i]`` free mask."""
    spec = GridSpec.covering(0.0, 0.0, 6.0, 4.0, RES)
    free = np.zeros(spec.shape, dtype=bool)
    free[4:-4, 4:-4] = True
    free[:, 70:74] = False  # interior wall at x = 3.5 .. 3.7 m
    free[30:50, 70:74] = True  # its 1 m gap at y = 1.5 .. 2.5 m
    free[10:22, 20:34] = False  # box at x = 1.0 .. 1.7, y = 0.5 .. 1.1
    free[56:70, 40:48] = False  # box at x = 2.0 .. 2.4, y = 2.8 .. 3.5
    free[20:26, 104:114] = False  # box at x = 5.2 .. 5.7, y = 1.0 .. 1.3
    return spec, free


def local_view(spec: GridSpec, free: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The vision inverse sensor model of a perfect free-space segmentation seen at ``pose``:
    cells within :data:`VIEW_RADIUS` on lines of sight not yet blocked by an obstacle (the
    first obstacle on each is seen), 720 lines of sight marched every 2.5 cm."""
    seen = sample_local(
        free.astype(np.float32), spec, np.asarray(pose, float), LOCAL_SIZE, RES, fill=0.0
    )
    rows, cols = LOCAL_SIZE
    az = np.linspace(-np.pi, np.pi, 720, endpoint=False)
    r = np.arange(1, int(VIEW_RADIUS / (RES / 2)) + 1) * (RES / 2)
    row = np.rint((rows - 1) / 2 - np.cos(az)[:, None] * r / RES).astype(int)
    col = np.rint((cols - 1) / 2 - np.sin(az)[:, None] * r / RES).astype(int)
    blocked = np.cumsum(seen[row, col] < 0.5, axis=1)
    visible = np.zeros(LOCAL_SIZE, dtype=bool)
    visible[(rows - 1) // 2, (cols - 1) // 2] = True
    first = blocked - (seen[row, col] < 0.5) == 0  # nothing blocked before this sample
    visible[row[first], col[first]] = True
    return inverse_sensor_birdseye(0.05 + 0.9 * seen, RES, valid=visible)


def tour() -> np.ndarray:
    """``(T, 3)`` poses of a loop through both halves of the tiny world (about 8 m, 5 cm steps)."""
    corners = np.array(
        [
            [0.8, 2.0],
            [2.6, 2.0],
            [3.1, 2.0],
            [4.3, 2.0],
            [4.8, 2.9],
            [5.5, 2.0],
            [4.8, 0.6],
            [4.0, 2.0],
            [3.0, 2.0],
            [0.8, 2.2],
        ]
    )
    pts = [corners[0]]
    for a, b in zip(corners[:-1], corners[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / 0.05)), 1)
        pts.extend(a + (b - a) * (k / n) for k in range(1, n + 1))
    pts = np.array(pts)
    d = np.gradient(pts, axis=0)
    return np.column_stack([pts, np.arctan2(d[:, 1], d[:, 0])])
