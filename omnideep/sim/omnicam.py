"""The omnidirectional (catadioptric) camera: rays, ray casting, ground truth and image formation.

Rendering one omni frame is four named steps:

1. **rays** (once per camera, cached by :func:`omni_geometry`): every pixel centre inside the
   mirror annulus is lifted with the camera model's ``unproject`` to a unit ray in the omni
   camera frame, then rotated into the robot frame (``omnideep.geometry.frames``); the
   viewpoint sits ``camera_height`` above the floor on the robot's ``z`` axis;
2. **cast**: the rays are turned by the robot's yaw, placed at its position and cast into the
   world (:class:`omnideep.sim.scene.Scene`);
3. **ground truth** per pixel (:func:`omni_ground_truth`): semantic class
   (:data:`omnideep.classes.SEMANTIC`, ``void`` where a ray leaves the building), layout class
   (:data:`omnideep.classes.LAYOUT`) from the hit normal expressed in the *robot* frame
   (plane-x / plane-y / plane-z by its dominant axis), instance ids, range along the ray and
   the valid mask (the annulus);
4. **image formation** (:func:`apply_camera_effects`): the shaded linear radiance of the hits
   (``sim/appearance.shade`` or any shader) is composed with the camera's own reflection in the
   blind spot, then exposure, white balance, vignetting, optical blur, sensor noise, gamma,
   the black outside the mirror rim and JPEG compression are applied.

Frames and image axes follow docs/CONVENTIONS.md: robot forward is image up, robot left is
image left.
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import cv2
import numba
import numpy as np

from omnideep.classes import IGNORE, SEMANTIC, layout_from_normals
from omnideep.config import check_fields, config_from_dict
from omnideep.geometry.camera import CameraModel
from omnideep.geometry.catadioptric import UnifiedCamera
from omnideep.geometry.frames import annulus_rays
from omnideep.sim.scene import Hits, Scene

__all__ = [
    "CameraEffects",
    "OmniGeometry",
    "OmniRender",
    "Shader",
    "default_omni_camera",
    "omni_geometry",
    "world_rays",
    "rays_to_world",
    "random_bytes",
    "cast_omni",
    "omni_ground_truth",
    "apply_camera_effects",
    "render_omni",
    "NO_INSTANCE",
]

#: ``omni_instance`` value of pixels that see no surface (outside the annulus or a miss).
NO_INSTANCE = -1

#: ``shader(hits, origins (N, 3), directions (N, 3), rng) -> (N, 3)`` float32 linear RGB.
Shader = Callable[[Hits, np.ndarray, np.ndarray, np.random.Generator], np.ndarray]

_VOID = SEMANTIC.index("void")


def default_omni_camera(
    size: int = 256,
    *,
    xi: float = 0.85,
    theta_min_deg: float = 27.5,
    theta_max_deg: float = 102.5,
    rim_margin_px: float = 2.0,
) -> UnifiedCamera:
    """A hyperbolic-mirror omni camera looking down at the floor (thesis 1.1: 75 deg vertical FOV).

    The mirror rim (``r_max``) sees rays ``theta_max_deg`` from the nadir (12.5 deg above the
    horizon by default) and the blind spot's edge (``r_min``) rays ``theta_min_deg`` from it,
    which hit the floor about 0.55 m from the robot's centre at a 1.1 m camera height,
    beyond the Pioneer's body.

    Args:
        size: image width and height, pixels.
        xi: mirror parameter of the unified model (hyperbolic: 0 < xi < 1).
        theta_min_deg, theta_max_deg: angles from the optical axis of the rays at the blind
            spot's edge and at the mirror rim, degrees.
        rim_margin_px: gap between the rim circle and the image border, pixels.
    """
    if not 0.0 <= theta_min_deg < theta_max_deg < 180.0:
        raise ValueError(
            f"need 0 <= theta_min_deg < theta_max_deg < 180, got {theta_min_deg}, {theta_max_deg}"
        )
    c = (size - 1) / 2.0
    r_max = size / 2.0 - rim_margin_px
    t_max, t_min = math.radians(theta_max_deg), math.radians(theta_min_deg)
    if math.cos(t_max) + xi <= 0:
        raise ValueError(
            f"theta_max_deg={theta_max_deg} is beyond what a mirror with xi={xi} images"
        )
    f = r_max * (math.cos(t_max) + xi) / math.sin(t_max)
    r_min = f * math.sin(t_min) / (math.cos(t_min) + xi)
    return UnifiedCamera(
        xi=xi, fx=f, fy=f, cx=c, cy=c, width=size, height=size, r_min=r_min, r_max=r_max
    )


@dataclass(frozen=True)
class CameraEffects:
    """How the omni camera turns linear radiance into an 8-bit image.

    Attributes:
        exposure: fixed gain on the linear radiance.
        auto_exposure: scale the gain so that the mean intensity of the annulus becomes
            ``auto_exposure_target`` (within ``exposure_range``).
        auto_exposure_target: mean linear intensity the auto-exposure aims at.
        exposure_range: ``(min, max)`` gain the auto-exposure may choose.
        exposure_jitter: std of the log gain, drawn per frame.
        white_balance_jitter: std of the log per-channel gain, drawn per frame.
        vignetting: relative loss of intensity at the mirror rim,
            ``gain = 1 - vignetting (r / r_max)^2``.
        blur_sigma_px: Gaussian optical blur, pixels (0: none).
        shot_noise: photon noise variance per unit linear intensity.
        read_noise: read-out noise std, linear intensity units.
        gamma: display gamma of the 8-bit encoding.
        jpeg_quality: JPEG quality 1..100 of the compressed image; 0 stores it uncompressed.
        blind_spot: draw the camera's own reflection in the blind spot (else leave it black).
    """

    exposure: float = 1.0
    auto_exposure: bool = True
    auto_exposure_target: float = 0.2
    exposure_range: tuple[float, float] = (0.3, 6.0)
    exposure_jitter: float = 0.12
    white_balance_jitter: float = 0.03
    vignetting: float = 0.35
    blur_sigma_px: float = 0.6
    shot_noise: float = 0.0015
    read_noise: float = 0.004
    gamma: float = 2.2
    jpeg_quality: int = 90
    blind_spot: bool = True

    def __post_init__(self) -> None:
        checks = {
            "exposure": self.exposure > 0,
            "auto_exposure_target": self.auto_exposure_target > 0,
            "exposure_range": 0 < self.exposure_range[0] <= self.exposure_range[1],
            "exposure_jitter": self.exposure_jitter >= 0,
            "white_balance_jitter": self.white_balance_jitter >= 0,
            "vignetting": 0 <= self.vignetting < 1,
            "blur_sigma_px": self.blur_sigma_px >= 0,
            "shot_noise": self.shot_noise >= 0,
            "read_noise": self.read_noise >= 0,
            "gamma": self.gamma > 0,
            "jpeg_quality": 0 <= self.jpeg_quality <= 100,
        }
        check_fields(self, checks)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "camera_effects") -> CameraEffects:
        return config_from_dict(cls, data, source=source)

    @classmethod
    def ideal(cls) -> CameraEffects:
        """No exposure change, vignetting, blur, noise or compression (gamma only)."""
        return cls(
            auto_exposure=False,
            exposure_jitter=0.0,
            white_balance_jitter=0.0,
            vignetting=0.0,
            blur_sigma_px=0.0,
            shot_noise=0.0,
            read_noise=0.0,
            jpeg_quality=0,
        )


@dataclass(frozen=True, eq=False)
class OmniGeometry:
    """The per-camera constants of rendering, computed once (:func:`omni_geometry`).

    Attributes:
        camera: the camera model.
        camera_height: height of the viewpoint above the floor, metres.
        pixel_index: ``(N,)`` int64 flat indices (``v * W + u``) of the annulus pixels, in
            :func:`tile_order`.
        rays_robot: ``(N, 3)`` float32 unit rays of those pixels in the robot frame.
        valid: ``(H, W)`` bool, the annulus.
        radius: ``(H, W)`` float32 distance of each pixel centre from the mirror centre, pixels.
        r_min, r_max: blind-spot and rim radii, pixels.
    """

    camera: CameraModel
    camera_height: float
    pixel_index: np.ndarray
    rays_robot: np.ndarray
    valid: np.ndarray
    radius: np.ndarray
    r_min: float
    r_max: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape


def tile_order(rows: np.ndarray, cols: np.ndarray, tile: int = 8) -> np.ndarray:
    """A permutation visiting pixels tile by tile (``tile x tile`` blocks, row-major inside).

    Casting rays in this order keeps neighbouring rays together, which makes the ray caster's
    traversal ~10% cheaper than scan-line order (measured with Open3D on one core).
    """
    return np.lexsort((cols % tile, rows % tile, cols // tile, rows // tile))


@functools.lru_cache(maxsize=16)
def omni_geometry(camera: CameraModel, camera_height: float) -> OmniGeometry:
    """Rays of the annulus pixels of ``camera`` in the robot frame (cached per camera and height).

    Args:
        camera: any omnideep camera model (hashable frozen dataclass) with an ``annulus``.
        camera_height: viewpoint height above the floor, metres (> 0).
    """
    if camera_height <= 0:
        raise ValueError(f"camera_height must be > 0 metres, got {camera_height}")
    h, w = camera.height, camera.width
    annulus = camera.annulus
    rays, ok = annulus_rays(camera)  # pixels without a ray (beyond the sphere's image) are invalid
    valid = ok.copy()
    flat = np.flatnonzero(valid.ravel())
    rays_robot = rays.reshape(-1, 3)[flat]
    order = tile_order(flat // w, flat % w)
    flat, rays_robot = flat[order], rays_robot[order]
    v, u = np.mgrid[0:h, 0:w].astype(np.float32)
    radius = np.hypot(u - annulus.cx, v - annulus.cy).astype(np.float32)
    r_max = min(
        float(annulus.r_max),
        float(np.hypot(max(annulus.cx, w - annulus.cx), max(annulus.cy, h - annulus.cy))),
    )
    rays_robot = np.ascontiguousarray(rays_robot)
    rays_robot.setflags(write=False)  # cached and shared: read-only
    return OmniGeometry(
        camera=camera,
        camera_height=float(camera_height),
        pixel_index=flat.astype(np.int64),
        rays_robot=rays_robot,
        valid=valid,
        radius=radius,
        r_min=float(annulus.r_min),
        r_max=r_max,
    )


def random_bytes(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n,)`` uniformly random uint8 from ``rng``'s bit generator (deterministic in its
    state; several times faster than ``rng.bytes`` or ``rng.integers``), for sensor noise."""
    return rng.bit_generator.random_raw((n + 7) // 8).view(np.uint8)[:n]


def _pose(pose: np.ndarray) -> np.ndarray:
    p = np.asarray(pose, dtype=np.float64)
    if p.shape != (3,):
        raise ValueError(f"pose must have shape (3,) as (x, y, yaw), got {p.shape}")
    return p


def world_rays(pose: np.ndarray, rays_robot: np.ndarray, origin_robot: np.ndarray) -> np.ndarray:
    """Robot-frame rays ``(N, 3)`` from one robot-frame point ``(3,)`` as world rays packed for
    :meth:`omnideep.sim.scene.Scene.cast_rays`.

    Args:
        pose: ``(3,)`` robot pose ``(x, y, yaw)`` in the world.
        rays_robot: ``(N, 3)`` unit directions in the robot frame.
        origin_robot: ``(3,)`` ray origin in the robot frame, metres.

    Returns:
        ``(N, 6)`` float32 rows ``(origin, direction)``, world frame.
    """
    x, y, yaw = _pose(pose)
    c, s = math.cos(yaw), math.sin(yaw)
    o = np.asarray(origin_robot, dtype=np.float64)
    r = np.asarray(rays_robot, np.float32)
    if r.ndim != 2 or r.shape[1] != 3 or o.shape != (3,):
        raise ValueError(
            f"need rays_robot (N, 3) and origin_robot (3,), got {r.shape} and {o.shape}"
        )
    rays = np.empty((len(r), 6), np.float32)
    _world_rays(
        r,
        np.float32(c),
        np.float32(s),
        np.array([x + c * o[0] - s * o[1], y + s * o[0] + c * o[1], o[2]], np.float32),
        rays,
    )
    return rays


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _world_rays(rays_robot, c, s, origin, out):
    """:func:`world_rays`' rows ``out`` ``(N, 6)``: the world ``origin`` ``(3,)`` and the
    robot-frame directions ``(N, 3)`` turned by the yaw's float32 cosine ``c`` and sine
    ``s``, each turned component as one fused multiply-add (``dy * -s + round(dx * c)``,
    the products exact in float64: what numpy's matrix product gave, bit for bit)."""
    ox, oy, oz = origin[0], origin[1], origin[2]
    for i in range(rays_robot.shape[0]):
        dx, dy = rays_robot[i, 0], rays_robot[i, 1]
        out[i, 0], out[i, 1], out[i, 2] = ox, oy, oz
        out[i, 3] = np.float32(np.float64(dy) * np.float64(-s) + np.float64(dx * c))
        out[i, 4] = np.float32(np.float64(dy) * np.float64(c) + np.float64(dx * s))
        out[i, 5] = rays_robot[i, 2]


def rays_to_world(
    pose: np.ndarray, rays_robot: np.ndarray, origin_robot: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Robot-frame rays ``(N, 3)`` from one robot-frame point ``(3,)`` into world ``origins, directions``.

    Args:
        pose: ``(3,)`` robot pose ``(x, y, yaw)`` in the world.
        rays_robot: ``(N, 3)`` unit directions in the robot frame.
        origin_robot: ``(3,)`` ray origin in the robot frame, metres.

    Returns:
        ``origins (N, 3)`` and ``directions (N, 3)``, float32, world frame (the two halves of
        :func:`world_rays`).
    """
    rays = world_rays(pose, rays_robot, origin_robot)
    return rays[:, :3], rays[:, 3:]


def cast_omni(
    scene: Scene, pose: np.ndarray, geometry: OmniGeometry
) -> tuple[Hits, np.ndarray, np.ndarray]:
    """Cast the annulus rays from the robot at ``pose``.

    Returns:
        ``hits`` (``N`` rays, in ``geometry.pixel_index`` order), ``origins (N, 3)`` and
        ``directions (N, 3)`` in the world frame.
    """
    rays = world_rays(pose, geometry.rays_robot, np.array([0.0, 0.0, geometry.camera_height]))
    return (
        scene.cast_rays(rays, viewpoint=rays[0, :3] if len(rays) else None),
        rays[:, :3],
        rays[:, 3:],
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _scatter_ground_truth(
    pixel, t, hit, semantic, object_id, layout_table, layout_row, range_img, semantic_img,
    layout_img, instance_img,
):
    """:func:`omni_ground_truth`'s images (flat): ray ``i`` writes pixel ``pixel[i]``, its
    range (0 for a miss), semantic class (void for a miss), instance (:data:`NO_INSTANCE`
    for a miss) and layout class ``layout_table[layout_row[i]]``."""
    for i in range(pixel.shape[0]):
        j = pixel[i]
        if hit[i]:
            range_img[j] = t[i]
            semantic_img[j] = semantic[i]
            instance_img[j] = object_id[i]
        else:
            range_img[j] = 0.0
            semantic_img[j] = _VOID
            instance_img[j] = NO_INSTANCE
        layout_img[j] = layout_table[layout_row[i]]


def omni_ground_truth(
    hits: Hits, yaw: float, geometry: OmniGeometry, *, scene: Scene | None = None
) -> dict[str, np.ndarray]:
    """Per-pixel ground truth images from the hits of the annulus rays.

    Args:
        hits: the hits of the annulus rays (in ``geometry.pixel_index`` order).
        yaw: robot yaw, radians.
        geometry: the camera's cached geometry.
        scene: the scene ``hits`` were cast in; if given (with ``hits.triangle``), the layout
            class is found once per triangle instead of once per ray (the same classes).

    Returns:
        ``range`` (H, W) float32 metres along the ray (0 where invalid or nothing was hit),
        ``semantic`` (H, W) uint8 (``IGNORE`` outside the annulus, ``void`` for misses),
        ``layout`` (H, W) uint8 (``IGNORE`` outside the annulus and for misses),
        ``instance`` (H, W) int32 (:data:`NO_INSTANCE` outside the annulus and for misses),
        ``valid`` (H, W) bool.
    """
    h, w = geometry.shape
    if scene is not None and hits.triangle is not None:
        # one class per triangle (the trailing row: misses), looked up per ray
        per_triangle = np.ones(scene.num_triangles + 1, bool)
        per_triangle[-1] = False
        layout_table = layout_from_normals(
            np.concatenate([scene.tri_normal, np.zeros((1, 3), np.float32)]), yaw, per_triangle
        )
        layout_row = hits.triangle
    else:
        layout_table = layout_from_normals(hits.normal, yaw, hits.hit)
        layout_row = np.arange(len(hits.t))
    rng_img = np.zeros(h * w, np.float32)
    semantic = np.full(h * w, IGNORE, np.uint8)
    layout = np.full(h * w, IGNORE, np.uint8)
    instance = np.full(h * w, NO_INSTANCE, np.int32)
    _scatter_ground_truth(
        geometry.pixel_index, np.asarray(hits.t, np.float32), hits.hit, hits.semantic,
        hits.object_id, layout_table, layout_row, rng_img, semantic, layout, instance,
    )
    return {
        "range": rng_img.reshape(h, w),
        "semantic": semantic.reshape(h, w),
        "layout": layout.reshape(h, w),
        "instance": instance.reshape(h, w),
        "valid": geometry.valid.copy(),
    }


@dataclass(frozen=True, eq=False)
class _EffectMaps:
    """Per-camera constants of image formation (cached by :func:`_effect_maps`)."""

    vignette_rays: np.ndarray  # (N, 1) float32 vignetting gain of the annulus rays
    blind_bgr: np.ndarray  # (B, 3) float32 vignetted radiance of the camera's reflection (BGR)
    # (H * W,) int64: each pixel's row in the composed source table (the N annulus rays, then
    # the B blind-spot pixels, then one black row for everything else)
    source: np.ndarray
    inside: np.ndarray  # (H, W, 3) uint8, 255 inside the mirror rim, 0 beyond


@functools.lru_cache(maxsize=16)
def _effect_maps(geometry: OmniGeometry, vignetting: float) -> _EffectMaps:
    r = geometry.radius.ravel()
    gain = (1.0 - vignetting * np.clip(r / geometry.r_max, 0.0, 1.0) ** 2).astype(np.float32)
    # The blind spot mirrors the camera itself: a black lens, a metallic lens ring and the dark
    # camera body, out to the blind spot's edge (linear radiance, before exposure).
    rel = r / max(geometry.r_min, 1e-6)
    body = np.select([rel < 0.35, rel < 0.5, rel < 1.0], [0.004, 0.07, 0.025], default=0.0).astype(
        np.float32
    )
    blind = np.flatnonzero((body > 0) & ~geometry.valid.ravel())
    tint = np.array([1.08, 1.0, 1.0], np.float32)  # BGR: slightly bluish
    inside = (r <= geometry.r_max + 0.5).reshape(geometry.shape)
    n = len(geometry.pixel_index)
    source = np.full(r.size, n + len(blind), np.int64)
    source[geometry.pixel_index] = np.arange(n)
    source[blind] = n + np.arange(len(blind))
    return _EffectMaps(
        vignette_rays=np.ascontiguousarray(gain[geometry.pixel_index][:, None]),
        blind_bgr=np.ascontiguousarray((body * gain)[blind][:, None] * tint[None, :]),
        source=source,
        inside=np.repeat(inside[:, :, None], 3, axis=2).astype(np.uint8) * 255,
    )


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _compose(radiance, vignette, blind_bgr, bgr_gain, source, out):
    """The optical image ``out`` ``(H * W, 3)`` float32 BGR: pixel ``i`` reads row
    ``source[i]`` of the annulus rays' ``radiance`` ``(N, 3)`` RGB (times the vignetting
    ``(N,)`` and the channel gains ``bgr_gain`` ``(3,)``), then of the blind spot's
    ``blind_bgr`` ``(B, 3)`` (times the gains), then black."""
    n, blind = radiance.shape[0], blind_bgr.shape[0]
    g0, g1, g2 = bgr_gain[0], bgr_gain[1], bgr_gain[2]
    for i in range(source.shape[0]):
        s = source[i]
        if s < n:
            v = vignette[s]
            out[i, 0] = radiance[s, 2] * (v * g0)
            out[i, 1] = radiance[s, 1] * (v * g1)
            out[i, 2] = radiance[s, 0] * (v * g2)
        elif s < n + blind:
            out[i, 0] = blind_bgr[s - n, 0] * g0
            out[i, 1] = blind_bgr[s - n, 1] * g1
            out[i, 2] = blind_bgr[s - n, 2] * g2
        else:
            out[i, 0] = out[i, 1] = out[i, 2] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sensor_noise(img, noise_bytes, shot, read2, black):
    """Sensor noise of the linear image ``img`` (flat float32, in place), then clipped to
    ``[black, 1]``.

    The noise is independent per value: a uniform draw per random byte of ``noise_bytes``
    (none: no noise; 256 levels, as good as a Gaussian once quantised to 8 bits) with the
    std of shot (variance ``shot`` per unit intensity) plus read noise (variance
    ``read2``) of the value clipped at 0. (A loop without branches: it compiles to SIMD.)"""
    # a byte b is uniform on 0..255: (b - 127.5) / 256 has the variance of U(-1/2, 1/2)
    # to 2e-5; scaled by 2 sqrt(3) it has unit variance
    k = np.float32(2.0 * math.sqrt(3.0) / 256.0)
    offset = np.float32(-127.5 * 2.0 * math.sqrt(3.0) / 256.0)
    if noise_bytes.shape[0] > 0:
        for i in range(img.shape[0]):
            x = max(img[i], np.float32(0.0))
            x += (np.float32(noise_bytes[i]) * k + offset) * np.sqrt(x * shot + read2)
            img[i] = min(max(x, black), np.float32(1.0))
    else:
        for i in range(img.shape[0]):
            img[i] = min(max(img[i], black), np.float32(1.0))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _quantise(bits, table, thresholds, first, inside, out):
    """8-bit codes ``out`` (flat uint8) of values in ``[black, 1]`` given as their float32
    ``bits`` (flat uint32; positive floats order like their bits), 0 where ``inside`` is 0:
    :func:`_gamma_table`'s code for the value's bucket, raised past every threshold the
    value reaches."""
    for i in range(bits.shape[0]):
        if inside[i] == 0:
            out[i] = 0
            continue
        b = bits[i]
        code = table[(b >> _GAMMA_SHIFT) - first]
        while b >= thresholds[code]:
            code += 1
        out[i] = code


_GAMMA_SHIFT = 15  # float32 bits dropped per bucket of the gamma table (8 mantissa bits kept)


@functools.lru_cache(maxsize=8)
def _gamma_table(gamma: float) -> tuple[np.ndarray, np.ndarray, int, np.float32]:
    """The display gamma's 8-bit encoding ``round(255 x^(1 / gamma))`` of linear values
    ``x`` in ``[black, 1]`` as float32 bit patterns, ``black`` what encodes to 0.25 (the
    same 8-bit black as 0):

    ``thresholds`` ``(256,)`` uint32, the bits of the smallest float32 at or above
    ``((k + 0.5) / 255)^gamma``, the value where code ``k`` turns to ``k + 1`` (the last,
    never reached); ``table`` the code of the first value of each bucket of
    ``2^_GAMMA_SHIFT`` bit patterns, from bucket ``first`` (``black``'s) to 1's."""
    black = np.float32((0.25 / 255.0) ** gamma)
    edges = ((np.arange(255) + 0.5) / 255.0) ** gamma
    t = edges.astype(np.float32)
    t = np.where(t.astype(np.float64) < edges, np.nextafter(t, np.float32(np.inf)), t)
    thresholds = np.append(t.view(np.uint32), np.uint32(0xFFFFFFFF))
    first = int(black.view(np.uint32)) >> _GAMMA_SHIFT
    last = int(np.float32(1.0).view(np.uint32)) >> _GAMMA_SHIFT
    low = np.arange(first, last + 1, dtype=np.uint32) << _GAMMA_SHIFT
    table = np.searchsorted(thresholds, low, side="right").astype(np.uint8)
    return table, thresholds, first, black


def apply_camera_effects(
    radiance: np.ndarray,
    geometry: OmniGeometry,
    effects: CameraEffects,
    rng: np.random.Generator,
) -> np.ndarray:
    """Linear radiance of the annulus rays -> the camera's 8-bit RGB image.

    Steps: exposure (auto + jitter) and white balance -> compose the optical image (vignetted
    radiance in the annulus, the camera's reflection in the blind spot) -> optical blur ->
    sensor noise (shot + read) -> gamma and 8-bit quantisation ->
    black beyond the mirror rim -> JPEG.

    Args:
        radiance: ``(N, 3)`` float linear RGB of the rays in ``geometry.pixel_index`` order.
        geometry: the camera's cached geometry.
        effects: the camera effects.
        rng: random generator (exposure, white balance and noise draws).

    Returns:
        ``(H, W, 3)`` uint8 RGB.
    """
    n = len(geometry.pixel_index)
    if radiance.shape != (n, 3):
        raise ValueError(
            f"radiance must have shape ({n}, 3) (one row per annulus ray), got {radiance.shape}"
        )
    h, w = geometry.shape
    maps = _effect_maps(geometry, effects.vignetting)
    # Step 1: exposure (auto + jitter) and white balance, as one gain per channel.
    gain = effects.exposure
    if effects.auto_exposure:
        rows = radiance.T if radiance.T.flags.c_contiguous else radiance  # (a planar shader's)
        if not len(radiance):
            mean = 0.0
        elif rows.flags.c_contiguous and rows.dtype == np.float32:
            mean = cv2.sumElems(rows.reshape(len(rows), -1))[0] / rows.size  # (SIMD, float64 sums)
        else:
            mean = float(rows.mean())
        auto = effects.auto_exposure_target / max(mean, 1e-6)
        gain *= min(max(auto, effects.exposure_range[0]), effects.exposure_range[1])
    draws = rng.standard_normal(4)
    gain *= math.exp(effects.exposure_jitter * draws[0])
    channel_gain = (gain * np.exp(effects.white_balance_jitter * draws[1:])).astype(np.float32)
    # The image is formed in OpenCV's BGR channel order (JPEG encodes BGR) and turned to RGB last.
    bgr_gain = channel_gain[::-1]
    # Step 2: compose the vignetted optical image (vignetted radiance in the annulus, the
    # camera's reflection in the blind spot, black elsewhere), in BGR.
    img = np.empty((h, w, 3), np.float32)
    _compose(
        np.asarray(radiance, np.float32),
        maps.vignette_rays[:, 0],
        maps.blind_bgr if effects.blind_spot else np.zeros_like(maps.blind_bgr),
        bgr_gain,
        maps.source,
        img.reshape(-1, 3),
    )
    # Step 3: optical blur.
    if effects.blur_sigma_px > 0:
        # a (2k + 1)-tap kernel, k = round(2 sigma), at least 1 (3 taps at the default
        # 0.6 px: the taps beyond would weigh 0.5 %)
        taps = 2 * max(1, round(2.0 * effects.blur_sigma_px)) + 1
        cv2.GaussianBlur(
            img, (taps, taps), effects.blur_sigma_px, dst=img, borderType=cv2.BORDER_REPLICATE
        )
    # Step 4: sensor noise (shot + read), clipped to [black, 1] (black: what encodes to 0.25,
    # the same 8-bit black as 0).
    table, thresholds, first, black = _gamma_table(float(effects.gamma))
    noisy = effects.shot_noise > 0 or effects.read_noise > 0
    flat = img.reshape(-1)
    _sensor_noise(
        flat,
        random_bytes(rng, img.size) if noisy else np.zeros(0, np.uint8),
        np.float32(effects.shot_noise),
        np.float32(effects.read_noise**2),
        black,
    )
    # Step 5: gamma and 8-bit quantisation (rounded); black beyond the rim.
    bgr = np.empty((h, w, 3), np.uint8)
    _quantise(flat.view(np.uint32), table, thresholds, first, maps.inside.reshape(-1), bgr.reshape(-1))
    # Step 6: JPEG compression.
    if effects.jpeg_quality > 0:
        ok, buf = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, int(effects.jpeg_quality)])
        if not ok:
            raise RuntimeError("cv2.imencode failed to JPEG-encode the omni image")
        if hasattr(cv2, "IMREAD_COLOR_RGB"):  # OpenCV >= 4.11 decodes straight to RGB
            return cv2.imdecode(buf, cv2.IMREAD_COLOR_RGB)
        bgr = cv2.imdecode(buf, cv2.IMREAD_COLOR)
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


@dataclass
class OmniRender:
    """One rendered omni frame and its ground truth (all ``(H, W)`` like the image).

    Attributes:
        rgb: ``(H, W, 3)`` uint8.
        range: float32 metres along each pixel's ray; 0 where invalid or no surface.
        semantic: uint8 :data:`omnideep.classes.SEMANTIC` ids; ``IGNORE`` outside the annulus.
        layout: uint8 :data:`omnideep.classes.LAYOUT` ids; ``IGNORE`` where there is no surface.
        instance: int32 object ids (0 = structure); :data:`NO_INSTANCE` where there is none.
        valid: bool, the annulus.
    """

    rgb: np.ndarray
    range: np.ndarray
    semantic: np.ndarray
    layout: np.ndarray
    instance: np.ndarray
    valid: np.ndarray


def _tick(timings: dict[str, float] | None, key: str, t0: float) -> float:
    t1 = time.process_time()
    if timings is not None:
        timings[key] = timings.get(key, 0.0) + (t1 - t0) * 1e3
    return t1


def render_omni(
    scene: Scene,
    shader: Shader,
    pose: np.ndarray,
    geometry: OmniGeometry,
    effects: CameraEffects,
    rng: np.random.Generator,
    *,
    timings: dict[str, float] | None = None,
) -> OmniRender:
    """Render the omni camera of a robot at ``pose``.

    Args:
        scene: the world to cast into.
        shader: linear radiance of hits (e.g. ``functools.partial(appearance.shade, building)``).
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        geometry: the camera's cached geometry (:func:`omni_geometry`).
        effects: image-formation effects.
        rng: random generator; the shader and the effects draw from two streams spawned from it.
        timings: if given, the CPU milliseconds (``time.process_time``) of each stage are
            added to it (``omni_cast``, ``omni_ground_truth``, ``omni_shade``, ``omni_effects``).

    Returns:
        :class:`OmniRender`.
    """
    pose = _pose(pose)
    shade_rng, effects_rng = rng.spawn(2)
    t = time.process_time()
    hits, origins, directions = cast_omni(scene, pose, geometry)
    t = _tick(timings, "omni_cast", t)
    gt = omni_ground_truth(hits, float(pose[2]), geometry, scene=scene)
    t = _tick(timings, "omni_ground_truth", t)
    radiance = np.asarray(shader(hits, origins, directions, shade_rng), dtype=np.float32)
    t = _tick(timings, "omni_shade", t)
    rgb = apply_camera_effects(radiance, geometry, effects, effects_rng)
    _tick(timings, "omni_effects", t)
    return OmniRender(rgb=rgb, **gt)
