"""Iterative RANSAC plane segmentation of a point cloud and plane classification (thesis 2.4.2).

Segmentation (:func:`fit_planes`) is the thesis's iterative RANSAC: fit the plane with the
most inliers, keep its largest connected patch (:func:`largest_patch`), remove those
inliers, refit on the rest, and stop when the best plane has fewer than ``min_inliers``
inliers. Each RANSAC round is vectorised in numpy and draws its hypotheses from a
``numpy.random.Generator``, so a seeded run is bit-reproducible. Measured on a 10k-point
PMD cloud (stride 2), one plane from 200 hypotheses, 20 runs on a shared 2-core machine:
median 6-8 ms here against 10-18 ms for Open3D 0.19's ``segment_plane``, which returned
two different planes over the 20 runs even with ``open3d.utility.random.seed(0)`` before
each (its hypotheses run on several threads); this one returned one.

Classification (:func:`classify_planes`) follows the thesis's cues, the normal orientation,
the height (distance to the floor) and the area:

* **floor** (free space): the normal within ``floor_max_tilt_deg`` of ``+z`` and the median
  height of its inliers within ``floor_max_height`` of ``z = 0`` (the robot frame's floor);
* **vertical**: the normal within ``vertical_max_tilt_deg`` of the horizontal, a
  horizontal extent of at least ``vertical_min_width`` and an area of at least
  ``vertical_min_area``, and no parallel vertical plane (of ``behind_min_inliers`` or
  more points) more than ``behind_min_gap`` farther from the sensor (furniture stands in
  front of walls: a wall has nothing parallel behind it, a cabinet front has the wall);
* **unknown** (``IGNORE``, with ``ambiguous_vertical_unknown``): vertical planes that fail
  the width, area or "behind" tests: a frontal range camera sees walls only below its own
  height, where a cabinet front and a wall seen in part look alike;
* **clutter** (obstacles): every other plane (table tops, seats, tilted faces; small
  vertical faces too without ``ambiguous_vertical_unknown``) and the points on no plane,
  except those within ``ignore_floor_band`` of the floor or within ``ignore_plane_band``
  of a fitted plane, whose class is ambiguous under the depth noise and stay unknown.

The layout class of a point (:data:`omnideep.classes.LAYOUT`) is its plane's normal's
dominant axis in the robot frame (plane-x, plane-y, plane-z); points on no plane get
``IGNORE``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from omnideep.classes import IGNORE, SEMANTIC, layout_from_normals
from omnideep.config import check_fields, config_from_dict

__all__ = [
    "Plane",
    "PlaneConfig",
    "fit_plane_ransac",
    "fit_planes",
    "largest_patch",
    "plane_extent",
    "classify_planes",
    "PointLabels",
]

FLOOR, VERTICAL, CLUTTER = (SEMANTIC.index(n) for n in ("floor", "vertical", "clutter"))


@dataclass(frozen=True)
class Plane:
    """A plane ``normal . x + offset = 0`` and the indices of its inliers.

    Attributes:
        normal: ``(3,)`` float64 unit normal, oriented towards the sensor's viewpoint (so the
            floor's normal points up for a sensor above it).
        offset: ``d`` in metres; the signed distance of a point ``x`` is ``normal . x + d``.
        inliers: ``(K,)`` int64 indices into the point cloud the plane was fitted to.
        rms: root-mean-square distance of the inliers to the plane, metres.
    """

    normal: np.ndarray
    offset: float
    inliers: np.ndarray
    rms: float = 0.0

    def distance(self, points: np.ndarray) -> np.ndarray:
        """Signed distances ``(N,)`` in metres of points ``(N, 3)`` (positive on the sensor's side)."""
        return np.asarray(points, np.float64) @ self.normal + self.offset


@dataclass(frozen=True)
class PlaneConfig:
    """Plane segmentation and classification settings (tuned on simulator train/val frames).

    Attributes:
        distance_threshold: inlier distance to a plane, metres; the range-camera pipeline
            uses ``distance_threshold + distance_per_metre * depth`` per point.
        distance_per_metre: inlier distance growth per metre of depth (the range camera's
            noise grows with depth), metres per metre.
        min_inliers: stop when the best plane has fewer inliers than this (points).
        max_planes: at most this many planes per cloud.
        num_hypotheses: RANSAC hypotheses (random point triples) per plane.
        score_points: inlier counts of the hypotheses are scored on at most this many
            random points (the winner is then counted and refined on all of them).
        refine_iterations: least-squares refits of the winning plane on its inliers.
        cluster_cell: grid cell of the connected-patch test, metres (0 keeps every inlier
            of the infinite plane).
        floor_max_tilt_deg: floor normals lie within this angle of ``+z``, degrees.
        floor_max_height: floor planes lie within this height of ``z = 0``, metres.
        vertical_max_tilt_deg: vertical planes have normals within this angle of the
            horizontal, degrees.
        vertical_min_width: vertical planes span at least this horizontally, metres.
        vertical_min_area: vertical planes cover at least this area, square metres.
        ambiguous_vertical_unknown: vertical planes too small (or fronting another) for the
            vertical class are unknown (``IGNORE``) if true, else clutter: from a frontal
            range camera a cabinet front and a wall seen in part look alike.
        behind_max_angle_deg: two vertical planes whose normals are within this angle are
            parallel, degrees.
        behind_min_gap: a vertical plane with a parallel one at least this much farther
            from the sensor is clutter, metres.
        behind_min_inliers: only planes with this many inliers count as "behind" (points).
        ignore_floor_band: points on no plane lower than this are left unknown, metres.
        ignore_plane_band: points on no plane within this distance of a plane are left
            unknown (noise outliers of that plane more likely than clutter), metres.
        clutter_max_range: clutter points farther than this from the sensor (horizontally)
            are left unknown, metres: beyond it the depth noise lifts parts of the floor
            into planes and blobs that look like low furniture (0 keeps every one).
        confident_inliers: a plane with this many inliers gets the full confidence (points).
        unassigned_confidence: confidence of the clutter label of points on no plane.
        seed: seed of the RANSAC generator.
    """

    distance_threshold: float = 0.02
    distance_per_metre: float = 0.01
    min_inliers: int = 120
    max_planes: int = 12
    num_hypotheses: int = 200
    score_points: int = 2000
    refine_iterations: int = 2
    cluster_cell: float = 0.1
    floor_max_tilt_deg: float = 10.0
    floor_max_height: float = 0.06
    vertical_max_tilt_deg: float = 12.0
    vertical_min_width: float = 0.8
    vertical_min_area: float = 0.25
    ambiguous_vertical_unknown: bool = True
    behind_max_angle_deg: float = 10.0
    behind_min_gap: float = 0.1
    behind_min_inliers: int = 300
    ignore_floor_band: float = 0.08
    ignore_plane_band: float = 0.15
    clutter_max_range: float = 2.0
    confident_inliers: int = 1000
    unassigned_confidence: float = 0.5
    seed: int = 0

    def __post_init__(self) -> None:
        checks = {
            "distance_threshold": self.distance_threshold > 0,
            "distance_per_metre": self.distance_per_metre >= 0,
            "min_inliers": self.min_inliers >= 3,
            "max_planes": self.max_planes >= 1,
            "num_hypotheses": self.num_hypotheses >= 1,
            "score_points": self.score_points >= 3,
            "refine_iterations": self.refine_iterations >= 0,
            "cluster_cell": self.cluster_cell >= 0,
            "floor_max_tilt_deg": 0 < self.floor_max_tilt_deg < 90,
            "floor_max_height": self.floor_max_height > 0,
            "vertical_max_tilt_deg": 0 < self.vertical_max_tilt_deg < 90,
            "vertical_min_width": self.vertical_min_width >= 0,
            "vertical_min_area": self.vertical_min_area >= 0,
            "behind_max_angle_deg": 0 <= self.behind_max_angle_deg < 90,
            "behind_min_gap": self.behind_min_gap >= 0,
            "behind_min_inliers": self.behind_min_inliers >= 0,
            "ignore_floor_band": self.ignore_floor_band >= 0,
            "ignore_plane_band": self.ignore_plane_band >= 0,
            "confident_inliers": self.confident_inliers >= 1,
            "unassigned_confidence": 0 <= self.unassigned_confidence <= 1,
        }
        check_fields(self, checks)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "planes") -> PlaneConfig:
        """Build from a mapping; unknown fields raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)


def _check_points(points: np.ndarray) -> np.ndarray:
    points = np.asarray(points, np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"points must have shape (N, 3), got {points.shape}")
    return points


def _orient(normal: np.ndarray, offset: float, viewpoint: np.ndarray) -> tuple[np.ndarray, float]:
    """Flip the plane so that ``viewpoint`` lies on its positive side."""
    if normal @ viewpoint + offset < 0:
        return -normal, -offset
    return normal, offset


def _viewpoint(viewpoint: np.ndarray | None) -> np.ndarray:
    return np.zeros(3) if viewpoint is None else np.asarray(viewpoint, np.float64)


def _least_squares_plane(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Total-least-squares plane through points ``(K, 3)``: the smallest singular vector."""
    centroid = points.mean(axis=0)
    _, _, vt = np.linalg.svd(points - centroid, full_matrices=False)
    normal = vt[-1]
    return normal, float(-normal @ centroid)


