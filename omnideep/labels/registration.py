"""2D scan matching of laser scans: relative poses of a sequence refined from odometry (thesis 2.3.1).

The 360 deg label masks of the thesis come from "the superposition of overlapping scans
(10 deg overlaps) from odometry and scan matching". This module gives the registration half:

* :func:`laser_points`: one laser scan (``Frame.laser``) as robot-frame 2D points;
* :func:`icp_2d`: iterative closest point between two 2D point sets (point-to-line by
  default, point-to-point on request), with a KD-tree (``scipy.spatial.cKDTree``) and
  outlier rejection by distance;
* :func:`refine_relative_poses`: the pose of every frame of a sequence in the first
  frame's robot frame, from the (noisy) odometry refined by ICP of consecutive scans
  (chained) and against the first scan (which removes the chain's drift wherever the two
  scans overlap); where ICP does not converge the odometry increment is kept.

A 2D pose ``(x, y, yaw)`` (metres, radians) of frame ``b`` in frame ``a`` maps ``b``'s
points into ``a``: ``p_a = R(yaw) p_b + (x, y)``. Ground truth (``Frame.pose``) is never read.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from omnideep.config import config_from_dict
from omnideep.frame import Frame
from omnideep.sim.laser import LaserConfig, laser_azimuths
from omnideep.sim.robot import pose_between, pose_compose

__all__ = [
    "ICPConfig",
    "ICPResult",
    "RelativePoses",
    "transform_points_2d",
    "laser_points",
    "icp_2d",
    "refine_relative_poses",
]

#: Laser readings within this of ``max_range`` count as "nothing hit", metres.
_MAX_RANGE_MARGIN = 1e-3


@dataclass(frozen=True)
class ICPConfig:
    """Settings of :func:`icp_2d`.

    Attributes:
        method: ``"point_to_line"`` (residuals along the target's local line normal; fast and
            accurate on walls) or ``"point_to_point"``.
        max_iterations: iteration limit.
        max_distance: largest accepted correspondence distance at the first iteration, metres.
        min_distance: the correspondence gate shrinks geometrically to this, metres.
        gate_decay: factor applied to the gate each iteration (dimensionless, in ``(0, 1]``).
        normal_neighbours: target neighbours used to fit each local line (point-to-line).
        tolerance_translation: convergence when the update is below this, metres...
        tolerance_rotation: ...and below this, radians.
        min_inlier_fraction: ICP counts as converged only if at least this fraction of the
            source points has a correspondence within the final gate.
        max_rms: ...and the final inlier RMS residual is below this, metres.
    """

    method: Literal["point_to_line", "point_to_point"] = "point_to_line"
    max_iterations: int = 60
    max_distance: float = 0.5
    min_distance: float = 0.08
    gate_decay: float = 0.8
    normal_neighbours: int = 5
    tolerance_translation: float = 1e-3
    tolerance_rotation: float = 1e-3
    min_inlier_fraction: float = 0.5
    max_rms: float = 0.05

    def __post_init__(self) -> None:
        if self.method not in ("point_to_line", "point_to_point"):
            raise ValueError(
                f"ICPConfig.method must be 'point_to_line' or 'point_to_point', got {self.method!r}"
            )
        if self.max_iterations < 1 or self.normal_neighbours < 2:
            raise ValueError(
                f"ICPConfig: need max_iterations >= 1 and normal_neighbours >= 2, got {self}"
            )
        if not 0 < self.min_distance <= self.max_distance or not 0 < self.gate_decay <= 1:
            raise ValueError(
                f"ICPConfig: need 0 < min_distance <= max_distance and 0 < gate_decay <= 1, got {self}"
            )
        if not 0 <= self.min_inlier_fraction <= 1 or self.max_rms <= 0:
            raise ValueError(
                f"ICPConfig: need 0 <= min_inlier_fraction <= 1 and max_rms > 0, got {self}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "icp") -> ICPConfig:
        return config_from_dict(cls, data, source=source)


class ICPResult(NamedTuple):
    """What :func:`icp_2d` found (unpacks as ``pose, rms, converged``).

    Attributes:
        pose: ``(3,)`` ``(x, y, yaw)`` of the source frame in the target frame.
        rms: RMS residual of the final inlier correspondences, metres (``inf`` if none).
        converged: the update became small within ``max_iterations`` and the inlier fraction
            and RMS pass :class:`ICPConfig`'s thresholds.
    """

    pose: np.ndarray
    rms: float
    converged: bool


@dataclass
class RelativePoses:
    """Poses of each frame of a sequence in the first frame's robot frame.

    Attributes:
        poses: ``(K, 3)`` refined ``(x, y, yaw)``; ``poses[0]`` is zero.
        odometry: ``(K, 3)`` the same from odometry alone.
        converged: ``(K,)`` bool, whether scan matching refined frame ``k`` (``True`` for 0).
        rms: ``(K,)`` float, the accepted match's RMS residual, metres (``nan`` where none).
    """

    poses: np.ndarray
    odometry: np.ndarray
    converged: np.ndarray
    rms: np.ndarray


# --------------------------------------------------------------------------------------
# 2D rigid transforms
# --------------------------------------------------------------------------------------


def _check_pose(pose: np.ndarray, name: str) -> np.ndarray:
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape[-1:] != (3,):
        raise ValueError(f"{name} must have shape (..., 3) as (x, y, yaw), got {pose.shape}")
    return pose


def transform_points_2d(pose: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``(N, 2+)`` points of frame ``b`` into frame ``a`` given ``pose`` = ``b`` in ``a``.

    Only the first two coordinates are rotated and shifted; others (e.g. ``z``) are kept.
    """
    pose = _check_pose(pose, "pose")
    if pose.shape != (3,):
        raise ValueError(f"pose must have shape (3,), got {pose.shape}")
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] < 2:
        raise ValueError(f"points must have shape (N, 2) or (N, 3), got {points.shape}")
    c, s = math.cos(pose[2]), math.sin(pose[2])
    out = points.copy()
    out[:, 0] = c * points[:, 0] - s * points[:, 1] + pose[0]
    out[:, 1] = s * points[:, 0] + c * points[:, 1] + pose[1]
    return out


