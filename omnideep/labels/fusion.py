"""360 deg label masks: fuse the labelled range-camera points of several frames in one omni image.

The range camera sees a ~40 deg frontal sector; the thesis fills the whole omni view by
rotating the robot in place and superimposing the overlapping scans registered "from
odometry and scan matching" (sections 2.3.1 and 4.7). Here:

* :func:`fuse_rotation`: the frames of an in-place rotation, each frame's labelled points
  moved into the first (reference) frame's robot frame with the refined relative poses
  (:func:`omnideep.labels.registration.refine_relative_poses`), projected into the
  reference omni image and fused by per-pixel voting into one :class:`LabelSet`;
* :func:`accumulate`: the same along an ordinary trajectory, each frame getting the points
  of the last ``window`` frames reprojected into it.

Voting (:func:`fuse_views`). Each view (one source frame's points in the target frame) is
first splatted on its own (:func:`omnideep.labels.projection.splat`, whose z-buffer keeps a
view's near surface). A view's offer at a pixel is then dropped where another view saw a
surface clearly nearer there (occlusion across views: a wall seen from the target hides
floor seen only from elsewhere). Each surviving offer votes for its class with its
confidence as the weight. The pixel's class is the class of the largest total weight, and
its confidence is::

    confidence = share * agreement,
    share      = W_win / W_all     (the winning class's share of the weight: 1 when all views agree),
    agreement  = W_win / n_win     (the mean confidence of the winning votes),

so one view alone gives back its own labels and confidences, and disagreeing views lower
the confidence. Layout votes the same way among the views with a layout label. Layout ids
are the dominant axis of the plane normal in the *robot* frame, so a vertical plane's
plane-x / plane-y id is turned with the view's relative yaw (swapped where the source axis
lies nearer the target's other axis); plane-z stays.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
from scipy import ndimage

from omnideep.classes import IGNORE, LAYOUT
from omnideep.config import config_from_dict
from omnideep.frame import Frame
from omnideep.labels.labelset import LabelSet
from omnideep.labels.projection import omni_range, project_to_omni, splat
from omnideep.labels.rangecam import class_boundaries, rangecam_points
from omnideep.labels.registration import refine_relative_poses, transform_points_2d
from omnideep.sim.robot import pose_between

__all__ = ["FusionConfig", "LabelledCloud", "fuse_views", "fuse_rotation", "accumulate"]

#: Semantic classes that vote (floor, vertical, clutter).
_NUM_SEMANTIC = 3
_PLANE_X, _PLANE_Y = LAYOUT.index("plane-x"), LAYOUT.index("plane-y")


class LabelledCloud(Protocol):
    """Labelled robot-frame points (e.g. :class:`omnideep.labels.rangecam.LabelledPoints`)."""

    points: np.ndarray  # (N, 3) metres
    semantic: np.ndarray  # (N,) uint8
    layout: np.ndarray  # (N,) uint8
    confidence: np.ndarray  # (N,) float32


#: ``points_fn(frame, rig) -> LabelledCloud``: labelled points of one frame in its robot frame.
PointsFn = Callable[[Frame, Any], LabelledCloud]


@dataclass(frozen=True)
class FusionConfig:
    """Settings of the multi-frame fusion.

    Attributes:
        radius_px: splat radius of each view in the omni image, pixels.
        range_tolerance: z-buffer tolerance within a view and across views, metres...
        range_tolerance_rel: ...plus this fraction of the nearer range.
        min_confidence: fused pixels below this confidence become unknown (``IGNORE``).
        boundary_px: fused pixels within this many pixels of another class become unknown, as
            in the single-frame labels (:func:`omnideep.labels.rangecam.class_boundaries`;
            0 keeps them): projection and plane-membership errors gather at class boundaries.
        window: frames fused by :func:`accumulate` (the current one and ``window - 1`` before it).
    """

    radius_px: float = 1.5
    range_tolerance: float = 0.1
    range_tolerance_rel: float = 0.05
    min_confidence: float = 0.0
    boundary_px: int = 1
    window: int = 5

    def __post_init__(self) -> None:
        if self.radius_px < 0 or self.range_tolerance < 0 or self.range_tolerance_rel < 0:
            raise ValueError(
                f"FusionConfig: radius_px and range tolerances must be >= 0, got {self}"
            )
        if not 0 <= self.min_confidence <= 1 or self.window < 1 or self.boundary_px < 0:
            raise ValueError(
                f"FusionConfig: need 0 <= min_confidence <= 1, window >= 1 and boundary_px >= 0, got {self}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "fusion") -> FusionConfig:
        return config_from_dict(cls, data, source=source)


def _turn_layout(layout: np.ndarray, yaw: float) -> np.ndarray:
    """Layout ids of a view whose robot frame is turned by ``yaw`` (radians) from the target's."""
    if abs(np.cos(yaw)) >= abs(np.sin(yaw)):
        return layout
    out = layout.copy()
    out[layout == _PLANE_X] = _PLANE_Y
    out[layout == _PLANE_Y] = _PLANE_X
    return out


