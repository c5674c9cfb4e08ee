"""Synthetic perception for the behavior tests: a 2D world of free cells seen from a pose."""

from __future__ import annotations

import math

import numpy as np

from omnideep.navigation.perception import Percept, birdseye_xy, panorama_azimuths
from omnideep.sim.robot import wrap_angle


class World2D:
    """A boolean free raster (world frame, lower-left origin) and door posts.

    Args:
        free: ``(rows, cols)`` bool, row ``j`` is ``y = (j + 0.5) * res``.
        res: metres per cell.
        posts: ``(K, 2, 2)`` world positions of each door's (left-as-approached, right) posts.
    """

    #: The bird's-eye views it renders: 6 m across.
    size = (80, 80)
    resolution = 0.075

    def __init__(self, free: np.ndarray, res: float, posts: np.ndarray | None = None) -> None:
        self.free = free
        self.res = res
        self.posts = np.zeros((0, 2, 2)) if posts is None else np.asarray(posts, float)

    def birdseye(self, pose, blind=0.55) -> np.ndarray:
        size, resolution = self.size, self.resolution
        x, y = birdseye_xy(size, resolution)
        c, s = math.cos(pose[2]), math.sin(pose[2])
        wx = pose[0] + c * x - s * y
        wy = pose[1] + s * x + c * y
        i = np.floor(wx / self.res).astype(int)
        j = np.floor(wy / self.res).astype(int)
        rows, cols = self.free.shape
        inside = (i >= 0) & (i < cols) & (j >= 0) & (j < rows)
        out = np.zeros(size, np.float32)
        out[inside] = self.free[j[inside], i[inside]]
        # Occlusion: floor behind a wall is not seen (the wall's pixels land beyond it).
        t = np.linspace(0.0, 1.0, 32)[:, None, None]
        si = np.floor((pose[0] + t * (wx - pose[0])) / self.res).astype(int)
        sj = np.floor((pose[1] + t * (wy - pose[1])) / self.res).astype(int)
        ok = (si >= 0) & (si < cols) & (sj >= 0) & (sj < rows)
        seen = np.where(
            ok, self.free[np.clip(sj, 0, rows - 1), np.clip(si, 0, cols - 1)], False
        ).all(axis=0)
        out[~seen] = 0.0
        out[np.hypot(x, y) < blind] = np.nan
        return out

    def visible(self, a, b, skip=0.3) -> bool:
        """Whether the straight line from ``a`` to ``b`` crosses only free cells (the last
        ``skip`` metres, the door's own frame, excepted)."""
        d = np.asarray(b, float) - np.asarray(a, float)
        length = float(np.hypot(*d))
        if length <= skip:
            return True
        t = np.linspace(0.0, (length - skip) / length, max(int(length / (0.5 * self.res)), 2))
        pts = np.asarray(a, float)[None] + t[:, None] * d[None]
        i, j = (
            np.floor(pts[:, 0] / self.res).astype(int),
            np.floor(pts[:, 1] / self.res).astype(int),
        )
        rows, cols = self.free.shape
        if np.any((i < 0) | (i >= cols) | (j < 0) | (j >= rows)):
            return False
        return bool(self.free[j, i].all())

    def door_columns(self, pose, width=256, noise=0.0, rng=None) -> np.ndarray:
        az = panorama_azimuths(width)
        prob = np.zeros(width)
        for p1, p2 in self.posts:
            if not self.visible(pose[:2], (p1 + p2) / 2):
                continue
            b1 = math.atan2(p1[1] - pose[1], p1[0] - pose[0]) - pose[2]
            b2 = math.atan2(p2[1] - pose[1], p2[0] - pose[0]) - pose[2]
            if noise:
                b1 += rng.normal(0, noise)
                b2 += rng.normal(0, noise)
            half = float(wrap_angle(b1 - b2)) / 2
            mid = float(wrap_angle(b2 + half))
            prob[np.abs(wrap_angle(az - mid)) <= abs(half)] = 1.0
        return prob

    def percept(self, pose, odometry, time, place="corridor", **kw) -> Percept:
        from omnideep.classes import PLACE

        p = np.zeros(len(PLACE))
        p[PLACE.index(place)] = 1.0
        return Percept(
            time=time,
            odometry=np.asarray(odometry, float),
            free=self.birdseye(pose),
            resolution=self.resolution,
            place=p,
            door_prob=self.door_columns(pose, **kw),
            door_azimuth=panorama_azimuths(256),
        )


def corridor_world(length=20.0, width=2.0, res=0.05) -> World2D:
    """A corridor along world x, from x = 0 to ``length``, ``y`` in ``[1, 1 + width]``, walls around."""
    rows, cols = int((width + 2) / res), int(length / res)
    free = np.zeros((rows, cols), bool)
    y = (np.arange(rows) + 0.5) * res
    free[(y > 1.0) & (y < 1.0 + width), :] = True
    free[:, : int(0.2 / res)] = False
    free[:, -int(0.2 / res) :] = False
    return World2D(free, res)


def box_edges(cx: float, cy: float, wx: float, wy: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """The four edges of an axis-aligned box centred at ``(cx, cy)`` (robot frame, metres)."""
    c = np.array(
        [[cx - wx / 2, cy - wy / 2], [cx + wx / 2, cy - wy / 2], [cx + wx / 2, cy + wy / 2], [cx - wx / 2, cy + wy / 2]]
    )
    return [(c[k], c[(k + 1) % 4]) for k in range(4)]


def laser_scan(
    edges: list[tuple[np.ndarray, np.ndarray]], azimuths: np.ndarray, *, mount_x: float, max_range: float
) -> np.ndarray:
    """``(N,)`` ranges from a scanner at ``(mount_x, 0)`` (robot frame) to the nearest edge
    along each azimuth, ``max_range`` where none is hit."""
    origin = np.array([mount_x, 0.0])
    out = np.full(np.shape(azimuths), float(max_range))
    for k, a in enumerate(azimuths):
        d = np.array([math.cos(a), math.sin(a)])
        for p, q in edges:
            e = q - p
            den = d[0] * -e[1] - d[1] * -e[0]
            if abs(den) < 1e-12:
                continue
            w = p - origin
            t = (w[0] * -e[1] - w[1] * -e[0]) / den
            s = (d[0] * w[1] - d[1] * w[0]) / den
            if t > 0 and 0 <= s <= 1:
                out[k] = min(out[k], t)
    return out
