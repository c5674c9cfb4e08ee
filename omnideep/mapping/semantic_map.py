"""Semantic place maps (thesis 8.3.5, figures 8.4 and 8.8).

One log-odds grid per place class (:data:`omnideep.classes.PLACE`) runs parallel to the
occupancy grid (same :class:`~omnideep.mapping.occupancy.GridSpec`). An update with the place
recogniser's class probabilities ``q_c`` at a pose touches only **free** cells within
``radius`` of the robot; a Gaussian of the distance ``d`` modulates it, so each class's
inverse model is ``p_c = 0.5 + (q_c - 0.5) exp(-d^2 / (2 sigma^2))`` and the cell's log-odds
grow by ``logit(p_c)`` (eq. 8.3.2 with prior 0.5).

Labels are the most likely class on visited cells (figure 8.8 a); :func:`region_grow`
expands them to the unvisited free cells reachable through free space (figure 8.8 b): a
breadth-first flood from all labelled cells at once, so each free cell takes the label of
the labelled cell nearest to it along free space (in 8-connected steps).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.classes import IGNORE, PLACE
from omnideep.config import check_fields, config_from_dict
from omnideep.mapping.occupancy import GridSpec, logit, probability, resample_raster

__all__ = [
    "SemanticMapConfig",
    "SemanticMap",
    "region_grow",
    "SemanticAccuracy",
    "semantic_accuracy",
]

#: 8-connected neighbour offsets (row, col).
_NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))


@dataclass(frozen=True)
class SemanticMapConfig:
    """Semantic map parameters.

    Attributes:
        num_classes: place classes (one grid each).
        radius: updates reach free cells within this distance of the robot, metres.
        sigma: std of the Gaussian weighting the update by distance, metres.
        p_min, p_max: the recogniser's class probabilities are clipped to this range.
        l_min, l_max: clamp of the cells' log-odds.
    """

    num_classes: int = len(PLACE)
    radius: float = 1.0
    sigma: float = 0.5
    p_min: float = 0.2
    p_max: float = 0.8
    l_min: float = -6.0
    l_max: float = 6.0

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "num_classes": 1 <= self.num_classes < IGNORE,
                "radius": self.radius > 0.0,
                "sigma": self.sigma > 0.0,
                "p_min": 0.0 < self.p_min < 0.5,
                "p_max": 0.5 < self.p_max < 1.0,
                "l_min": self.l_min < 0.0,
                "l_max": self.l_max > 0.0,
            },
        )

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "semantic_map"
    ) -> SemanticMapConfig:
        return config_from_dict(cls, data, source=source)


class SemanticMap:
    """One Bayes-filtered grid per place class.

    Args:
        spec: the grid (the occupancy grid's).
        config: parameters.

    Attributes:
        log_odds: ``(C, rows, cols)`` float32.
        visited: ``(rows, cols)`` bool, cells any update touched.
    """

    def __init__(self, spec: GridSpec, config: SemanticMapConfig = SemanticMapConfig()) -> None:
        self.spec = spec
        self.config = config
        self.log_odds = np.zeros((config.num_classes, *spec.shape), dtype=np.float32)
        self.visited = np.zeros(spec.shape, dtype=bool)

    def update(self, pose: np.ndarray, class_probs: np.ndarray, free: np.ndarray) -> None:
        """Fuse one place recognition at ``pose``.

        Args:
            pose: ``(3,)`` or ``(2,)`` robot position, world metres.
            class_probs: ``(C,)`` the recogniser's class probabilities (a one-hot vector for
                a hard decision).
            free: ``(rows, cols)`` bool, the map's free cells (e.g. ``OccupancyGrid.free_mask()``).
        """
        cfg = self.config
        q = np.asarray(class_probs, dtype=np.float64)
        if q.shape != (cfg.num_classes,):
            raise ValueError(f"class_probs must be ({cfg.num_classes},), got {q.shape}")
        free = np.asarray(free, dtype=bool)
        if free.shape != self.spec.shape:
            raise ValueError(f"free must have the grid's shape {self.spec.shape}, got {free.shape}")
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape not in ((2,), (3,)):
            raise ValueError(f"pose must be (3,) or (2,), got {pose.shape}")
        # Step 1: the window of cells within the radius.
        spec = self.spec
        res = spec.resolution
        i0 = max(int(np.floor((pose[0] - cfg.radius - spec.origin[0]) / res)), 0)
        i1 = min(int(np.ceil((pose[0] + cfg.radius - spec.origin[0]) / res)), spec.cols)
        j0 = max(int(np.floor((pose[1] - cfg.radius - spec.origin[1]) / res)), 0)
        j1 = min(int(np.ceil((pose[1] + cfg.radius - spec.origin[1]) / res)), spec.rows)
        if i1 <= i0 or j1 <= j0:
            return
        xs = spec.origin[0] + (np.arange(i0, i1) + 0.5) * res - pose[0]
        ys = spec.origin[1] + (np.arange(j0, j1) + 0.5) * res - pose[1]
        d2 = xs[None, :] ** 2 + ys[:, None] ** 2
        cells = (d2 <= cfg.radius**2) & free[j0:j1, i0:i1]
        # Step 2: the Gaussian-modulated inverse model per class, added in log-odds.
        gauss = np.exp(-0.5 * d2 / cfg.sigma**2)
        q = np.clip(q, cfg.p_min, cfg.p_max)
        p = 0.5 + (q[:, None, None] - 0.5) * gauss[None]
        delta = np.where(cells[None], logit(p), 0.0)
        window = self.log_odds[:, j0:j1, i0:i1]
        self.log_odds[:, j0:j1, i0:i1] = np.clip(window + delta, cfg.l_min, cfg.l_max)
        self.visited[j0:j1, i0:i1] |= cells

    def probabilities(self) -> np.ndarray:
        """``(C, rows, cols)`` float32 per-class probabilities (eq. 8.3.3)."""
        return probability(self.log_odds).astype(np.float32)

    def labels(self) -> np.ndarray:
        """``(rows, cols)`` uint8: the most likely class on visited cells, ``IGNORE`` elsewhere."""
        out = np.argmax(self.log_odds, axis=0).astype(np.uint8)
        out[~self.visited] = IGNORE
        return out

    def expanded(self, free: np.ndarray) -> np.ndarray:
        """:meth:`labels` grown over the reachable free cells (:func:`region_grow`)."""
        return region_grow(self.labels(), free)


def region_grow(labels: np.ndarray, free: np.ndarray, max_steps: int | None = None) -> np.ndarray:
    """Spread labels to unlabelled free cells through free space (figure 8.8 b).

    All labelled cells grow at once, one 8-connected ring per step, into free cells that
    have no label yet, so each reached cell takes the label of its nearest labelled cell
    along free space (ties: the first neighbour in a fixed order). Cells not connected to
    any label through free space stay ``IGNORE``.

    Args:
        labels: ``(rows, cols)`` uint8 class ids, ``IGNORE`` for none.
        free: ``(rows, cols)`` bool cells labels may grow into.
        max_steps: stop after this many rings (default: until nothing changes).

    Returns:
        ``(rows, cols)`` uint8 labels.
    """
    out = np.asarray(labels, dtype=np.uint8).copy()
    free = np.asarray(free, dtype=bool)
    if out.ndim != 2 or free.shape != out.shape:
        raise ValueError(
            f"labels and free must be one (rows, cols) shape, got {out.shape} and {free.shape}"
        )
    rows, cols = out.shape
    padded = np.full((rows + 2, cols + 2), IGNORE, dtype=np.uint8)
    step = 0
    while max_steps is None or step < max_steps:
        open_ = free & (out == IGNORE)
        if not open_.any():
            break
        padded[1:-1, 1:-1] = out
        grown = out.copy()
        todo = open_.copy()
        for dr, dc in _NEIGHBOURS:
            nb = padded[1 + dr : 1 + dr + rows, 1 + dc : 1 + dc + cols]
            take = todo & (nb != IGNORE)
            grown[take] = nb[take]
            todo &= ~take
        if np.array_equal(grown, out):
            break
        out = grown
        step += 1
    return out


@dataclass(frozen=True)
class SemanticAccuracy:
    """A semantic map against the building's place map.

    Attributes:
        accuracy: fraction of the labelled ground-truth free cells with the right place.
        coverage: fraction of the ground-truth free cells (with a place) that are labelled.
        per_class: place name -> accuracy on that class's cells (NaN where it has none labelled).
    """

    accuracy: float
    coverage: float
    per_class: dict[str, float]


def semantic_accuracy(labels: np.ndarray, spec: GridSpec, building: Any) -> SemanticAccuracy:
    """Score place labels on ``spec`` against ``Building.place_map`` on its free cells.

    Args:
        labels: ``(rows, cols)`` uint8 place ids, ``IGNORE`` for none.
        spec: the labels' grid.
        building: the :class:`omnideep.sim.building.Building`.
    """
    labels = np.asarray(labels)
    if labels.shape != spec.shape:
        raise ValueError(f"labels must have the grid's shape {spec.shape}, got {labels.shape}")
    place = resample_raster(spec, np.asarray(building.place_map, dtype=np.uint8), building, IGNORE)
    free = resample_raster(spec, np.asarray(building.free_map, dtype=bool), building, False)
    evaluable = free & (place != IGNORE)
    labelled = evaluable & (labels != IGNORE)
    n_eval, n_lab = int(evaluable.sum()), int(labelled.sum())
    correct = labelled & (labels == place)
    per_class = {}
    for k, name in enumerate(PLACE):
        cls = labelled & (place == k)
        per_class[name] = (
            float(np.count_nonzero(correct & cls) / cls.sum()) if cls.any() else float("nan")
        )
    return SemanticAccuracy(
        accuracy=float(correct.sum() / n_lab) if n_lab else 0.0,
        coverage=float(n_lab / n_eval) if n_eval else 0.0,
        per_class=per_class,
    )