# --------------------------------------------------------------------------------------
# laser scans
# --------------------------------------------------------------------------------------


def laser_points(frame: Frame, laser_config: LaserConfig) -> np.ndarray:
    """The laser scan of ``frame`` as robot-frame 2D points, max-range beams dropped.

    Beam ``i`` leaves the scanner centre ``(mount_x, 0)`` at azimuth
    :func:`omnideep.sim.laser.laser_azimuths` ``[i]`` (docs/CONVENTIONS.md).

    Args:
        frame: a frame with ``laser`` ``(num_beams,)`` ranges in metres.
        laser_config: the scanner (beams, mounting, max range).

    Returns:
        ``(M, 2)`` float64 points ``(x, y)`` in metres, ``M <= num_beams``.
    """
    ranges = np.asarray(frame.laser, dtype=np.float64)
    if ranges.shape != (laser_config.num_beams,):
        raise ValueError(
            f"frame.laser must have shape ({laser_config.num_beams},) for this LaserConfig, got {ranges.shape}"
        )
    az = laser_azimuths(laser_config)
    keep = (
        np.isfinite(ranges) & (ranges < laser_config.max_range - _MAX_RANGE_MARGIN) & (ranges > 0)
    )
    r = ranges[keep]
    return np.stack([laser_config.mount_x + r * np.cos(az[keep]), r * np.sin(az[keep])], axis=1)


# --------------------------------------------------------------------------------------
# ICP
# --------------------------------------------------------------------------------------


def _check_points(points: np.ndarray, name: str) -> np.ndarray:
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 2:
        raise ValueError(f"{name} must have shape (N, 2), got {points.shape}")
    return points


def _line_normals(target: np.ndarray, tree: cKDTree, k: int) -> np.ndarray:
    """``(K, 2)`` unit normals of the line through each target point's ``k`` nearest neighbours."""
    k = min(k, len(target))
    _, idx = tree.query(target, k=k)
    nb = target[idx.reshape(len(target), k)]
    centred = nb - nb.mean(axis=1, keepdims=True)
    cov = np.einsum("nki,nkj->nij", centred, centred)
    _, vecs = np.linalg.eigh(cov)  # ascending eigenvalues: the first vector is the normal
    return vecs[:, :, 0]


