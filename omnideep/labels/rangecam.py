"""Per-frame labels from the frontal range camera (thesis 2.3.1, 2.4.2, 4.7).

The pipeline of one frame, in named steps:

1. **points** (:func:`omnideep.labels.pointcloud.depth_to_points`): the depth image's valid
   pixels (every ``stride``-th row and column) back-projected with the camera's intrinsics
   and extrinsics into the robot frame;
2. **planes** (:func:`omnideep.labels.planes.fit_planes`): iterative RANSAC with an inlier
   distance growing with depth like the sensor's noise;
3. **classes** (:func:`omnideep.labels.planes.classify_planes`): floor / vertical / clutter
   and the layout class per point, with a confidence;
4. **projection** (:func:`omnideep.labels.projection.project_to_omni`) and **splatting**
   (:func:`omnideep.labels.projection.splat`) into dense omni-image labels, unknown where the
   range camera gives no evidence.

Only the depth image and the rig are read: never the frame's ground truth.
:func:`rangecam_points` stops after step 3 so a fusion step can register the labelled
points of several frames before projecting them.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from omnideep.classes import IGNORE
from omnideep.config import config_from_dict
from omnideep.frame import Frame
from omnideep.labels.labelset import LabelSet
from omnideep.labels.planes import CLUTTER, PlaneConfig, classify_planes, fit_planes
from omnideep.labels.pointcloud import depth_to_points
from omnideep.labels.projection import omni_range, project_to_omni, splat

#: Internal fill of omni pixels that no point reaches (told apart from points labelled IGNORE).
_NO_POINT = 254
#: Internal label of the points of planes whose class is unknown (they mark class boundaries).
_AMBIGUOUS_PLANE = 253

__all__ = [
    "RangecamLabelConfig",
    "LabelledPoints",
    "rangecam_points",
    "labelled_points_to_omni",
    "class_boundaries",
    "rangecam_labels",
]


@dataclass(frozen=True)
class RangecamLabelConfig:
    """Settings of the range-camera label pipeline (tuned on simulator train/val frames).

    Attributes:
        stride: use every ``stride``-th row and column of the depth image (pixels).
        planes: RANSAC and plane classification settings.
        radius_px: splat radius in the omni image, pixels.
        range_tolerance: z-buffer tolerance of the splat, metres.
        range_tolerance_rel: z-buffer tolerance of the splat, fraction of the range.
        boundary_px: omni pixels within this many pixels of another class are left unknown
            (0 keeps them).
        boundary_at_no_evidence: the edge of the range camera's evidence counts as a class
            boundary too (where a surface's points stop, e.g. a wall base whose wall is
            out of view, or a floor edge hidden from the omni camera).
        clutter_min_px: clutter regions (8-connected, after the boundaries are cut) smaller
            than this many omni pixels are left unknown: isolated blobs are mostly a wall's
            or the floor's stray points (0 keeps them).
    """

    stride: int = 2
    planes: PlaneConfig = field(default_factory=PlaneConfig)
    radius_px: float = 1.5
    range_tolerance: float = 0.1
    range_tolerance_rel: float = 0.05
    boundary_px: int = 1
    boundary_at_no_evidence: bool = True
    clutter_min_px: int = 16

    def __post_init__(self) -> None:
        bad = [
            k
            for k, ok in {
                "stride": self.stride >= 1,
                "radius_px": self.radius_px >= 0,
                "range_tolerance": self.range_tolerance >= 0,
                "range_tolerance_rel": self.range_tolerance_rel >= 0,
                "boundary_px": self.boundary_px >= 0,
                "clutter_min_px": self.clutter_min_px >= 0,
            }.items()
            if not ok
        ]
        if bad:
            raise ValueError(f"RangecamLabelConfig: invalid value for {bad}: {self}")

    @classmethod
    def from_dict(
        cls, data: Mapping[str, Any], *, source: str = "rangecam_labels"
    ) -> RangecamLabelConfig:
        """Build from a mapping; unknown fields raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)


@dataclass
class LabelledPoints:
    """Labelled range-camera points of one frame, robot frame.

    Attributes:
        points: ``(N, 3)`` float32 metres.
        semantic: ``(N,)`` uint8 floor / vertical / clutter ids or ``IGNORE``.
        layout: ``(N,)`` uint8 :data:`omnideep.classes.LAYOUT` ids or ``IGNORE``.
        confidence: ``(N,)`` float32 in ``[0, 1]``.
        pixel_index: ``(N,)`` int64 row-major index of each point's depth pixel.
        plane: ``(N,)`` int32 index of each point's RANSAC plane in this frame, -1 for none.
    """

    points: np.ndarray
    semantic: np.ndarray
    layout: np.ndarray
    confidence: np.ndarray
    pixel_index: np.ndarray
    plane: np.ndarray


