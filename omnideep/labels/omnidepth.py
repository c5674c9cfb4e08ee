"""Labels from a 360-degree depth sensor: the omni range image itself.

For a robot that carries a 360-degree depth sensor registered with the omni camera (every
omni pixel gets a range along its own ray), floor / vertical / clutter and the surface
layout follow from geometry alone, in named steps:

1. **sensor**: the range image ``frame.omni_range`` (metres along each pixel's ray, 0 =
   invalid) is the simulator's exact ground truth, so a real sensor is simulated by adding
   Gaussian noise along the ray with std ``noise_std_m + noise_rel * range`` (default 1 cm +
   1% of the range, a time-of-flight 360 sensor; :meth:`OmniDepthConfig.exact` for none),
   then denoised by an edge-preserving ``median_px`` median (:func:`denoise_range`);
2. **points**: each pixel's unit ray (the camera model's ``unproject``, turned into the
   robot frame by :func:`omnideep.geometry.frames.omni_camera_to_robot`) times its range,
   from the viewpoint ``camera_height`` above the floor;
3. **normals**: the cross product of 3D neighbour differences ``normal_step_px`` pixels
   apart along image columns and rows (central where both neighbours are on the surface,
   one-sided at an edge), oriented towards the viewpoint. A neighbour whose range jumps by
   more than ``jump_rel * range`` per pixel of distance is on another surface and is
   skipped, so normals never straddle a depth discontinuity; where the two one-sided
   differences bend by more than ``crease_deg`` (a wall meeting the floor) the normal is
   undefined;
4. **smoothing**: unit normals agreeing within ``normal_agree_deg`` and points are averaged
   over a ``(2 s + 1)^2`` window (``s = smoothing_px``) of the neighbours on the same surface;
   the **confidence** is the length of the mean unit normal of all those neighbours (1 = all
   agree) and pixels below ``min_confidence`` get no label;
5. **classes**: *floor* where the smoothed height is within ``floor_height_m`` of 0 and the
   normal within ``floor_angle_deg`` of ``+z``; *vertical* where the normal is within
   ``vertical_angle_deg`` of horizontal, above the floor, on a surface that rises to
   ``wall_min_height_m`` (:func:`tall_vertical_surfaces`: walls and doors, not the sides of
   furniture); *clutter* where the normal is clearly off the vertical (or on a low vertical
   surface), higher than ``clutter_min_height_m``, in a region of at least ``clutter_min_px``
   pixels that stands out of the walls in depth (:func:`clutter_regions`); the layout is the
   normal's dominant robot axis (:func:`omnideep.classes.layout_from_normals`).
   ``IGNORE`` everywhere else: invalid range, outside the camera's annulus, undefined or
   inconsistent normals, normals within ``ambiguous_deg`` beyond the vertical band, low
   non-floor surfaces (creases), small isolated patches;
6. **overhang**: floor pixels under a point the robot would touch (higher than
   ``clutter_min_height_m``, no higher than ``overhang_max_height_m``, not floor, not wall
   and not over a wall's foot: a table top, a plant's foliage) are marked in ``LabelSet.overhang``, so they are not free
   (:mod:`omnideep.labels.overhang`; ``overhang_cell_m`` 0 turns it off).

Only the range image and the rig are read, never the renderer's semantic ground truth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from omnideep.classes import IGNORE, SEMANTIC, layout_from_normals
from omnideep.config import check_fields, config_from_dict
from omnideep.frame import Frame
from omnideep.geometry.camera import CameraModel
from omnideep.geometry.frames import annulus_rays
from omnideep.labels.labelset import LabelSet
from omnideep.labels.overhang import overhang_mask

__all__ = [
    "OmniDepthConfig",
    "noisy_range",
    "denoise_range",
    "range_points",
    "range_normals",
    "surface_components",
    "tall_vertical_surfaces",
    "clutter_regions",
    "omnidepth_labels",
]

_FLOOR, _VERTICAL, _CLUTTER = (SEMANTIC.index(n) for n in ("floor", "vertical", "clutter"))


@dataclass(frozen=True)
class OmniDepthConfig:
    """How labels are made from the omni range image.

    Attributes:
        noise_std_m: constant part of the simulated range noise std, metres.
        noise_rel: part of the noise std proportional to the range (0.01 = 1%).
        median_px: window of the range median filter, 0, 1 (none), 3 or 5 pixels.
        normal_step_px: pixel distance of the neighbours whose differences span a normal.
        smoothing_px: half-size ``s`` of the ``(2 s + 1)^2`` smoothing window, pixels.
        jump_rel: a neighbour ``d`` pixels away is on another surface when the ranges differ
            by more than ``jump_rel * d * range`` (a grazing floor 6 m away changes by ~8% per
            pixel on the default camera; an object 10% in front of the wall is cut off).
        normal_agree_deg: neighbours' normals within this angle are averaged, degrees.
        crease_deg: one-sided differences bending more than this leave the normal undefined.
        min_confidence: least consistency (mean unit normal length) of a labelled pixel.
        ambiguous_deg: normals up to this much beyond the vertical band get no label, degrees.
        clutter_min_height_m: clutter lies higher than this above the floor, metres.
        clutter_min_px: least size of a clutter region, pixels.
        wall_min_height_m: a vertical surface reaching this height is structure, metres
            (the default camera sees 12.5 deg above the horizon, so walls always do).
        floor_height_m: floor points lie within this height of ``z = 0``, metres.
        floor_angle_deg: floor normals lie within this angle of ``+z``, degrees.
        vertical_angle_deg: vertical normals lie within this angle of the horizontal, degrees.
        overhang_max_height_m: the robot's top: points up to this height over the floor make
            it not free, metres (camera at 1.1 m plus its housing).
        overhang_cell_m: grid cell of the overhang footprint, metres; 0 = no overhang labels.
        overhang_dilate_cells: the footprint grows by this many cells.
    """

    noise_std_m: float = 0.01
    noise_rel: float = 0.01
    median_px: int = 5
    normal_step_px: int = 2
    smoothing_px: int = 2
    jump_rel: float = 0.1
    normal_agree_deg: float = 45.0
    crease_deg: float = 45.0
    min_confidence: float = 0.9
    ambiguous_deg: float = 15.0
    clutter_min_height_m: float = 0.1
    clutter_min_px: int = 50
    wall_min_height_m: float = 1.2
    floor_height_m: float = 0.05
    floor_angle_deg: float = 15.0
    vertical_angle_deg: float = 15.0
    overhang_max_height_m: float = 1.2
    overhang_cell_m: float = 0.05
    overhang_dilate_cells: int = 1

    def __post_init__(self) -> None:
        checks = {
            "noise_std_m": self.noise_std_m >= 0,
            "noise_rel": self.noise_rel >= 0,
            "median_px": self.median_px in (0, 1, 3, 5),
            "normal_step_px": self.normal_step_px >= 1,
            "smoothing_px": self.smoothing_px >= 0,
            "jump_rel": self.jump_rel > 0,
            "normal_agree_deg": 0 < self.normal_agree_deg <= 180,
            "crease_deg": 0 < self.crease_deg <= 180,
            "min_confidence": 0 <= self.min_confidence <= 1,
            "ambiguous_deg": self.ambiguous_deg >= 0,
            "clutter_min_height_m": self.clutter_min_height_m >= 0,
            "clutter_min_px": self.clutter_min_px >= 1,
            "wall_min_height_m": self.wall_min_height_m > 0,
            "floor_height_m": self.floor_height_m > 0,
            "floor_angle_deg": 0 < self.floor_angle_deg < 90,
            "vertical_angle_deg": 0 < self.vertical_angle_deg < 90,
            "overhang_max_height_m": self.overhang_max_height_m > self.clutter_min_height_m,
            "overhang_cell_m": self.overhang_cell_m >= 0,
            "overhang_dilate_cells": self.overhang_dilate_cells >= 0,
        }
        check_fields(self, checks)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "omnidepth") -> OmniDepthConfig:
        """Build from a mapping (YAML); unknown keys raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)

    @classmethod
    def exact(cls) -> OmniDepthConfig:
        """No simulated sensor noise (the renderer's exact ranges)."""
        return cls(noise_std_m=0.0, noise_rel=0.0)