def _solve_point_to_point(src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """Closed-form rigid motion ``(x, y, yaw)`` minimising ``sum |R src + t - dst|^2`` (Kabsch)."""
    ms, md = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - ms, dst - md
    yaw = math.atan2(
        np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]), np.sum(a[:, 0] * b[:, 0] + a[:, 1] * b[:, 1])
    )
    c, s = math.cos(yaw), math.sin(yaw)
    t = md - np.array([c * ms[0] - s * ms[1], s * ms[0] + c * ms[1]])
    return np.array([t[0], t[1], yaw])


def _solve_point_to_line(src: np.ndarray, dst: np.ndarray, normals: np.ndarray) -> np.ndarray:
    """Linearised (small-angle) motion minimising ``sum ((R src + t - dst) . n)^2``.

    A tiny ridge term keeps the 3x3 normal equations solvable where the lines leave a
    direction unconstrained (a straight corridor): that direction then does not move.
    """
    n = normals
    cross = src[:, 0] * n[:, 1] - src[:, 1] * n[:, 0]
    jac = np.stack([n[:, 0], n[:, 1], cross], axis=1)
    res = np.sum((dst - src) * n, axis=1)
    lhs = jac.T @ jac + 1e-6 * len(src) * np.eye(3)
    return np.linalg.solve(lhs, jac.T @ res)


def icp_2d(
    source: np.ndarray,
    target: np.ndarray,
    initial: np.ndarray,
    *,
    config: ICPConfig | None = None,
) -> ICPResult:
    """Align 2D point set ``source`` to ``target`` by iterative closest point.

    Steps (per iteration): 1. **transform** the source by the current pose; 2. **match**
    each source point to its nearest target point (KD-tree); 3. **reject** pairs farther
    than the gate (which shrinks from ``max_distance`` to ``min_distance``, metres) and, in
    point-to-point mode, beyond 3x the median inlier distance; 4. **solve** the increment
    (closed form for point-to-point, linearised least squares along the target's line
    normals for point-to-line) and compose it onto the pose; 5. **stop** when the increment
    is below the tolerances.

    Args:
        source: ``(M, 2)`` points in the source frame, metres.
        target: ``(K, 2)`` points in the target frame, metres.
        initial: ``(3,)`` guess of the source frame's pose ``(x, y, yaw)`` in the target frame.
        config: settings (defaults if ``None``).

    Returns:
        :class:`ICPResult` ``(pose (3,), rms, converged)``.
    """
    cfg = config or ICPConfig()
    source = _check_points(source, "source")
    target = _check_points(target, "target")
    pose = _check_pose(initial, "initial").copy()
    if pose.shape != (3,):
        raise ValueError(f"initial must have shape (3,), got {pose.shape}")
    if len(source) < 3 or len(target) < cfg.normal_neighbours:
        return ICPResult(pose, float("inf"), False)
    tree = cKDTree(target)
    normals = (
        _line_normals(target, tree, cfg.normal_neighbours)
        if cfg.method == "point_to_line"
        else None
    )
    gate = cfg.max_distance
    small_step = False
    rms, inliers = float("inf"), 0
    for _ in range(cfg.max_iterations):
        # Step 1-2: transform and match.
        moved = transform_points_2d(pose, source)
        dist, idx = tree.query(moved, distance_upper_bound=gate)
        # Step 3: reject outliers by distance.
        keep = np.isfinite(dist)
        if cfg.method == "point_to_point" and keep.sum() > 0:
            keep &= dist <= max(3.0 * float(np.median(dist[keep])), cfg.min_distance)
        inliers = int(keep.sum())
        if inliers < 3:
            return ICPResult(pose, float("inf"), False)
        src, dst = moved[keep], target[idx[keep]]
        # Step 4: solve the increment (in the target frame) and compose it onto the pose.
        if normals is None:
            delta = _solve_point_to_point(src, dst)
        else:
            delta = _solve_point_to_line(src, dst, normals[idx[keep]])
        pose = pose_compose(delta, pose)
        # Step 5: stop when the update is small and the gate has reached its final size.
        small_step = (
            math.hypot(delta[0], delta[1]) < cfg.tolerance_translation
            and abs(delta[2]) < cfg.tolerance_rotation
        )
        if small_step and gate <= cfg.min_distance:
            break
        gate = max(cfg.min_distance, gate * cfg.gate_decay)
    # Final residual over the final gate's inliers.
    moved = transform_points_2d(pose, source)
    dist, idx = tree.query(moved, distance_upper_bound=gate)
    keep = np.isfinite(dist)
    if keep.sum() >= 3:
        if normals is None:
            res = dist[keep]
        else:
            res = np.sum((moved[keep] - target[idx[keep]]) * normals[idx[keep]], axis=1)
        rms = float(np.sqrt(np.mean(res**2)))
    converged = bool(
        small_step and keep.sum() >= cfg.min_inlier_fraction * len(source) and rms <= cfg.max_rms
    )
    return ICPResult(pose, rms, converged)


