"""Floor the robot cannot drive on: floor seen under something it would hit.

A table top 0.72 m high, a plant's foliage or a chair's seat stands over floor the camera
sees (it looks down from 1.1 m, under the table's edge). That floor is floor, semantically,
but not free: the robot's body would touch what stands over it. A depth sensor shows it in
3D, in named steps:

1. **obstacle points**: points higher than ``min_height`` and no higher than
   ``max_height`` (the robot's top) that are not floor, not tall structure and not over a
   wall's footprint (walls have no overhang: the unlabelled pixels at a wall's foot would
   otherwise eat into the floor beside every wall);
2. **footprint**: their ground positions ``(x, y)`` rasterised on a ``cell`` grid, grown by
   ``dilate_cells`` (points of a far table top lie a few centimetres apart);
3. **overhang**: the floor pixels whose ground position falls in the footprint.

The free-space label is then floor and not overhang (:class:`omnideep.labels.labelset.LabelSet`).
"""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["overhang_mask", "obstacle_points", "footprint_mask"]


def overhang_mask(
    points: np.ndarray,
    valid: np.ndarray,
    floor: np.ndarray,
    wall: np.ndarray,
    *,
    min_height: float,
    max_height: float,
    cell: float = 0.05,
    dilate_cells: int = 1,
) -> np.ndarray:
    """Steps 1-3: the ``floor`` pixels under a point the robot would touch.

    Args:
        points: ``(H, W, 3)`` robot-frame points, metres (``z`` above the floor).
        valid: ``(H, W)`` bool, pixels whose point may be an obstacle.
        floor: ``(H, W)`` bool, floor pixels.
        wall: ``(H, W)`` bool, tall structure (:func:`obstacle_points`).
        min_height, max_height: the obstacle points' height band, metres.
        cell: footprint grid cell, metres.
        dilate_cells: the obstacles' footprint grows by this many cells.

    Returns:
        ``(H, W)`` bool, a subset of ``floor``.
    """
    obstacle = obstacle_points(points, valid, floor, wall, min_height=min_height, max_height=max_height, cell=cell)
    return footprint_mask(points, floor, obstacle, cell=cell, dilate_cells=dilate_cells)


def obstacle_points(
    points: np.ndarray,
    valid: np.ndarray,
    floor: np.ndarray,
    wall: np.ndarray,
    *,
    min_height: float,
    max_height: float,
    cell: float = 0.05,
    wall_cells: int = 2,
) -> np.ndarray:
    """Pixels whose point can touch the robot's body and is not part of a wall (step 1).

    Args:
        points: ``(H, W, 3)`` robot-frame points, metres (``z`` above the floor).
        valid: ``(H, W)`` bool, pixels with a point.
        floor: ``(H, W)`` bool, floor pixels (no obstacle).
        wall: ``(H, W)`` bool, tall structure: no obstacle, and points over its footprint
            (grown by ``wall_cells`` cells of ``cell`` metres) are none either.
        min_height: points at or below this are floor or noise on it, metres.
        max_height: points above this pass over the robot, metres.

    Returns:
        ``(H, W)`` bool.
    """
    z = points[..., 2]
    wall = np.asarray(wall, bool)
    out = np.asarray(valid, bool) & ~np.asarray(floor, bool) & ~wall & (z > min_height) & (z <= max_height)
    return out & ~footprint_mask(points, out, wall, cell=cell, dilate_cells=wall_cells)


def footprint_mask(
    points: np.ndarray,
    query: np.ndarray,
    source: np.ndarray,
    *,
    cell: float = 0.05,
    dilate_cells: int = 1,
) -> np.ndarray:
    """The ``query`` pixels whose ground position lies in the footprint of the ``source``
    pixels (steps 2-3: floor under obstacles; step 1: obstacle points over a wall).

    Args:
        points: ``(H, W, 3)`` robot-frame points, metres.
        query: ``(H, W)`` bool, the pixels tested (floor).
        source: ``(H, W)`` bool, the pixels whose ``(x, y)`` make the footprint (obstacles).
        cell: footprint grid cell, metres.
        dilate_cells: the footprint grows by this many cells in each direction.

    Returns:
        ``(H, W)`` bool, a subset of ``query``.
    """
    points = np.asarray(points)
    floor, obstacle = np.asarray(query, bool), np.asarray(source, bool)
    if points.ndim != 3 or points.shape[2] != 3 or points.shape[:2] != floor.shape or floor.shape != obstacle.shape:
        raise ValueError(
            "footprint_mask: expected points (H, W, 3) and query, source (H, W), got "
            f"points {points.shape}, query {floor.shape}, source {obstacle.shape}"
        )
    if cell <= 0 or dilate_cells < 0:
        raise ValueError(f"footprint_mask: cell must be > 0 m and dilate_cells >= 0, got {cell}, {dilate_cells}")
    out = np.zeros(floor.shape, bool)
    if not obstacle.any() or not floor.any():
        return out
    obs = np.floor(points[obstacle, :2] / cell).astype(np.int64)
    flo = np.floor(points[floor, :2] / cell).astype(np.int64)
    lo = obs.min(axis=0) - dilate_cells
    hi = obs.max(axis=0) + dilate_cells
    grid = np.zeros((int(hi[0] - lo[0]) + 1, int(hi[1] - lo[1]) + 1), np.uint8)
    grid[obs[:, 0] - lo[0], obs[:, 1] - lo[1]] = 1
    if dilate_cells:
        grid = cv2.dilate(grid, np.ones((2 * dilate_cells + 1,) * 2, np.uint8))
    inside = np.all((flo >= lo) & (flo <= hi), axis=1)
    hit = np.zeros(len(flo), bool)
    hit[inside] = grid[flo[inside, 0] - lo[0], flo[inside, 1] - lo[1]] > 0
    out[floor] = hit
    return out
