"""Monte Carlo localisation on an occupancy grid with omnidirectional vision (thesis 8.5).

One update of :class:`MonteCarloLocalizer` runs the particle filter's steps:

1. ``motion_model``: each particle moves by the odometry motion ``prev -> curr`` with noise
   sampled from the odometry motion model (:func:`omnideep.sim.odometry.sample_motion_model_odometry`,
   ``alpha1..alpha4``);
2. ``measurement_model``: the local occupancy grid (an inverse sensor model's output, robot
   frame) is matched against the map at each particle's pose by the normalised
   cross-correlation of eqs. 8.5.4-8.5.6 over a subsample of its informative cells; the
   correlation ``rho`` in ``[-1, 1]`` is shifted to ``(rho + 1) / 2`` (the thesis) and raised
   to ``sharpness`` (1 is the thesis; the default 32 makes the filter decisive: on 96
   tuning buildings it converged within 5 m in 0.96 of the runs against 0.88 with 6,
   docs/mapping.md);
   particles standing on a cell the map does not know as free are down-weighted;
   ``history_views`` earlier views (one per ``history_spacing`` of travel) join the match
   with ``history_cells`` cells each, moved into the current frame by the odometry (an
   addition to the thesis: a 1.5 m view of a corridor matches many stretches of it, and
   the views behind the robot widen it along the path the map knows);
3. ``low_variance_resample`` (Probabilistic Robotics, table 4.4) when the effective sample
   size falls below ``resample_threshold * N``, or when the injection below is due (its
   fraction above ``inject_resample``: a kidnapped robot's cloud scores uniformly low and
   keeps a high effective sample size, so waiting for it held the injection back); augmented MCL (table 8.3) replaces a
   fraction ``min(max(0, 1 - w_fast / w_slow), max_injection)`` of the particles with
   random poses over the map's free cells, which recovers a kidnapped robot (``w_slow`` and
   ``w_fast`` average the likelihood of the particles that were not just injected); each
   injected pose is drawn from ``injection_candidates`` uniform ones in proportion to
   their likelihood under the last measurement (a sensor-guided injection, as in mixture
   MCL: of 1500 particles spread over a building, hardly one lands within a cell and a few
   degrees of the truth);
4. ``estimate``: particles are binned in ``cluster_cell`` squares, 8-connected dense bins
   form clusters, and the pose is the weighted mean of the heaviest cluster (the thesis's
   "cluster with the most particles"). Once the estimate has converged, it follows its own
   cluster (the one under the last estimate moved by the odometry) until another cluster
   holds ``switch_ratio`` times its weight: an addition to the thesis, because a cluster
   elsewhere that is heavier for a frame or two made the estimate jump metres and back
   (``switch_ratio`` 1 is the thesis's rule).

Steps 2-3 run once the robot has moved ``update_min_distance`` or turned
``update_min_angle`` since the last measurement (as ROS AMCL does).

Global localisation starts from particles drawn uniformly over the map's free cells
(:meth:`MonteCarloLocalizer.init_global`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from omnideep.config import check_fields, config_from_dict
from omnideep.labels.registration import transform_points_2d
from omnideep.mapping.inverse_sensor import local_grid_points
from omnideep.mapping.occupancy import GridSpec
from omnideep.sim.odometry import OdometryConfig, sample_motion_model_odometry
from omnideep.sim.robot import pose_between, pose_compose, wrap_angle

__all__ = [
    "MCLConfig",
    "PoseEstimate",
    "motion_model",
    "select_cells",
    "measurement_model",
    "low_variance_resample",
    "effective_sample_size",
    "uniform_free_poses",
    "estimate",
    "MonteCarloLocalizer",
]


def _default_motion() -> OdometryConfig:
    # Twice to four times the simulated robot's noise: the filter must cover odometry spikes.
    return OdometryConfig(alpha1=0.04, alpha2=0.002, alpha3=0.01, alpha4=0.0005)


@dataclass(frozen=True)
class MCLConfig:
    """Particle filter parameters.

    Attributes:
        num_particles: particles (1500 in the thesis).
        motion: the odometry motion model's noise for the particles.
        num_cells: informative local-grid cells matched per update (half occupied, half free).
        occupied_threshold, free_threshold: a local cell is occupied above / free below these.
        sharpness: exponent of the shifted correlation ``((rho + 1) / 2) ** sharpness``.
        map_blur: std of a Gaussian smoothing of the map before matching, metres (0: none);
            it widens the likelihood's peaks so that particles a few cells off still score.
        outside_free_weight: weight factor of a particle on a cell the map does not know as free.
        map_free_threshold: map occupancy below which a cell is free (initialisation, injection).
        update_min_distance, update_min_angle: the measurement step runs once the robot has
            moved this far (metres) or turned this much (radians) since the last one (as ROS
            AMCL): successive views are strongly correlated, and weighing each would count the
            same evidence many times.
        resample_threshold: resample when the effective sample size is below this fraction of N.
        jitter_xy, jitter_yaw: std of the noise added to resampled particles, metres / radians.
        alpha_slow, alpha_fast: augmented-MCL averaging rates (``0 <= slow < fast``); injection
            is off with ``alpha_fast = 0``.
        injection_candidates: each injected particle is drawn from this many uniform free
            poses, in proportion to their likelihood under the last measurement (1: uniform).
        inject_resample: resample (and inject) whenever the injection fraction
            ``1 - w_fast / w_slow`` exceeds this, whatever the effective sample size (None:
            only on a low effective sample size).
        max_injection: cap of the fraction of particles injected at one resampling (without
            a cap, a low average likelihood keeps replacing most of a forming cluster).
        cluster_cell: side of the clustering bins, metres.
        cluster_min_particles: bins holding less weight than this many average particles
            are left out of the clusters (uniformly spread particles form no cluster).
        converged_fraction: the estimate counts as converged when its cluster holds this
            fraction of the weight ...
        converged_spread: ... and its position std is below this, metres.
        switch_ratio: once converged, the estimate stays with its cluster until another holds
            this many times its weight (1: always the heaviest cluster).
        history_views: earlier views whose cells join each measurement, brought into the
            current robot frame by the odometry (0: the current view only, the thesis).
            After a kidnap they are wrong until they drop out (``history_views *
            history_spacing`` metres of travel).
        history_spacing: the earlier views are kept one per this much travel, metres.
        history_cells: cells matched from each earlier view.
    """

    num_particles: int = 1500
    motion: OdometryConfig = field(default_factory=_default_motion)
    num_cells: int = 256
    occupied_threshold: float = 0.65
    free_threshold: float = 0.35
    sharpness: float = 32.0
    map_blur: float = 0.1
    outside_free_weight: float = 0.05
    map_free_threshold: float = 0.35
    update_min_distance: float = 0.05
    update_min_angle: float = 0.15
    resample_threshold: float = 0.5
    jitter_xy: float = 0.02
    jitter_yaw: float = 0.01
    alpha_slow: float = 0.05
    alpha_fast: float = 0.2
    max_injection: float = 0.5
    inject_resample: float | None = 0.1
    injection_candidates: int = 8
    cluster_cell: float = 0.25
    cluster_min_particles: float = 3.0
    converged_fraction: float = 0.8
    converged_spread: float = 0.3
    switch_ratio: float = 2.0
    history_views: int = 2
    history_spacing: float = 0.75
    history_cells: int = 128

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "num_particles": self.num_particles >= 1,
                "num_cells": self.num_cells >= 4,
                "occupied_threshold": 0.5 < self.occupied_threshold < 1.0,
                "free_threshold": 0.0 < self.free_threshold < 0.5,
                "sharpness": self.sharpness > 0.0,
                "map_blur": self.map_blur >= 0.0,
                "outside_free_weight": 0.0 <= self.outside_free_weight <= 1.0,
                "map_free_threshold": 0.0 < self.map_free_threshold <= 0.5,
                "update_min_distance": self.update_min_distance >= 0.0,
                "update_min_angle": self.update_min_angle >= 0.0,
                "resample_threshold": 0.0 <= self.resample_threshold <= 1.0,
                "jitter_xy": self.jitter_xy >= 0.0,
                "jitter_yaw": self.jitter_yaw >= 0.0,
                "alpha_slow": self.alpha_slow >= 0.0,
                "alpha_fast": self.alpha_fast == 0.0 or self.alpha_fast > self.alpha_slow,
                "max_injection": 0.0 <= self.max_injection <= 1.0,
                "injection_candidates": self.injection_candidates >= 1,
                "inject_resample": self.inject_resample is None or 0.0 <= self.inject_resample < 1.0,
                "cluster_cell": self.cluster_cell > 0.0,
                "cluster_min_particles": self.cluster_min_particles >= 0.0,
                "converged_fraction": 0.0 < self.converged_fraction <= 1.0,
                "converged_spread": self.converged_spread > 0.0,
                "switch_ratio": self.switch_ratio >= 1.0,
                "history_views": self.history_views >= 0,
                "history_spacing": self.history_spacing > 0.0,
                "history_cells": self.history_cells >= 1,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "mcl") -> MCLConfig:
        return config_from_dict(cls, data, source=source)


@dataclass(frozen=True)
class PoseEstimate:
    """The filter's pose estimate.

    Attributes:
        pose: ``(3,)`` ``(x, y, yaw)`` world frame, metres and radians.
        fraction: share of the weight in the chosen cluster.
        spread: position std of the chosen cluster, metres.
        converged: the cluster holds ``converged_fraction`` of the weight within ``converged_spread``.
    """

    pose: np.ndarray
    fraction: float
    spread: float
    converged: bool


# --------------------------------------------------------------------------- steps


def motion_model(
    particles: np.ndarray,
    odom_prev: np.ndarray,
    odom_curr: np.ndarray,
    config: OdometryConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Step 1: sample each particle's new pose from the odometry motion model.

    Args:
        particles: ``(N, 3)`` poses, world frame.
        odom_prev, odom_curr: ``(3,)`` consecutive odometry readings (odom frame).
        config: motion noise ``alpha1..alpha4``.
        rng: random generator.

    Returns:
        ``(N, 3)`` poses.
    """
    particles = np.asarray(particles, dtype=np.float64)
    if particles.ndim != 2 or particles.shape[1] != 3:
        raise ValueError(f"particles must be (N, 3), got {particles.shape}")
    return sample_motion_model_odometry(particles, odom_prev, odom_curr, config, rng)


