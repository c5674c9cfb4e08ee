"""Occupancy grid mapping with the log-odds Bayes filter (thesis 8.3.3, eqs. 8.3.1-8.3.3).

The grid is world-aligned (docs/CONVENTIONS.md, Maps): ``origin`` is its lower-left corner
``(x0, y0)`` in world metres, arrays are indexed ``[j, i]`` with column ``i`` covering
``x0 + i * res .. x0 + (i + 1) * res`` and row ``j`` counted from the bottom, the raster
convention of :attr:`omnideep.sim.building.Building.free_map`.

Each cell keeps ``l = log(p / (1 - p))``; fusing one local grid (an inverse sensor model,
:mod:`omnideep.mapping.inverse_sensor`) at a pose is eq. 8.3.2::

    l_t = logit(p(m | z_t, x_t)) - logit(p(m)) + l_{t-1}

and the occupancy is eq. 8.3.3, ``p = 1 - 1 / (1 + exp(l))``. Inverse-model probabilities
are clipped to ``[p_min, p_max]`` (a probability of exactly 0 or 1 would end the filter),
and ``l`` is clamped to ``[l_min, l_max]`` so a cell can still change its mind.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import check_fields, config_from_dict
from omnideep.mapping.inverse_sensor import local_grid_range

__all__ = [
    "GridSpec",
    "OccupancyConfig",
    "OccupancyGrid",
    "MapIoU",
    "logit",
    "probability",
    "local_to_map",
    "resample_raster",
    "ground_truth_free",
    "map_iou",
    "sample_local",
]


def logit(p: np.ndarray | float) -> np.ndarray:
    """``log(p / (1 - p))`` (the log-odds of eq. 8.3.1)."""
    p = np.asarray(p, dtype=np.float64)
    return np.log(p) - np.log1p(-p)


def probability(log_odds: np.ndarray | float) -> np.ndarray:
    """Eq. 8.3.3: ``p = 1 - 1 / (1 + exp(l))``."""
    return 1.0 - 1.0 / (1.0 + np.exp(np.asarray(log_odds, dtype=np.float64)))


@dataclass(frozen=True)
class GridSpec:
    """The geometry of a world-aligned grid.

    Attributes:
        rows, cols: cells along ``y`` and ``x``.
        resolution: metres per cell.
        origin: world ``(x0, y0)`` of the lower-left corner, metres.
    """

    rows: int
    cols: int
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        check_fields(
            self,
            {"rows": self.rows >= 1, "cols": self.cols >= 1, "resolution": self.resolution > 0},
        )

    @property
    def shape(self) -> tuple[int, int]:
        return (self.rows, self.cols)

    @classmethod
    def covering(
        cls, xmin: float, ymin: float, xmax: float, ymax: float, resolution: float
    ) -> GridSpec:
        """The grid of ``resolution`` covering the world box (metres), corner at ``(xmin, ymin)``."""
        if not (xmax > xmin and ymax > ymin):
            raise ValueError(f"empty box ({xmin}, {ymin}) .. ({xmax}, {ymax})")
        cols = int(np.ceil((xmax - xmin) / resolution - 1e-9))
        rows = int(np.ceil((ymax - ymin) / resolution - 1e-9))
        return cls(rows, cols, float(resolution), (float(xmin), float(ymin)))

    @classmethod
    def of_building(cls, building: Any, margin: float = 0.0) -> GridSpec:
        """The grid of a :class:`omnideep.sim.building.Building`'s rasters, grown by ``margin`` metres."""
        res = float(building.map_resolution)
        pad = int(np.ceil(margin / res))
        rows, cols = building.free_map.shape
        x0, y0 = building.map_origin
        return cls(rows + 2 * pad, cols + 2 * pad, res, (x0 - pad * res, y0 - pad * res))

    def cell_of(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Cells ``(j, i)`` (clipped into the grid) and an ``inside`` mask of world points ``(..., 2)``."""
        xy = np.asarray(xy, dtype=np.float64)
        if xy.shape[-1:] != (2,):
            raise ValueError(f"points must be (..., 2) world metres, got {xy.shape}")
        i = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        j = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        inside = (i >= 0) & (i < self.cols) & (j >= 0) & (j < self.rows)
        return np.clip(j, 0, self.rows - 1), np.clip(i, 0, self.cols - 1), inside

    def centers(self) -> tuple[np.ndarray, np.ndarray]:
        """World ``x, y`` of every cell centre, each ``(rows, cols)`` metres."""
        x = self.origin[0] + (np.arange(self.cols) + 0.5) * self.resolution
        y = self.origin[1] + (np.arange(self.rows) + 0.5) * self.resolution
        xx, yy = np.meshgrid(x, y)
        return xx, yy


@dataclass(frozen=True)
class OccupancyConfig:
    """Log-odds filter parameters.

    Attributes:
        prior: ``p(m)``, the prior occupancy (0.5: unknown).
        p_min, p_max: the inverse model's probabilities are clipped to this range.
        l_min, l_max: clamp of the cells' log-odds.
        range_gate: nearest-view fusion (metres; None: plain log-odds, eq. 8.3.2): a cell
            takes evidence only from views within ``range_gate`` of the nearest range it
            has been seen from, and a view nearer than that by more than ``range_gate``
            replaces the cell's evidence. The bird's-eye free space is reliable near the
            robot and coarse far away (the floor's image shrinks with range); plain
            log-odds lets many far, wrong views outvote a few near, right ones.
    """

    prior: float = 0.5
    p_min: float = 0.12
    p_max: float = 0.97
    l_min: float = -4.0
    l_max: float = 4.0
    range_gate: float | None = None

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "prior": 0.0 < self.prior < 1.0,
                "p_min": 0.0 < self.p_min < 0.5,
                "p_max": 0.5 < self.p_max < 1.0,
                "l_min": self.l_min < 0.0,
                "l_max": self.l_max > 0.0,
                "range_gate": self.range_gate is None or self.range_gate > 0.0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "occupancy") -> OccupancyConfig:
        return config_from_dict(cls, data, source=source)


def local_to_map(
    spec: GridSpec, pose: np.ndarray, local_shape: tuple[int, int], local_resolution: float
) -> tuple[tuple[slice, slice], np.ndarray, np.ndarray, np.ndarray]:
    """Which local-grid cell each map cell near ``pose`` sees (nearest neighbour).

    Inverse warping: every map cell in the local grid's bounding box is taken to the robot
    frame and rounded to a bird's-eye cell, so the map has no holes whatever the yaw.

    Args:
        spec: the map grid.
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        local_shape: ``(H_b, W_b)`` of the local grid.
        local_resolution: metres per local cell.

    Returns:
        ``(window, row, col, inside)``: the map window (``[j, i]`` slices) and, over it, the
        local ``row``/``col`` indices (clipped) and whether they fall inside the local grid.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,):
        raise ValueError(f"pose must be (3,) as (x, y, yaw), got {pose.shape}")
    h, w = local_shape
    half = 0.5 * np.hypot(h, w) * local_resolution
    res = spec.resolution
    i0 = max(int(np.floor((pose[0] - half - spec.origin[0]) / res)), 0)
    i1 = min(int(np.ceil((pose[0] + half - spec.origin[0]) / res)), spec.cols)
    j0 = max(int(np.floor((pose[1] - half - spec.origin[1]) / res)), 0)
    j1 = min(int(np.ceil((pose[1] + half - spec.origin[1]) / res)), spec.rows)
    window = (slice(j0, max(j1, j0)), slice(i0, max(i1, i0)))
    xs = spec.origin[0] + (np.arange(i0, max(i1, i0)) + 0.5) * res - pose[0]
    ys = spec.origin[1] + (np.arange(j0, max(j1, j0)) + 0.5) * res - pose[1]
    dx, dy = np.meshgrid(xs, ys)
    c, s = np.cos(pose[2]), np.sin(pose[2])
    xr = c * dx + s * dy
    yr = -s * dx + c * dy
    row = np.rint((h - 1) / 2.0 - xr / local_resolution).astype(np.int64)
    col = np.rint((w - 1) / 2.0 - yr / local_resolution).astype(np.int64)
    inside = (row >= 0) & (row < h) & (col >= 0) & (col < w)
    return window, np.clip(row, 0, h - 1), np.clip(col, 0, w - 1), inside


class OccupancyGrid:
    """A log-odds occupancy grid in the world frame.

    Args:
        spec: the grid geometry.
        config: filter parameters.

    Attributes:
        log_odds: ``(rows, cols)`` float32 ``l`` per cell (``[j, i]``, row 0 at the bottom).
        observed: ``(rows, cols)`` bool, cells that received any informative update (the
            "known" cells of :func:`map_iou`).
    """

    def __init__(self, spec: GridSpec, config: OccupancyConfig = OccupancyConfig()) -> None:
        self.spec = spec
        self.config = config
        self.l0 = float(logit(config.prior))
        self.log_odds = np.full(spec.shape, self.l0, dtype=np.float32)
        self.observed = np.zeros(spec.shape, dtype=bool)
        #: Nearest range each cell was seen from, metres (``inf``: never); with ``range_gate``.
        self.nearest = np.full(spec.shape, np.inf, dtype=np.float32) if config.range_gate else None

    def update(self, local: np.ndarray, pose: np.ndarray, local_resolution: float) -> None:
        """Fuse one robot-frame local grid taken at ``pose`` (eq. 8.3.2).

        Args:
            local: ``(H_b, W_b)`` occupancy probabilities in the bird's-eye layout
                (:mod:`omnideep.mapping.inverse_sensor`); 0.5 leaves a cell unchanged.
            pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame (metres, radians).
            local_resolution: metres per local cell.
        """
        local = np.asarray(local, dtype=np.float64)
        if local.ndim != 2:
            raise ValueError(f"local grid must be (H_b, W_b), got shape {local.shape}")
        if np.any(~np.isfinite(local)) or local.min() < 0.0 or local.max() > 1.0:
            raise ValueError("local grid must hold probabilities in [0, 1]")
        window, row, col, inside = local_to_map(self.spec, pose, local.shape, local_resolution)
        if row.size == 0:
            return
        cfg = self.config
        # Step 1: the inverse model's log-odds minus the prior's (0 where unknown).
        l_local = logit(np.clip(local, cfg.p_min, cfg.p_max)) - self.l0
        l_local[local == 0.5] = 0.0
        delta = np.where(inside, l_local[row, col], 0.0)
        cells = self.log_odds[window]
        if self.nearest is not None:
            # Nearest-view fusion: drop evidence from farther than the cell's nearest view
            # plus the gate; a view nearer than that by more than the gate starts afresh.
            gate = np.float32(cfg.range_gate)
            r = local_grid_range(local.shape, float(local_resolution))[row, col].astype(np.float32)
            seen = delta != 0.0
            nearest = self.nearest[window]
            closer = seen & (r < nearest - gate)
            cells = np.where(closer, np.float32(self.l0), cells)
            delta = np.where(seen & (r <= np.minimum(nearest, r) + gate), delta, 0.0)
            self.nearest[window] = np.where(seen, np.minimum(nearest, r), nearest)
        # Step 2: add and clamp.
        self.log_odds[window] = np.clip(cells + delta, cfg.l_min, cfg.l_max)
        self.observed[window] |= delta != 0.0

    def probabilities(self) -> np.ndarray:
        """``(rows, cols)`` float32 occupancy probabilities (eq. 8.3.3)."""
        return probability(self.log_odds).astype(np.float32)

    def free_mask(self, threshold: float = 0.5) -> np.ndarray:
        """``(rows, cols)`` bool: observed cells with occupancy below ``threshold``.

        Compared in log-odds (``l < logit(threshold)``, the same cells as
        ``probabilities() < threshold``) so that the loop's per-frame call skips the
        full-map sigmoid."""
        if not 0.0 < threshold < 1.0:
            raise ValueError(f"free_mask threshold must be in (0, 1), got {threshold}")
        return self.observed & (self.log_odds < math.log(threshold / (1.0 - threshold)))


@dataclass(frozen=True)
class MapIoU:
    """Agreement of a map with the floor plan on its known cells.

    Attributes:
        free: IoU of the free cells.
        occupied: IoU of the occupied cells.
        mean: mean of the two.
        known_fraction: fraction of the floor plan's free cells the map has observed.
    """

    free: float
    occupied: float
    mean: float
    known_fraction: float


def resample_raster(spec: GridSpec, raster: np.ndarray, building: Any, fill: Any) -> np.ndarray:
    """A raster of the building's grid (``free_map``, ``place_map``) on ``spec``'s cells.

    Each cell of ``spec`` takes the building raster cell under its centre (nearest
    neighbour); cells outside the building get ``fill``.

    Args:
        spec: the target grid.
        raster: ``(rows, cols)`` array on the building's grid (``map_origin``, ``map_resolution``).
        building: the :class:`omnideep.sim.building.Building`.
        fill: value outside the building.

    Returns:
        ``(spec.rows, spec.cols)`` array of ``raster``'s dtype.
    """
    raster = np.asarray(raster)
    src = GridSpec(*raster.shape, float(building.map_resolution), tuple(building.map_origin))
    xx, yy = spec.centers()
    j, i, inside = src.cell_of(np.stack([xx, yy], axis=-1))
    return np.where(inside, raster[j, i], np.asarray(fill, dtype=raster.dtype))


def ground_truth_free(spec: GridSpec, building: Any) -> np.ndarray:
    """``(rows, cols)`` bool: the building's free floor (``Building.free_map``) on ``spec``'s cells;
    cells outside the building are not free."""
    return resample_raster(spec, np.asarray(building.free_map, dtype=bool), building, False)


def map_iou(
    occupancy: np.ndarray, observed: np.ndarray, truth_free: np.ndarray, threshold: float = 0.5
) -> MapIoU:
    """IoU of a map against the ground-truth floor plan, on the map's known cells.

    Args:
        occupancy: ``(rows, cols)`` occupancy probabilities.
        observed: ``(rows, cols)`` bool, the known cells.
        truth_free: ``(rows, cols)`` bool, the floor plan's free cells on the same grid
            (:func:`ground_truth_free`).
        threshold: a cell is free where its occupancy is below it.

    Returns:
        The :class:`MapIoU` (0 for a class absent from both).
    """
    occupancy = np.asarray(occupancy)
    if occupancy.shape != np.shape(observed) or occupancy.shape != np.shape(truth_free):
        raise ValueError(
            f"occupancy {occupancy.shape}, observed {np.shape(observed)} and truth_free "
            f"{np.shape(truth_free)} must have one shape"
        )
    known = np.asarray(observed, dtype=bool)
    truth = np.asarray(truth_free, dtype=bool)
    pred_free = occupancy < threshold

    def iou(a: np.ndarray, b: np.ndarray) -> float:
        union = np.count_nonzero(known & (a | b))
        return float(np.count_nonzero(known & a & b) / union) if union else 0.0

    free = iou(pred_free, truth)
    occupied = iou(~pred_free, ~truth)
    total_free = np.count_nonzero(truth)
    known_fraction = float(np.count_nonzero(known & truth) / total_free) if total_free else 0.0
    return MapIoU(
        free=free, occupied=occupied, mean=0.5 * (free + occupied), known_fraction=known_fraction
    )


def sample_local(
    values: np.ndarray,
    spec: GridSpec,
    pose: np.ndarray,
    size: tuple[int, int],
    resolution: float,
    fill: float = 0.5,
) -> np.ndarray:
    """A world grid seen from ``pose`` as a robot-frame local grid (the expected view, figure 8.9).

    Each bird's-eye cell centre (docs/CONVENTIONS.md) is taken to the world and takes the map
    cell under it (nearest neighbour); cells off the map get ``fill``.

    Args:
        values: ``(rows, cols)`` per-cell values of the map (e.g. occupancy probabilities).
        spec: the map grid.
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        size: ``(H_b, W_b)`` of the local grid.
        resolution: metres per local cell.
        fill: value off the map.

    Returns:
        ``(H_b, W_b)`` array of ``values``'s dtype (float where ``fill`` needs it).
    """
    values = np.asarray(values)
    if values.shape != spec.shape:
        raise ValueError(f"values must have the grid's shape {spec.shape}, got {values.shape}")
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (3,):
        raise ValueError(f"pose must be (3,) as (x, y, yaw), got {pose.shape}")
    rows, cols = int(size[0]), int(size[1])
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    xr = ((rows - 1) / 2.0 - r) * resolution
    yr = ((cols - 1) / 2.0 - c) * resolution
    cy, sy = np.cos(pose[2]), np.sin(pose[2])
    world = np.stack([pose[0] + cy * xr - sy * yr, pose[1] + sy * xr + cy * yr], axis=-1)
    j, i, inside = spec.cell_of(world)
    return np.where(inside, values[j, i], fill)