def fit_plane_ransac(
    points: np.ndarray,
    threshold: np.ndarray | float,
    rng: np.random.Generator,
    *,
    num_hypotheses: int = 200,
    score_points: int = 2000,
    refine_iterations: int = 2,
    viewpoint: np.ndarray | None = None,
) -> Plane | None:
    """The plane with the most inliers of one RANSAC round.

    Steps: (1) draw ``num_hypotheses`` random point triples and their planes at once;
    (2) score each by its inlier count on at most ``score_points`` random points; (3) count
    the best hypothesis's inliers on every point; (4) refit by total least squares on its
    inliers ``refine_iterations`` times.

    Args:
        points: ``(N, 3)`` metres.
        threshold: inlier distance, metres: a scalar or ``(N,)`` per point.
        rng: the generator every random draw comes from.
        num_hypotheses, score_points, refine_iterations: see :class:`PlaneConfig`.
        viewpoint: ``(3,)`` the sensor position the normal is oriented towards (default: origin).

    Returns:
        The plane (inliers index ``points``), or ``None`` for fewer than 3 points or only
        degenerate (collinear) triples.
    """
    points = _check_points(points)
    n = len(points)
    thr = np.broadcast_to(np.asarray(threshold, np.float64), (n,))
    viewpoint = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, np.float64)
    if n < 3:
        return None
    # Step 1: hypotheses from random triples.
    tri = rng.integers(0, n, size=(num_hypotheses, 3))
    a, b, c = points[tri[:, 0]], points[tri[:, 1]], points[tri[:, 2]]
    normals = np.cross(b - a, c - a)
    norm = np.linalg.norm(normals, axis=1)
    ok = norm > 1e-9
    if not ok.any():
        return None
    normals = normals[ok] / norm[ok, None]
    offsets = -np.einsum("ij,ij->i", normals, a[ok])
    # Step 2: score on a random subset.
    sub = (
        rng.choice(n, size=min(score_points, n), replace=False)
        if n > score_points
        else np.arange(n)
    )
    dist = np.abs(points[sub] @ normals.T + offsets)  # (S, H)
    scores = (dist < thr[sub, None]).sum(axis=0)
    best = int(np.argmax(scores))
    normal, offset = normals[best], float(offsets[best])
    # Step 3-4: inliers on all points, least-squares refinement.
    inliers = np.flatnonzero(np.abs(points @ normal + offset) < thr)
    for _ in range(refine_iterations):
        if len(inliers) < 3:
            break
        normal, offset = _least_squares_plane(points[inliers])
        inliers = np.flatnonzero(np.abs(points @ normal + offset) < thr)
    normal, offset = _orient(normal, offset, viewpoint)
    rms = float(np.sqrt(np.mean((points[inliers] @ normal + offset) ** 2))) if len(inliers) else 0.0
    return Plane(normal=normal, offset=offset, inliers=inliers.astype(np.int64), rms=rms)