def noisy_range(
    omni_range: np.ndarray, config: OmniDepthConfig, rng: np.random.Generator | None
) -> np.ndarray:
    """The range image a 360 sensor with ``config``'s noise would return (step 1).

    Args:
        omni_range: ``(H, W)`` metres along each ray, 0 = invalid.
        config: ``noise_std_m`` and ``noise_rel`` give the std ``a + b * range``, metres.
        rng: the noise generator; needed unless the noise is zero.

    Returns:
        ``(H, W)`` float32 metres; invalid pixels stay 0, noisy ranges are kept > 0.
    """
    r = np.asarray(omni_range, np.float32)
    if config.noise_std_m == 0 and config.noise_rel == 0:
        return r.copy()
    if rng is None:
        raise ValueError(
            "omnidepth: a numpy Generator `rng` is needed to simulate range noise "
            f"(noise_std_m={config.noise_std_m}, noise_rel={config.noise_rel}); "
            "pass one, or use OmniDepthConfig.exact()"
        )
    sigma = config.noise_std_m + config.noise_rel * r
    noisy = r + sigma * rng.standard_normal(r.shape, dtype=np.float32)
    return np.where(r > 0, np.maximum(noisy, np.float32(1e-3)), np.float32(0.0)).astype(np.float32)


def denoise_range(omni_range: np.ndarray, config: OmniDepthConfig) -> np.ndarray:
    """Edge-preserving ``median_px x median_px`` median of a range image (0 = invalid stays 0).

    A median keeps depth steps and creases sharp while it divides the sensor noise; pixels
    whose window touches an invalid pixel keep their range; ``median_px`` 0 or 1 leaves the
    ranges as they are.
    """
    r = np.ascontiguousarray(omni_range, np.float32)
    if config.median_px <= 1:
        return r.copy()
    out = cv2.medianBlur(r, config.median_px)
    # next to an invalid pixel the window holds zeros: keep the sensor's own range there
    full = cv2.erode((r > 0).astype(np.uint8), np.ones((config.median_px,) * 2, np.uint8)) > 0
    return np.where(full, out, r).astype(np.float32)