def _range_map(
    pixels: np.ndarray, ranges: np.ndarray, shape: tuple[int, int], radius_px: float
) -> np.ndarray:
    """``(H * W,)`` nearest range (metres) of a view's points over its splat footprint; ``inf`` off it."""
    h, w = shape
    out = np.full((h, w), np.inf)
    if len(pixels):
        u = np.clip(np.rint(pixels[:, 0]).astype(np.int64), 0, w - 1)
        v = np.clip(np.rint(pixels[:, 1]).astype(np.int64), 0, h - 1)
        np.minimum.at(out, (v, u), ranges)
        # A point up to half a pixel diagonal (sqrt(0.5) px) off its rounded pixel splats up to
        # radius_px from itself: the footprint around the rounded pixel covers all of it.
        reach = radius_px + math.sqrt(0.5)
        r = int(math.floor(reach))
        dv, du = np.mgrid[-r : r + 1, -r : r + 1]
        out = ndimage.minimum_filter(
            out, footprint=du**2 + dv**2 <= reach**2, mode="constant", cval=np.inf
        )
    return out.reshape(-1)


def _check_cloud(cloud: LabelledCloud, where: str) -> np.ndarray:
    points = np.asarray(cloud.points, np.float64)
    n = len(points)
    if points.ndim != 2 or points.shape[1] != 3:
        raise ValueError(f"{where}.points must have shape (N, 3), got {points.shape}")
    for name in ("semantic", "layout", "confidence"):
        if np.shape(getattr(cloud, name)) != (n,):
            raise ValueError(
                f"{where}.{name} must have shape ({n},), got {np.shape(getattr(cloud, name))}"
            )
    return points


def fuse_views(
    clouds: Sequence[LabelledCloud],
    poses: np.ndarray,
    rig: Any,
    config: FusionConfig | None = None,
) -> LabelSet:
    """Fuse labelled point clouds of several views in one target omni image (module docstring).

    Steps: 1. **move** each cloud into the target robot frame by its pose; 2. **project**
    into the omni image (:func:`project_to_omni`); 3. **splat** each view alone (its own
    z-buffer); 4. **occlusion**: drop a view's offers where another view's nearest point over
    the splat footprint is nearer by more than the tolerance; 5. **vote** with confidences as weights;
    6. **confidence** = share x agreement; below ``min_confidence`` -> ``IGNORE``;
    7. **boundaries**: pixels within ``boundary_px`` of another class -> ``IGNORE``.

    Args:
        clouds: ``V`` labelled clouds, each in its own robot frame.
        poses: ``(V, 3)`` pose ``(x, y, yaw)`` of each view's robot frame in the target's.
        rig: the rig (``rig.camera``, ``rig.camera_height``).
        config: fusion settings.

    Returns:
        The fused :class:`LabelSet` of the target omni image.
    """
    cfg = config or FusionConfig()
    poses = np.asarray(poses, np.float64)
    if poses.shape != (len(clouds), 3):
        raise ValueError(
            f"poses must have shape ({len(clouds)}, 3) (one per cloud), got {poses.shape}"
        )
    camera = rig.camera
    h, w = camera.height, camera.width
    offers = []  # per view: (semantic, layout, confidence) splats and its nearest range per pixel
    nearest = np.full(h * w, np.inf)
    for v, (cloud, pose) in enumerate(zip(clouds, poses, strict=True)):
        # Step 1-2: move and project.
        points = transform_points_2d(pose, _check_cloud(cloud, f"clouds[{v}]"))
        pixels, valid = project_to_omni(points, camera, rig.camera_height)
        pixels, points = pixels[valid], points[valid]
        ranges = omni_range(points, rig.camera_height)
        layout = _turn_layout(np.asarray(cloud.layout, np.uint8)[valid], float(pose[2]))
        values = np.stack([np.asarray(cloud.semantic, np.uint8)[valid], layout], axis=1)
        # Step 3: this view's own splat.
        labels, conf = splat(
            pixels,
            values,
            np.asarray(cloud.confidence, np.float32)[valid],
            (h, w),
            radius_px=cfg.radius_px,
            ranges=ranges,
            range_tolerance=cfg.range_tolerance,
            range_tolerance_rel=cfg.range_tolerance_rel,
        )
        view_range = _range_map(pixels, ranges, (h, w), cfg.radius_px)
        nearest = np.minimum(nearest, view_range)
        offers.append((labels.reshape(h * w, 2), conf.reshape(-1), view_range))
    sem_w = np.zeros((h * w, _NUM_SEMANTIC))
    sem_n = np.zeros((h * w, _NUM_SEMANTIC))
    lay_w = np.zeros((h * w, len(LAYOUT)))
    pix = np.arange(h * w)
    for labels, conf, view_range in offers:
        # Step 4: occlusion across views (pixels where this view has no point of its own keep their offer).
        hidden = np.isfinite(view_range) & (
            view_range > nearest * (1 + cfg.range_tolerance_rel) + cfg.range_tolerance
        )
        sem, lay = labels[:, 0], labels[:, 1]
        # Step 5: votes.
        ok = (sem < _NUM_SEMANTIC) & (conf > 0) & ~hidden
        np.add.at(sem_w, (pix[ok], sem[ok]), conf[ok])
        np.add.at(sem_n, (pix[ok], sem[ok]), 1.0)
        ok_lay = ok & (lay < len(LAYOUT))
        np.add.at(lay_w, (pix[ok_lay], lay[ok_lay]), conf[ok_lay])
    # Step 6: winner and confidence.
    total = sem_w.sum(axis=1)
    win = sem_w.argmax(axis=1)
    w_win = sem_w[pix, win]
    n_win = sem_n[pix, win]
    has = total > 0
    confidence = np.zeros(h * w)
    confidence[has] = (w_win[has] / total[has]) * (w_win[has] / n_win[has])
    known = has & (confidence >= cfg.min_confidence)
    semantic = np.where(known, win, IGNORE).astype(np.uint8)
    # Step 7: class boundaries become unknown.
    if cfg.boundary_px > 0:
        known &= ~class_boundaries(semantic.reshape(h, w), cfg.boundary_px).reshape(-1)
        semantic[~known] = IGNORE
    layout = np.where(known & (lay_w.sum(axis=1) > 0), lay_w.argmax(axis=1), IGNORE).astype(
        np.uint8
    )
    confidence = np.where(known, confidence, 0.0).astype(np.float32)
    return LabelSet(
        semantic=semantic.reshape(h, w),
        layout=layout.reshape(h, w),
        confidence=np.clip(confidence, 0.0, 1.0).reshape(h, w),
    )