def fit_planes(
    points: np.ndarray,
    config: PlaneConfig = PlaneConfig(),
    *,
    threshold: np.ndarray | float | None = None,
    viewpoint: np.ndarray | None = None,
) -> list[Plane]:
    """Iterative RANSAC: planes by decreasing inlier count until the best has < ``min_inliers``.

    Args:
        points: ``(N, 3)`` metres.
        config: RANSAC settings (``min_inliers``, ``max_planes``, hypotheses, ``seed``).
        threshold: inlier distance, metres, scalar or ``(N,)``; default
            ``config.distance_threshold`` everywhere.
        viewpoint: ``(3,)`` sensor position every normal is oriented towards (default: origin).

    Returns:
        The planes, their ``inliers`` indexing ``points``; each point is in one plane at most.
    """
    points = _check_points(points)
    n = len(points)
    if threshold is None:
        threshold = config.distance_threshold
    thr = np.broadcast_to(np.asarray(threshold, np.float64), (n,))
    if thr.shape != (n,):
        raise ValueError(
            f"threshold must be a scalar or have shape ({n},), got {np.shape(threshold)}"
        )
    rng = np.random.default_rng(config.seed)
    remaining = np.arange(n)
    planes: list[Plane] = []
    while len(remaining) >= config.min_inliers and len(planes) < config.max_planes:
        plane = fit_plane_ransac(
            points[remaining],
            thr[remaining],
            rng,
            num_hypotheses=config.num_hypotheses,
            score_points=config.score_points,
            refine_iterations=config.refine_iterations,
            viewpoint=viewpoint,
        )
        if plane is None or len(plane.inliers) < config.min_inliers:
            break
        if config.cluster_cell > 0:
            # connected components (thesis 2.3.1): the plane keeps its largest connected
            # patch; coplanar patches elsewhere are refitted as planes of their own
            mine = points[remaining[plane.inliers]]
            patch = largest_patch(mine, plane.normal, config.cluster_cell)
            if len(patch) < len(mine) and len(patch) >= 3:
                # refit on the patch alone (the rest of the slab's points pulled the fit)
                normal, offset = _orient(*_least_squares_plane(mine[patch]), _viewpoint(viewpoint))
                rms = float(np.sqrt(np.mean((mine[patch] @ normal + offset) ** 2)))
                plane = Plane(normal, offset, plane.inliers[patch], rms)
            if len(plane.inliers) < config.min_inliers:
                break
        taken = remaining[plane.inliers]
        planes.append(Plane(plane.normal, plane.offset, taken, plane.rms))
        keep = np.ones(len(remaining), bool)
        keep[plane.inliers] = False
        remaining = remaining[keep]
    return planes