def _rig_rangecam(rig: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rc = rig.rangecam
    K = np.asarray(rc.camera_matrix, np.float64)
    T = np.asarray(rc.robot_from_camera, np.float64)
    return K, T, T[:3, 3]


def rangecam_points(
    frame: Frame, rig: Any, config: RangecamLabelConfig = RangecamLabelConfig()
) -> LabelledPoints:
    """Steps 1-3: the frame's range-camera points with their labels, in the robot frame.

    Args:
        frame: reads ``frame.rangecam_depth`` only.
        rig: the rig (``rig.rangecam.camera_matrix``, ``rig.rangecam.robot_from_camera``).
        config: the pipeline settings.
    """
    depth = np.asarray(frame.rangecam_depth)
    K, T, origin = _rig_rangecam(rig)
    expected = (rig.rangecam.height, rig.rangecam.width)
    if depth.shape != expected:
        raise ValueError(
            f"frame.rangecam_depth must have shape {expected} (the rig's range camera), got {depth.shape}"
        )
    # Step 1: points.
    points, pixel_index = depth_to_points(depth, K, T, stride=config.stride)
    z = depth.reshape(-1)[pixel_index]
    # Step 2: planes, with an inlier distance that grows with depth.
    pc = config.planes
    threshold = pc.distance_threshold + pc.distance_per_metre * z.astype(np.float64)
    planes = fit_planes(points, pc, threshold=threshold, viewpoint=origin)
    # Step 3: classes.
    labels = classify_planes(planes, points, pc, viewpoint=origin)
    return LabelledPoints(
        points=points,
        semantic=labels.semantic,
        layout=labels.layout,
        confidence=labels.confidence,
        pixel_index=pixel_index,
        plane=labels.plane,
    )


def class_boundaries(
    labels: np.ndarray, radius_px: int, *, unknown: tuple[int, ...] = (IGNORE,)
) -> np.ndarray:
    """``(H, W)`` bool: pixels within ``radius_px`` (chessboard distance) of a pixel with
    another label; pixels labelled one of ``unknown`` neither count nor are marked."""
    size = 2 * radius_px + 1
    known = ~np.isin(labels, unknown)
    # max and min of the known labels in the window differ where two labels meet
    wide = np.asarray(labels).astype(np.int16)
    hi = ndimage.maximum_filter(np.where(known, wide, np.int16(-1)), size=size)
    lo = ndimage.minimum_filter(np.where(known, wide, np.int16(999)), size=size)
    return known & (hi != lo)


def labelled_points_to_omni(
    labelled: LabelledPoints, rig: Any, config: RangecamLabelConfig = RangecamLabelConfig()
) -> LabelSet:
    """Step 4: project labelled robot-frame points into the rig's omni image, densely."""
    camera = rig.camera
    pixels, valid = project_to_omni(labelled.points, camera, rig.camera_height)
    # points of planes left unknown (ambiguous vertical faces) still mark class boundaries
    semantic_in = np.where(
        (labelled.semantic == IGNORE) & (labelled.plane >= 0), _AMBIGUOUS_PLANE, labelled.semantic
    ).astype(np.uint8)
    values = np.stack([semantic_in, labelled.layout], axis=1)[valid]
    labels, conf = splat(
        pixels[valid],
        values,
        labelled.confidence[valid],
        (camera.height, camera.width),
        radius_px=config.radius_px,
        ranges=omni_range(labelled.points[valid], rig.camera_height),
        range_tolerance=config.range_tolerance,
        range_tolerance_rel=config.range_tolerance_rel,
        fill=_NO_POINT,
    )
    semantic = np.ascontiguousarray(labels[..., 0])
    layout = np.ascontiguousarray(labels[..., 1])
    # Class boundaries (unknown points' pixels included) are where projection and
    # plane-membership errors gather: unknown.
    if config.boundary_px > 0:
        unknown = (IGNORE,) if config.boundary_at_no_evidence else (_NO_POINT, IGNORE)
        edges = class_boundaries(semantic, config.boundary_px, unknown=unknown)
        semantic[edges] = IGNORE
    semantic[np.isin(semantic, (_NO_POINT, _AMBIGUOUS_PLANE))] = IGNORE
    if config.clutter_min_px > 0:
        clutter = semantic == CLUTTER
        regions, count = ndimage.label(clutter, structure=np.ones((3, 3), bool))
        if count:
            sizes = np.bincount(regions.ravel(), minlength=count + 1)
            semantic[clutter & (sizes[regions] < config.clutter_min_px)] = IGNORE
    layout[semantic == IGNORE] = IGNORE
    conf[semantic == IGNORE] = 0.0
    return LabelSet(semantic=semantic, layout=layout, confidence=conf.astype(np.float32))


def rangecam_labels(
    frame: Frame, rig: Any, config: RangecamLabelConfig = RangecamLabelConfig()
) -> LabelSet:
    """Dense omni-image labels of one frame from its range-camera depth (steps 1-4).

    Args:
        frame: reads ``frame.rangecam_depth`` only (no ground truth).
        rig: the rig: ``rig.rangecam`` (intrinsics, extrinsics), ``rig.camera`` and
            ``rig.camera_height`` (the omni camera).
        config: the pipeline settings.

    Returns:
        The :class:`LabelSet` of the omni image: ``IGNORE`` where the range camera gives
        no evidence.
    """
    return labelled_points_to_omni(rangecam_points(frame, rig, config), rig, config)