def range_points(
    omni_range: np.ndarray, camera: CameraModel, camera_height: float
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame 3D points of a range image (step 2).

    Args:
        omni_range: ``(H, W)`` metres along each pixel's ray, 0 = invalid.
        camera: the omni camera model (its image size must match).
        camera_height: viewpoint height above the floor, metres.

    Returns:
        ``points (H, W, 3)`` float32 metres (0 where invalid) and ``valid (H, W)`` bool.
    """
    r = np.asarray(omni_range, np.float32)
    if r.shape != (camera.height, camera.width):
        raise ValueError(
            f"omni_range must have the camera's shape (H, W) = {(camera.height, camera.width)}, "
            f"got {r.shape}"
        )
    rays, ok = annulus_rays(camera)
    valid = ok & (r > 0) & np.isfinite(r)
    points = rays * np.where(valid, r, 0.0)[..., None]
    points[..., 2] += np.float32(camera_height)
    points[~valid] = 0.0
    return points.astype(np.float32), valid


def _shift(a: np.ndarray, dv: int, du: int, fill: Any) -> np.ndarray:
    """``out[v, u] = a[v + dv, u + du]`` (``fill`` beyond the border)."""
    h, w = a.shape[:2]
    out = np.full_like(a, fill)
    vs, vd = slice(max(dv, 0), h + min(dv, 0)), slice(max(-dv, 0), h + min(-dv, 0))
    us, ud = slice(max(du, 0), w + min(du, 0)), slice(max(-du, 0), w + min(-du, 0))
    out[vd, ud] = a[vs, us]
    return out


def _same_surface(
    r: np.ndarray, r_other: np.ndarray, dist_px: float, jump_rel: float
) -> np.ndarray:
    """Both valid (> 0) and within ``jump_rel * dist_px`` relative range of each other."""
    return (
        (r > 0)
        & (r_other > 0)
        & (np.abs(r - r_other) <= jump_rel * dist_px * np.minimum(r, r_other))
    )


def range_normals(
    points: np.ndarray,
    omni_range: np.ndarray,
    camera_height: float,
    config: OmniDepthConfig,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Smoothed surface normals of a range image on the omni pixel grid (steps 3-4).

    Args:
        points: ``(H, W, 3)`` robot-frame points, metres (:func:`range_points`).
        omni_range: ``(H, W)`` ranges, metres, 0 = invalid.
        camera_height: viewpoint height, metres (normals are turned towards it).
        config: ``normal_step_px``, ``jump_rel``, ``crease_deg``, ``smoothing_px``,
            ``normal_agree_deg`` and ``min_confidence``.

    Returns:
        ``normals (H, W, 3)`` float32 unit normals in the robot frame (0 where undefined),
        ``smoothed_points (H, W, 3)`` float32, ``confidence (H, W)`` float32 in ``[0, 1]``
        (length of the mean unit normal of the window's same-surface neighbours; 0 where
        undefined) and ``defined (H, W)`` bool.
    """
    r = np.asarray(omni_range, np.float32)
    r = np.where(np.isfinite(r) & (r > 0), r, np.float32(0.0))
    s = config.normal_step_px
    cos_crease = np.float32(math.cos(math.radians(config.crease_deg)))

    # step 3: tangents from neighbour differences, skipping neighbours across a range jump
    def tangent(dv: int, du: int) -> tuple[np.ndarray, np.ndarray]:
        fwd_ok = _same_surface(r, _shift(r, dv, du, 0.0), s, config.jump_rel)
        bwd_ok = _same_surface(r, _shift(r, -dv, -du, 0.0), s, config.jump_rel)
        fwd = _shift(points, dv, du, 0.0) - points
        bwd = points - _shift(points, -dv, -du, 0.0)
        t = np.where(fwd_ok[..., None], fwd, 0.0) + np.where(bwd_ok[..., None], bwd, 0.0)
        # a crease (wall meets floor): both neighbours on the surface but the two sides bend
        # by more than crease_deg; the normal is undefined there
        both = fwd_ok & bwd_ok
        dot = np.sum(fwd * bwd, axis=-1)
        lens = np.linalg.norm(fwd, axis=-1) * np.linalg.norm(bwd, axis=-1)
        crease = both & (dot < cos_crease * lens)
        return t, (fwd_ok | bwd_ok) & ~crease

    t_u, ok_u = tangent(0, s)
    t_v, ok_v = tangent(s, 0)
    n = np.cross(t_u, t_v)
    norm = np.linalg.norm(n, axis=-1)
    raw_ok = ok_u & ok_v & (norm > 1e-9)
    n = np.where(raw_ok[..., None], n / np.maximum(norm, 1e-12)[..., None], 0.0)
    to_viewpoint = np.array([0.0, 0.0, camera_height], np.float32) - points
    n = np.where((np.sum(n * to_viewpoint, axis=-1) < 0)[..., None], -n, n).astype(np.float32)

    # step 4: average unit normals and points over the window, on the same surface only
    k = config.smoothing_px
    cos_agree = np.float32(math.cos(math.radians(config.normal_agree_deg)))
    r_ok = np.where(raw_ok, r, np.float32(0.0))
    n_sum = np.zeros_like(n)
    p_sum = np.zeros_like(points)
    count = np.zeros(r.shape, np.float32)
    all_sum = np.zeros_like(n)  # every neighbour on the surface, for the consistency
    all_count = np.zeros(r.shape, np.float32)
    for dv in range(-k, k + 1):
        for du in range(-k, k + 1):
            n_nb = _shift(n, dv, du, 0.0)
            near = _same_surface(
                r_ok, _shift(r_ok, dv, du, 0.0), max(1.0, math.hypot(dv, du)), config.jump_rel
            )
            all_sum += near.astype(np.float32)[..., None] * n_nb
            all_count += near
            w = (near & (np.sum(n * n_nb, axis=-1) >= cos_agree)).astype(np.float32)[..., None]
            n_sum += w * n_nb
            p_sum += w * _shift(points, dv, du, 0.0)
            count += w[..., 0]
    defined = raw_ok & (count > 0)
    safe = np.maximum(count, 1.0)[..., None]
    mean_n = n_sum / safe
    length = np.linalg.norm(mean_n, axis=-1)
    defined &= length > 1e-6
    normals = np.where(defined[..., None], mean_n / np.maximum(length, 1e-12)[..., None], 0.0)
    smoothed = np.where(defined[..., None], p_sum / safe, 0.0)
    consistency = np.linalg.norm(all_sum, axis=-1) / np.maximum(all_count, 1.0)
    defined &= consistency >= config.min_confidence
    confidence = np.where(defined, np.clip(consistency, 0.0, 1.0), 0.0)
    return (
        normals.astype(np.float32),
        smoothed.astype(np.float32),
        confidence.astype(np.float32),
        defined,
    )


def surface_components(
    mask: np.ndarray, omni_range: np.ndarray, jump_rel: float, layout: np.ndarray | None = None
) -> np.ndarray:
    """Connected components of ``mask`` pixels on one surface.

    Pixels are joined with their 4-neighbours in ``mask`` whose range does not jump (by more
    than ``jump_rel`` per pixel, with a factor 2 of slack for the sensor noise) and, if
    ``layout`` is given, of the same layout class.

    Returns:
        ``(H, W)`` int64 component ids (pixels outside ``mask`` are singletons).
    """
    h, w = mask.shape
    index = np.arange(h * w).reshape(h, w)
    rows, cols = [], []
    for dv, du in ((0, 1), (1, 0)):
        a = (slice(0, h - dv), slice(0, w - du))
        b = (slice(dv, h), slice(du, w))
        link = mask[a] & mask[b] & _same_surface(omni_range[a], omni_range[b], 2.0, jump_rel)
        if layout is not None:
            link &= layout[a] == layout[b]
        rows.append(index[a][link])
        cols.append(index[b][link])
    rows_, cols_ = np.concatenate(rows), np.concatenate(cols)
    graph = sparse.coo_matrix((np.ones(len(rows_), np.int8), (rows_, cols_)), shape=(h * w, h * w))
    return csgraph.connected_components(graph, directed=False)[1].reshape(h, w)


def tall_vertical_surfaces(
    vertical: np.ndarray,
    near_vertical: np.ndarray,
    layout: np.ndarray,
    omni_range: np.ndarray,
    height: np.ndarray,
    config: OmniDepthConfig,
) -> np.ndarray:
    """Vertical pixels on surfaces that rise to ``wall_min_height_m`` (walls, doors, boards).

    Nearly vertical pixels form :func:`surface_components` (same layout class); the vertical
    pixels of a component whose highest smoothed point reaches ``wall_min_height_m`` are
    structure, the rest (the sides of furniture) are not. Joining through the nearly vertical
    pixels keeps a noisy wall in one piece.

    Args:
        vertical: ``(H, W)`` bool candidate pixels.
        near_vertical: ``(H, W)`` bool, a superset of ``vertical`` that links components.
        layout: ``(H, W)`` uint8 layout ids.
        omni_range: ``(H, W)`` metres.
        height: ``(H, W)`` smoothed height above the floor, metres.
        config: ``jump_rel`` and ``wall_min_height_m``.

    Returns:
        ``(H, W)`` bool.
    """
    component = surface_components(near_vertical, omni_range, config.jump_rel, layout).ravel()
    top = np.full(component.size, -np.inf)
    member = near_vertical.ravel()
    np.maximum.at(top, component[member], height.ravel()[member])
    return vertical & (top[component] >= config.wall_min_height_m).reshape(vertical.shape)


def clutter_regions(
    clutter: np.ndarray, wall: np.ndarray, omni_range: np.ndarray, config: OmniDepthConfig
) -> np.ndarray:
    """The ``clutter`` candidates that are objects, not noise on a wall.

    A :func:`surface_components` region of candidates is kept when it has at least
    ``clutter_min_px`` pixels and at most half of its outline continues (no range jump) into
    ``wall`` pixels: an object stands out of the wall in depth, a patch of noisy normals on
    the wall does not.

    Returns:
        ``(H, W)`` bool.
    """
    component = surface_components(clutter, omni_range, config.jump_rel)
    n = component.size
    size = np.bincount(component.ravel()[clutter.ravel()], minlength=n)
    outline = np.zeros(n)
    into_wall = np.zeros(n)
    h, w = clutter.shape
    for dv, du in ((0, 1), (1, 0)):
        a = (slice(0, h - dv), slice(0, w - du))
        b = (slice(dv, h), slice(du, w))
        for inside, outside in ((a, b), (b, a)):
            edge = clutter[inside] & ~clutter[outside]
            ids = component[inside][edge]
            np.add.at(outline, ids, 1.0)
            cont = wall[outside][edge] & _same_surface(
                omni_range[inside][edge], omni_range[outside][edge], 2.0, config.jump_rel
            )
            np.add.at(into_wall, ids[cont], 1.0)
    keep = (size >= config.clutter_min_px) & (into_wall <= 0.5 * outline)
    return clutter & keep[component]


def omnidepth_labels(
    frame: Frame,
    camera: CameraModel,
    camera_height: float,
    config: OmniDepthConfig | None = None,
    rng: np.random.Generator | None = None,
) -> LabelSet:
    """Floor / vertical / clutter, layout and confidence from the frame's omni range image.

    Args:
        frame: a frame with ``omni_range`` ``(H, W)`` metres (0 = invalid); nothing else of it
            is read.
        camera: the omni camera model (``rig.camera``).
        camera_height: viewpoint height above the floor, metres (``rig.camera_height``).
        config: thresholds and sensor noise (default :class:`OmniDepthConfig`, i.e. 1 cm + 1%
            noise; :meth:`OmniDepthConfig.exact` for none).
        rng: generator of the simulated sensor noise (required unless the noise is zero).

    Returns:
        A :class:`LabelSet` of the camera's image size.
    """
    config = config or OmniDepthConfig()
    if camera_height <= 0:
        raise ValueError(f"camera_height must be > 0 metres, got {camera_height}")
    r = denoise_range(noisy_range(frame.omni_range, config, rng), config)  # step 1
    points, valid = range_points(r, camera, camera_height)  # step 2
    r = np.where(valid, r, np.float32(0.0))
    normals, smoothed, confidence, defined = range_normals(points, r, camera_height, config)

    # step 5: classes from height and normal orientation
    nz = normals[..., 2]
    height = smoothed[..., 2]
    tilt = np.degrees(np.arcsin(np.clip(np.abs(nz), 0.0, 1.0)))  # 0 vertical .. 90 horizontal
    floor = (np.abs(height) <= config.floor_height_m) & (tilt >= 90.0 - config.floor_angle_deg)
    vertical = ~floor & (tilt <= config.vertical_angle_deg) & (height > config.floor_height_m)
    layout = layout_from_normals(normals.reshape(-1, 3), 0.0, defined.ravel()).reshape(
        defined.shape
    )
    ambiguous = (tilt > config.vertical_angle_deg) & (
        tilt <= config.vertical_angle_deg + config.ambiguous_deg
    )
    near = defined & (vertical | (ambiguous & (height > config.floor_height_m)))
    wall = tall_vertical_surfaces(vertical & defined, near, layout, r, height, config)
    # clutter: surfaces clearly off the vertical (or vertical but low: furniture sides) and
    # clear of the floor; near-vertical normals just outside the band and low surfaces that
    # are not floor (the creases where walls meet the floor) have no label
    clutter = defined & ~floor & ~wall & ~ambiguous & (height > config.clutter_min_height_m)
    clutter = clutter_regions(clutter, wall, r, config)  # noise speckles on walls are no objects
    semantic = np.full(defined.shape, IGNORE, np.uint8)
    semantic[clutter] = _CLUTTER
    semantic[wall] = _VERTICAL
    semantic[floor] = _FLOOR
    semantic[~defined] = IGNORE
    defined = semantic != IGNORE
    layout[~defined] = IGNORE
    confidence = np.where(defined, confidence, np.float32(0.0)).astype(np.float32)
    overhang = None
    if config.overhang_cell_m > 0:  # step 6, on the sensor's points (every valid pixel)
        overhang = overhang_mask(
            points, valid, semantic == _FLOOR, semantic == _VERTICAL, min_height=config.clutter_min_height_m,
            max_height=config.overhang_max_height_m, cell=config.overhang_cell_m,
            dilate_cells=config.overhang_dilate_cells,
        )
    return LabelSet(semantic=semantic, layout=layout, confidence=confidence, overhang=overhang)