def largest_patch(points: np.ndarray, normal: np.ndarray, cell: float) -> np.ndarray:
    """Indices of the points ``(K, 3)`` of a plane in its largest connected patch: the points
    are rasterised on a ``cell``-metre grid in the plane (8-connected cells)."""
    points = _check_points(points)
    if len(points) == 0:
        return np.zeros(0, np.int64)
    horizontal = np.cross([0.0, 0.0, 1.0], normal)
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = np.array([1.0, 0.0, 0.0])
    horizontal /= np.linalg.norm(horizontal)
    other = np.cross(normal, horizontal)
    ij = np.floor(np.stack([points @ horizontal, points @ other], axis=1) / cell).astype(np.int64)
    ij -= ij.min(axis=0)
    shape = tuple(ij.max(axis=0) + 1)
    grid = np.zeros(shape, bool)
    grid[ij[:, 0], ij[:, 1]] = True
    comp, count = ndimage.label(grid, structure=np.ones((3, 3), bool))
    if count <= 1:
        return np.arange(len(points))
    of_point = comp[ij[:, 0], ij[:, 1]]
    best = np.argmax(np.bincount(of_point)[1:]) + 1
    return np.flatnonzero(of_point == best)


def plane_extent(
    plane: Plane, points: np.ndarray, *, quantile: float = 0.02
) -> tuple[float, float]:
    """``(width, height)`` in metres of a plane's inliers: their robust extent (the
    ``quantile .. 1 - quantile`` range) along the plane's horizontal direction and along
    the in-plane direction orthogonal to it (for a horizontal plane: along robot ``x`` and ``y``)."""
    points = _check_points(points)[plane.inliers]
    if len(points) == 0:
        return 0.0, 0.0
    n = plane.normal
    horizontal = np.cross([0.0, 0.0, 1.0], n)
    if np.linalg.norm(horizontal) < 1e-6:
        horizontal = np.array([1.0, 0.0, 0.0])
    horizontal /= np.linalg.norm(horizontal)
    other = np.cross(n, horizontal)
    lo, hi = quantile, 1.0 - quantile
    a, b = points @ horizontal, points @ other
    return float(np.quantile(a, hi) - np.quantile(a, lo)), float(
        np.quantile(b, hi) - np.quantile(b, lo)
    )


@dataclass
class PointLabels:
    """Per-point labels of a classified cloud.

    Attributes:
        semantic: ``(N,)`` uint8 ids of floor / vertical / clutter, or ``IGNORE``.
        layout: ``(N,)`` uint8 ids of :data:`omnideep.classes.LAYOUT`, ``IGNORE`` off planes.
        confidence: ``(N,)`` float32 in ``[0, 1]``, 0 where ``semantic`` is ``IGNORE``.
        plane: ``(N,)`` int32 index of each point's plane, -1 for none.
    """

    semantic: np.ndarray
    layout: np.ndarray
    confidence: np.ndarray
    plane: np.ndarray