def _relative_poses(frames: Sequence[Frame], rig: Any, poses: np.ndarray | None) -> np.ndarray:
    if poses is None:
        return refine_relative_poses(frames, rig.laser).poses
    poses = np.asarray(poses, np.float64)
    if poses.shape != (len(frames), 3):
        raise ValueError(
            f"poses must have shape ({len(frames)}, 3) (one per frame), got {poses.shape}"
        )
    return poses


def fuse_rotation(
    frames: Sequence[Frame],
    rig: Any,
    *,
    points_fn: PointsFn = rangecam_points,
    poses: np.ndarray | None = None,
    config: FusionConfig | None = None,
) -> LabelSet:
    """One omni label mask of the whole view from an in-place rotation sequence.

    Args:
        frames: ``K >= 1`` frames of the rotation; the first is the reference.
        rig: the rig (``rig.camera``, ``rig.camera_height``, ``rig.laser``, what ``points_fn`` reads).
        points_fn: labelled robot-frame points of one frame (default: the range-camera pipeline).
        poses: ``(K, 3)`` pose of each frame in the first frame's robot frame; default
            :func:`refine_relative_poses` (odometry refined by laser scan matching).
        config: fusion settings.

    Returns:
        The fused :class:`LabelSet` in the reference frame's omni image.
    """
    if len(frames) == 0:
        raise ValueError("fuse_rotation: need at least one frame, got none")
    poses = _relative_poses(frames, rig, poses)
    clouds = [points_fn(frame, rig) for frame in frames]
    return fuse_views(clouds, pose_between(poses[0], poses), rig, config)


def accumulate(
    frames: Sequence[Frame],
    rig: Any,
    *,
    points_fn: PointsFn = rangecam_points,
    poses: np.ndarray | None = None,
    config: FusionConfig | None = None,
) -> list[LabelSet]:
    """Labels of each frame of a trajectory from the points of its last ``config.window`` frames.

    Args:
        frames: ``K >= 1`` consecutive frames of one sequence.
        rig: the rig.
        points_fn: labelled robot-frame points of one frame.
        poses: ``(K, 3)`` poses of the frames in one common frame (e.g. the first's); default
            :func:`refine_relative_poses`.
        config: fusion settings (``window``).

    Returns:
        ``K`` label sets, entry ``i`` in frame ``i``'s omni image.
    """
    if len(frames) == 0:
        raise ValueError("accumulate: need at least one frame, got none")
    cfg = config or FusionConfig()
    poses = _relative_poses(frames, rig, poses)
    clouds = [points_fn(frame, rig) for frame in frames]
    out = []
    for i in range(len(frames)):
        first = max(0, i - cfg.window + 1)
        in_current = pose_between(poses[i], poses[first : i + 1])
        out.append(fuse_views(clouds[first : i + 1], in_current, rig, cfg))
    return out