# --------------------------------------------------------------------------------------
# sequences
# --------------------------------------------------------------------------------------


def refine_relative_poses(
    frames: Sequence[Frame],
    laser_config: LaserConfig,
    *,
    config: ICPConfig | None = None,
    max_correction: tuple[float, float] = (0.15, math.radians(10.0)),
) -> RelativePoses:
    """Poses of each frame in the first frame's robot frame, from odometry refined by ICP.

    Steps: 1. **odometry**: ``inv(odo_0) * odo_k`` from ``Frame.odometry``; 2. **chain**:
    match scan ``k`` to scan ``k - 1`` starting from the odometry increment, and compose the
    matched increment onto frame ``k - 1``'s pose (the odometry increment where ICP does not
    converge or moves the guess by more than ``max_correction``); 3. **close**: match scan
    ``k`` to the first scan starting from the chained pose and take that pose where it
    converges within ``max_correction`` of the chain (the scans overlap there, which bounds
    the chain's drift; for an in-place turn, the first and last ~150 deg of the turn).

    Args:
        frames: ``K >= 1`` frames of one sequence (``laser`` and ``odometry`` are read).
        laser_config: the scanner the scans come from.
        config: ICP settings.
        max_correction: largest accepted ICP change of a guess ``(metres, radians)``; larger
            changes are taken as wrong matches.

    Returns:
        :class:`RelativePoses`.
    """
    if len(frames) == 0:
        raise ValueError("refine_relative_poses: need at least one frame, got none")
    odo = np.stack([_check_pose(f.odometry, f"frames[{k}].odometry") for k, f in enumerate(frames)])
    if odo.shape[1:] != (3,):
        raise ValueError(f"frame odometry must be (3,) each, got {odo.shape[1:]}")
    # Step 1: odometry relative to the first frame.
    odometry = pose_between(odo[0], odo)
    scans = [laser_points(f, laser_config) for f in frames]
    poses = np.zeros_like(odometry)
    converged = np.zeros(len(frames), bool)
    converged[0] = True
    rms = np.full(len(frames), np.nan)
    rms[0] = 0.0

    def accept(result: ICPResult, guess: np.ndarray) -> bool:
        change = pose_between(guess, result.pose)
        return (
            result.converged
            and math.hypot(change[0], change[1]) <= max_correction[0]
            and abs(change[2]) <= max_correction[1]
        )

    for k in range(1, len(frames)):
        # Step 2: chain to the previous scan.
        step = pose_between(odometry[k - 1], odometry[k])
        chained = icp_2d(scans[k], scans[k - 1], step, config=config)
        if accept(chained, step):
            poses[k] = pose_compose(poses[k - 1], chained.pose)
            converged[k], rms[k] = True, chained.rms
        else:
            poses[k] = pose_compose(poses[k - 1], step)
        # Step 3: close against the first scan where they overlap.
        closed = icp_2d(scans[k], scans[0], poses[k], config=config)
        if accept(closed, poses[k]):
            poses[k] = closed.pose
            converged[k], rms[k] = True, closed.rms
    return RelativePoses(poses=poses, odometry=odometry, converged=converged, rms=rms)