def classify_planes(
    planes: list[Plane],
    points: np.ndarray,
    config: PlaneConfig = PlaneConfig(),
    *,
    viewpoint: np.ndarray | None = None,
) -> PointLabels:
    """Semantic and layout labels and confidences of every point of a robot-frame cloud.

    Confidence of a plane's points: ``min(1, inliers / confident_inliers)`` times the class
    margin ``1 - angle / (2 * tolerance)`` (1 for a normal exactly up or exactly
    horizontal, 0.5 at the class's angular limit); clutter planes take the inlier term only,
    unknown (ambiguous) planes 0.
    Points on no plane get ``unassigned_confidence`` (clutter) or ``IGNORE`` (within
    ``ignore_floor_band`` of the floor).

    Args:
        planes: from :func:`fit_planes` on ``points``, normals oriented upwards/towards the sensor.
        points: ``(N, 3)`` robot frame, metres (``z`` up, floor at 0).
        config: the class thresholds.
        viewpoint: ``(3,)`` the sensor position (default: origin), for "in front of".

    Returns:
        :class:`PointLabels`.
    """
    points = _check_points(points)
    viewpoint = np.zeros(3) if viewpoint is None else np.asarray(viewpoint, np.float64)
    vertical_planes = [
        p
        for p in planes
        if abs(float(p.normal[2])) <= math.sin(math.radians(config.vertical_max_tilt_deg))
    ]
    parallel_cos = math.cos(math.radians(config.behind_max_angle_deg))
    n = len(points)
    semantic = np.full(n, CLUTTER, np.uint8)
    layout = np.full(n, IGNORE, np.uint8)
    confidence = np.full(n, config.unassigned_confidence, np.float32)
    plane_of = np.full(n, -1, np.int32)
    floor_cos = math.cos(math.radians(config.floor_max_tilt_deg))
    vertical_sin = math.sin(math.radians(config.vertical_max_tilt_deg))
    for k, plane in enumerate(planes):
        idx = plane.inliers
        nz = abs(float(plane.normal[2]))
        support = min(1.0, len(idx) / config.confident_inliers)
        tilt_up = math.degrees(math.acos(min(1.0, nz)))  # angle from vertical normal
        tilt_h = math.degrees(math.asin(min(1.0, nz)))  # angle from horizontal normal
        # height of the plane where it was seen: the median height of its inliers
        height = abs(float(np.median(points[idx, 2]))) if len(idx) else math.inf
        if nz >= floor_cos and height <= config.floor_max_height:
            cls, margin = FLOOR, 1.0 - tilt_up / (2 * config.floor_max_tilt_deg)
        elif nz <= vertical_sin:
            width, tall = plane_extent(plane, points)
            here = float(plane.normal @ viewpoint + plane.offset)  # > 0: distance to the sensor
            behind = any(
                len(q.inliers) >= config.behind_min_inliers
                and float(q.normal @ plane.normal) >= parallel_cos
                and float(q.normal @ viewpoint + q.offset) > here + config.behind_min_gap
                for q in vertical_planes
            )
            if (
                not behind
                and width >= config.vertical_min_width
                and width * tall >= config.vertical_min_area
            ):
                cls, margin = VERTICAL, 1.0 - tilt_h / (2 * config.vertical_max_tilt_deg)
            else:
                # a small or fronted vertical face: furniture, or a wall seen in part
                cls, margin = (IGNORE, 0.0) if config.ambiguous_vertical_unknown else (CLUTTER, 1.0)
        else:
            cls, margin = CLUTTER, 1.0
        semantic[idx] = cls
        layout[idx] = layout_from_normals(plane.normal[None, :], 0.0, np.ones(1, bool))[0]
        confidence[idx] = support * margin
        plane_of[idx] = k
    # Points on no plane near the floor or near a plane's inliers: ambiguous, unknown.
    free = plane_of < 0
    ambiguous = free & (points[:, 2] < config.ignore_floor_band)
    for plane in planes:
        ambiguous |= free & (np.abs(plane.distance(points)) < config.ignore_plane_band)
    if config.clutter_max_range > 0:
        far = np.hypot(points[:, 0] - viewpoint[0], points[:, 1] - viewpoint[1]) > config.clutter_max_range
        ambiguous |= far & (semantic == CLUTTER)
    semantic[ambiguous] = IGNORE
    confidence[ambiguous] = 0.0
    return PointLabels(semantic=semantic, layout=layout, confidence=confidence, plane=plane_of)