def select_cells(
    local: np.ndarray,
    resolution: float,
    num_cells: int,
    rng: np.random.Generator,
    occupied_threshold: float = 0.65,
    free_threshold: float = 0.35,
) -> tuple[np.ndarray, np.ndarray]:
    """The informative cells of a local grid to match: up to half occupied, the rest free.

    Args:
        local: ``(H_b, W_b)`` occupancy probabilities (bird's-eye layout).
        resolution: metres per local cell.
        num_cells: cells to pick (fewer if the grid has fewer informative cells).
        rng: random generator (the subsample).

    Returns:
        ``points (K, 2)`` robot-frame ``(x, y)`` metres and their ``values (K,)``.
    """
    local = np.asarray(local, dtype=np.float64)
    if local.ndim != 2:
        raise ValueError(f"local grid must be (H_b, W_b), got shape {local.shape}")
    x, y = local_grid_points(local.shape, resolution)
    occ = np.flatnonzero(local > occupied_threshold)
    free = np.flatnonzero(local < free_threshold)
    n_occ = min(len(occ), num_cells // 2)
    n_free = min(len(free), num_cells - n_occ)
    pick = np.concatenate(
        [rng.choice(occ, n_occ, replace=False), rng.choice(free, n_free, replace=False)]
    ).astype(np.int64)
    points = np.stack([x.ravel()[pick], y.ravel()[pick]], axis=1)
    return points, local.ravel()[pick]


def measurement_model(
    particles: np.ndarray,
    points: np.ndarray,
    values: np.ndarray,
    occupancy: np.ndarray,
    spec: GridSpec,
    sharpness: float = 32.0,
    outside_free_weight: float = 0.05,
    free_threshold: float = 0.35,
) -> tuple[np.ndarray, np.ndarray]:
    """Step 2: each particle's likelihood from the NCC of the local grid with the map.

    Eqs. 8.5.4-8.5.6 over the ``K`` matched cells: ``rho = sum (m - mu_m)(l - mu_l) /
    sqrt(sum (m - mu_m)^2 sum (l - mu_l)^2)`` (the ``1 / (N - 1)`` factors cancel), where
    ``m`` are the map's occupancies under the cells placed at the particle's pose (0.5 off
    the map) and ``l`` the local grid's; ``rho = 0`` where either side is constant.

    Args:
        particles: ``(N, 3)`` poses, world frame.
        points: ``(K, 2)`` robot-frame cell centres, metres (:func:`select_cells`).
        values: ``(K,)`` their local occupancies.
        occupancy: ``(rows, cols)`` map occupancy probabilities on ``spec``.
        spec: the map grid.
        sharpness: exponent of ``(rho + 1) / 2``.
        outside_free_weight: factor for particles on a map cell that is not free.
        free_threshold: map occupancy below which a cell is free.

    Returns:
        ``weights (N,)`` (unnormalised likelihoods in ``[0, 1]``) and ``rho (N,)``.
    """
    particles = np.asarray(particles, dtype=np.float64)
    if particles.ndim != 2 or particles.shape[1] != 3:
        raise ValueError(f"particles must be (N, 3), got {particles.shape}")
    points = np.asarray(points, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2 or values.shape != points.shape[:1]:
        raise ValueError(
            f"points must be (K, 2) with values (K,), got {points.shape} and {values.shape}"
        )
    if occupancy.shape != spec.shape:
        raise ValueError(
            f"occupancy must have the grid's shape {spec.shape}, got {occupancy.shape}"
        )
    n = len(particles)
    # Where each particle stands.
    j, i, inside = spec.cell_of(particles[:, :2])
    own = np.where(inside, occupancy[j, i], 1.0)
    penalty = np.where(own < free_threshold, 1.0, outside_free_weight)
    if len(points) < 2:
        return penalty * 0.5**sharpness, np.zeros(n)
    # The local cells in the world at every particle, as cells of the map padded with one
    # unknown cell all round (so off-map cells read 0.5): (N, K), float32. Truncation equals
    # floor here: every negative index lands on the padding after the clip.
    inv = np.float32(1.0 / spec.resolution)
    c = np.cos(particles[:, 2:3]).astype(np.float32)
    s = np.sin(particles[:, 2:3]).astype(np.float32)
    px = points[None, :, 0].astype(np.float32) * inv
    py = points[None, :, 1].astype(np.float32) * inv
    ox = ((particles[:, 0:1] - spec.origin[0]) * inv + 1.0).astype(np.float32)
    oy = ((particles[:, 1:2] - spec.origin[1]) * inv + 1.0).astype(np.float32)
    padded = np.pad(np.asarray(occupancy, dtype=np.float32), 1, constant_values=0.5)
    ci = (ox + c * px - s * py).astype(np.int32)
    np.clip(ci, 0, spec.cols + 1, out=ci)
    cj = (oy + s * px + c * py).astype(np.int32)
    np.clip(cj, 0, spec.rows + 1, out=cj)
    cj *= spec.cols + 2
    cj += ci
    m = np.take(padded.ravel(), cj)
    # Eqs. 8.5.4-8.5.6; with zero-mean local values, sum (m - mu_m) l_c = sum m l_c and
    # sum (m - mu_m)^2 = sum m^2 - K mu_m^2. A map side flatter than 0.01 std counts as constant.
    k = len(values)
    lc = (values - values.mean()).astype(np.float32)
    l_norm = float(np.sqrt(np.dot(lc, lc)))
    num = (m @ lc).astype(np.float64)
    mean = m.sum(axis=1).astype(np.float64) / k
    var = np.einsum("nk,nk->n", m, m).astype(np.float64) - k * mean**2
    flat = var <= 1e-4 * k
    denom = np.sqrt(np.maximum(var, 1e-12)) * l_norm
    rho = np.where(flat | (l_norm < 1e-6), 0.0, num / np.maximum(denom, 1e-12))
    rho = np.clip(rho, -1.0, 1.0)
    return penalty * ((rho + 1.0) * 0.5) ** sharpness, rho


def effective_sample_size(weights: np.ndarray) -> float:
    """``1 / sum(w_i^2)`` of the normalised weights."""
    w = np.asarray(weights, dtype=np.float64)
    total = w.sum()
    if not total > 0:
        return 0.0
    w = w / total
    return float(1.0 / np.dot(w, w))


def low_variance_resample(
    weights: np.ndarray, rng: np.random.Generator, count: int | None = None
) -> np.ndarray:
    """Step 3: the low-variance sampler (Probabilistic Robotics, table 4.4).

    One random offset ``r`` in ``[0, 1/M)``; particle ``i`` is chosen for every pointer
    ``r + m / M`` that falls in its slice of the cumulative weights, so it is drawn
    ``floor(M w_i)`` or ``ceil(M w_i)`` times.

    Args:
        weights: ``(N,)`` non-negative weights (normalised here).
        rng: random generator.
        count: ``M``, particles to draw (default ``N``).

    Returns:
        ``(M,)`` int64 indices of the chosen particles, in increasing order.
    """
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 1 or len(w) == 0:
        raise ValueError(f"weights must be (N,) with N >= 1, got {w.shape}")
    if np.any(w < 0) or not np.all(np.isfinite(w)):
        raise ValueError("weights must be finite and >= 0")
    total = w.sum()
    w = w / total if total > 0 else np.full(len(w), 1.0 / len(w))
    m = len(w) if count is None else int(count)
    pointers = (rng.random() + np.arange(m)) / m
    cumulative = np.cumsum(w)
    cumulative[-1] = 1.0
    return np.minimum(np.searchsorted(cumulative, pointers, side="right"), len(w) - 1)


def uniform_free_poses(
    free: np.ndarray, spec: GridSpec, count: int, rng: np.random.Generator
) -> np.ndarray:
    """``(count, 3)`` poses uniform over the free cells (uniform within a cell, any yaw).

    Args:
        free: ``(rows, cols)`` bool free cells of ``spec``.
    """
    cells = np.flatnonzero(np.asarray(free, dtype=bool).ravel())
    if len(cells) == 0:
        raise ValueError("the map has no free cell to draw particles from")
    pick = cells[rng.integers(0, len(cells), count)]
    j, i = np.divmod(pick, spec.cols)
    x = spec.origin[0] + (i + rng.random(count)) * spec.resolution
    y = spec.origin[1] + (j + rng.random(count)) * spec.resolution
    return np.stack([x, y, rng.uniform(-np.pi, np.pi, count)], axis=1)


def estimate(
    particles: np.ndarray,
    weights: np.ndarray,
    cluster_cell: float = 0.25,
    cluster_min_particles: float = 3.0,
    converged_fraction: float = 0.8,
    converged_spread: float = 0.3,
    previous: np.ndarray | None = None,
    switch_ratio: float = 1.0,
) -> PoseEstimate:
    """Step 4: the weighted mean pose of the heaviest particle cluster.

    Positions are binned in ``cluster_cell`` squares; bins holding at least
    ``cluster_min_particles / N`` of the weight (all bins if none does) form clusters of
    8-connected bins; the pose is the weighted mean of the heaviest cluster (circular mean
    for the yaw), its ``fraction`` that cluster's share of the total weight. With
    ``previous``, the cluster under that position (or within one bin of it) is kept unless
    the heaviest holds ``switch_ratio`` times its weight.

    Args:
        particles: ``(N, 3)`` poses.
        weights: ``(N,)`` non-negative weights.
        cluster_cell: side of the clustering bins, metres.
        cluster_min_particles: see :class:`MCLConfig`.
        converged_fraction, converged_spread: see :class:`MCLConfig`.
        previous: ``(2+,)`` the position the estimate follows (metres), or None.
        switch_ratio: see :class:`MCLConfig`.
    """
    particles = np.asarray(particles, dtype=np.float64)
    w = np.asarray(weights, dtype=np.float64)
    if particles.ndim != 2 or particles.shape[1] != 3 or w.shape != particles.shape[:1]:
        raise ValueError(
            f"particles must be (N, 3) with weights (N,), got {particles.shape} and {w.shape}"
        )
    total = w.sum()
    w = w / total if total > 0 else np.full(len(w), 1.0 / len(w))
    # Bin the positions and label 8-connected occupied bins.
    b = np.floor(particles[:, :2] / cluster_cell).astype(np.int64)
    offset = b.min(axis=0)
    b -= offset
    shape = tuple(b.max(axis=0) + 1)
    mass = np.zeros(shape)
    np.add.at(mass, (b[:, 0], b[:, 1]), w)
    dense = mass >= cluster_min_particles / len(w)
    if not dense.any():
        dense = mass > 0
    labels, count = ndimage.label(dense, structure=np.ones((3, 3), dtype=bool))
    cluster_mass = ndimage.sum_labels(mass, labels, index=np.arange(1, count + 1))
    best = int(np.argmax(cluster_mass)) + 1
    if previous is not None and switch_ratio > 1.0:
        tracked = _cluster_near(labels, np.floor(np.asarray(previous[:2]) / cluster_cell).astype(np.int64) - offset)
        if tracked and cluster_mass[best - 1] < switch_ratio * cluster_mass[tracked - 1]:
            best = tracked
    member = labels[b[:, 0], b[:, 1]] == best
    wm = w[member]
    frac = float(wm.sum())
    wm = wm / frac
    xy = wm @ particles[member, :2]
    yaw = float(np.arctan2(wm @ np.sin(particles[member, 2]), wm @ np.cos(particles[member, 2])))
    spread = float(np.sqrt(wm @ np.sum((particles[member, :2] - xy) ** 2, axis=1)))
    return PoseEstimate(
        pose=np.array([xy[0], xy[1], yaw]),
        fraction=frac,
        spread=spread,
        converged=bool(frac >= converged_fraction and spread <= converged_spread),
    )


def _cluster_near(labels: np.ndarray, cell: np.ndarray) -> int:
    """The cluster label at ``cell`` (bin indices) or, failing that, the most common one in
    its 3 x 3 neighbourhood; 0 for none."""
    i, j = int(cell[0]), int(cell[1])
    window = labels[max(i - 1, 0) : i + 2, max(j - 1, 0) : j + 2]
    if 0 <= i < labels.shape[0] and 0 <= j < labels.shape[1] and labels[i, j]:
        return int(labels[i, j])
    found = window[window > 0]
    return int(np.bincount(found).argmax()) if found.size else 0


# --------------------------------------------------------------------------- the filter


class MonteCarloLocalizer:
    """Augmented Monte Carlo localisation on a fixed occupancy map.

    Args:
        occupancy: ``(rows, cols)`` map occupancy probabilities (``OccupancyGrid.probabilities()``).
        spec: the map grid.
        config: filter parameters.
        rng: random generator (every draw of the filter).
        free: ``(rows, cols)`` bool cells to draw random particles from (default: occupancy
            below ``config.map_free_threshold``).

    Attributes:
        particles: ``(N, 3)`` poses; weights: ``(N,)`` normalised weights.
        injected: random particles injected at the last resampling (augmented MCL).
        measured: whether the last :meth:`update` ran the measurement step.
    """

    def __init__(
        self,
        occupancy: np.ndarray,
        spec: GridSpec,
        config: MCLConfig = MCLConfig(),
        rng: np.random.Generator | None = None,
        free: np.ndarray | None = None,
    ) -> None:
        occupancy = np.asarray(occupancy, dtype=np.float32)
        if occupancy.shape != spec.shape:
            raise ValueError(
                f"occupancy must have the grid's shape {spec.shape}, got {occupancy.shape}"
            )
        self.occupancy = occupancy
        #: The map the measurement model matches against (smoothed by ``map_blur``).
        self.match_map = (
            ndimage.gaussian_filter(occupancy, config.map_blur / spec.resolution, mode="nearest")
            if config.map_blur > 0
            else occupancy
        )
        self.spec = spec
        self.config = config
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.free = (
            occupancy < config.map_free_threshold if free is None else np.asarray(free, dtype=bool)
        )
        if self.free.shape != spec.shape:
            raise ValueError(f"free must have the grid's shape {spec.shape}, got {self.free.shape}")
        self.w_slow = 0.0
        self.w_fast = 0.0
        self.injected = 0
        self.measured = False
        self.init_global()

    def init_global(self) -> None:
        """Particles uniform over the free cells, equal weights (global localisation)."""
        n = self.config.num_particles
        self.particles = uniform_free_poses(self.free, self.spec, n, self.rng)
        self._reset(n)

    def init_pose(self, pose: np.ndarray, std_xy: float = 0.1, std_yaw: float = 0.05) -> None:
        """Particles Gaussian around a known ``(3,)`` pose (metres, radians)."""
        pose = np.asarray(pose, dtype=np.float64)
        if pose.shape != (3,):
            raise ValueError(f"pose must be (3,) as (x, y, yaw), got {pose.shape}")
        n = self.config.num_particles
        noise = self.rng.standard_normal((n, 3)) * np.array([std_xy, std_xy, std_yaw])
        self.particles = pose + noise
        self.particles[:, 2] = wrap_angle(self.particles[:, 2])
        self._reset(n)

    def _reset(self, n: int) -> None:
        self.weights = np.full(n, 1.0 / n)
        self.w_slow = self.w_fast = 0.0
        self._travel = self._turn = 0.0
        self._first = True
        self._fresh = np.zeros(n, dtype=bool)
        self._last_measurement: tuple[np.ndarray, np.ndarray] | None = None
        self._track: np.ndarray | None = None  # the followed estimate, once converged
        # Earlier views: (odometry pose, robot-frame points, values), newest last.
        self._views: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._view_travel = 0.0

    def update(
        self,
        odom_prev: np.ndarray,
        odom_curr: np.ndarray,
        local: np.ndarray | None,
        local_resolution: float,
    ) -> PoseEstimate:
        """One filter step: motion, then (once moved far enough) measurement and
        (augmented) resampling, then the estimate; :attr:`measured` tells whether the
        measurement step ran.

        Args:
            odom_prev, odom_curr: ``(3,)`` consecutive odometry readings (odom frame).
            local: ``(H_b, W_b)`` local occupancy grid at ``odom_curr`` (robot frame), or
                None for a dropped frame (prediction only).
            local_resolution: metres per local cell.
        """
        cfg = self.config
        odom_prev = np.asarray(odom_prev, dtype=np.float64)
        odom_curr = np.asarray(odom_curr, dtype=np.float64)
        if odom_prev.shape != (3,) or odom_curr.shape != (3,):
            raise ValueError(
                f"odometry readings must be (3,), got {odom_prev.shape} and {odom_curr.shape}"
            )
        if not np.allclose(odom_prev, odom_curr):
            self.particles = motion_model(
                self.particles, odom_prev, odom_curr, cfg.motion, self.rng
            )
            if self._track is not None:
                self._track = pose_compose(self._track, pose_between(odom_prev, odom_curr))
            step = np.hypot(*(odom_curr[:2] - odom_prev[:2]))
            self._travel += float(step)
            self._view_travel += float(step)
            self._turn += float(abs(wrap_angle(odom_curr[2] - odom_prev[2])))
        self.measured = False
        due = (
            self._travel >= cfg.update_min_distance
            or self._turn >= cfg.update_min_angle
            or self._first
        )
        if local is not None and due:
            points, values = select_cells(
                local,
                local_resolution,
                cfg.num_cells,
                self.rng,
                cfg.occupied_threshold,
                cfg.free_threshold,
            )
            if cfg.history_views:
                points, values = self._with_history(odom_curr, local, local_resolution, points, values)
            self._weigh(self._likelihood(self.particles, points, values))
            self._last_measurement = (points, values)
            self.measured = True
            self._first = False
            self._travel = self._turn = 0.0
            low = effective_sample_size(self.weights) < cfg.resample_threshold * len(self.weights)
            due_injection = cfg.inject_resample is not None and self._injection() > cfg.inject_resample
            if low or due_injection:
                self._resample()
        est = self.estimate()
        if est.converged or self._track is not None:
            self._track = est.pose.copy()
        return est

    def _with_history(
        self, odom: np.ndarray, local: np.ndarray, resolution: float, points: np.ndarray, values: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The current view's cells plus ``history_cells`` of each kept earlier view, moved
        into the current robot frame by the odometry; keeps this view once the robot has
        travelled ``history_spacing`` since the last kept one (the oldest drops out)."""
        cfg = self.config
        all_points, all_values = [points], [values]
        for odom_then, p, v in self._views:
            # the earlier robot frame in the current one
            all_points.append(transform_points_2d(pose_between(odom, odom_then), p))
            all_values.append(v)
        if not self._views or self._view_travel >= cfg.history_spacing:
            kept = select_cells(
                local, resolution, cfg.history_cells, self.rng, cfg.occupied_threshold, cfg.free_threshold
            )
            self._views = [*self._views, (odom.copy(), *kept)][-cfg.history_views :]
            self._view_travel = 0.0
        return np.concatenate(all_points), np.concatenate(all_values)

    def estimate(self) -> PoseEstimate:
        """The current pose estimate (:func:`estimate`; once converged, it follows its
        cluster, see ``MCLConfig.switch_ratio``)."""
        cfg = self.config
        return estimate(
            self.particles,
            self.weights,
            cfg.cluster_cell,
            cfg.cluster_min_particles,
            cfg.converged_fraction,
            cfg.converged_spread,
            previous=self._track,
            switch_ratio=cfg.switch_ratio,
        )

    def _weigh(self, likelihood: np.ndarray) -> None:
        cfg = self.config
        w = self.weights * likelihood
        # Augmented MCL: short- and long-term averages of the measurement likelihood, over
        # the particles not injected at the last resampling (random particles score low,
        # and counting them would keep the injection going by itself).
        kept = ~self._fresh
        w_avg = float(np.mean(likelihood[kept])) if kept.any() else float(np.mean(likelihood))
        if self.w_slow == 0.0:
            self.w_slow = self.w_fast = w_avg
        else:
            self.w_slow += cfg.alpha_slow * (w_avg - self.w_slow)
            self.w_fast += cfg.alpha_fast * (w_avg - self.w_fast)
        total = w.sum()
        self.weights = w / total if total > 0 else np.full(len(w), 1.0 / len(w))

    def _likelihood(self, poses: np.ndarray, points: np.ndarray, values: np.ndarray) -> np.ndarray:
        """Step 2's likelihood of ``poses`` ``(N, 3)`` under a measurement (the selected local
        cells ``points`` and their ``values``), on this filter's map and settings."""
        cfg = self.config
        likelihood, _ = measurement_model(
            poses,
            points,
            values,
            self.match_map,
            self.spec,
            cfg.sharpness,
            cfg.outside_free_weight,
            cfg.map_free_threshold,
        )
        return likelihood

    def _injected_poses(self, count: int) -> np.ndarray:
        """``(count, 3)`` poses for the injection: uniform over the free cells, each the pick
        of ``injection_candidates`` by their likelihood under the last measurement."""
        m = self.config.injection_candidates
        if m <= 1 or self._last_measurement is None:
            return uniform_free_poses(self.free, self.spec, count, self.rng)
        candidates = uniform_free_poses(self.free, self.spec, count * m, self.rng)
        likelihood = self._likelihood(candidates, *self._last_measurement)
        total = float(likelihood.sum())
        if not total > 0:
            return candidates[:count]
        return candidates[self.rng.choice(len(candidates), size=count, p=likelihood / total)]

    def _injection(self) -> float:
        """Augmented MCL's injection fraction ``max(0, 1 - w_fast / w_slow)`` (0 when off)."""
        if self.config.alpha_fast > 0.0 and self.w_slow > 0.0:
            return max(0.0, 1.0 - self.w_fast / self.w_slow)
        return 0.0

    def _resample(self) -> None:
        cfg = self.config
        n = len(self.particles)
        idx = low_variance_resample(self.weights, self.rng)
        particles = self.particles[idx]
        particles += self.rng.standard_normal((n, 3)) * np.array(
            [cfg.jitter_xy, cfg.jitter_xy, cfg.jitter_yaw]
        )
        p_inject = min(self._injection(), cfg.max_injection)
        inject = self.rng.random(n) < p_inject
        self.injected = int(inject.sum())
        if self.injected:
            particles[inject] = self._injected_poses(self.injected)
        self._fresh = inject
        particles[:, 2] = wrap_angle(particles[:, 2])
        self.particles = particles
        self.weights = np.full(n, 1.0 / n)
