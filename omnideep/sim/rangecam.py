"""The frontal range camera (PMD time-of-flight or Kinect), tilted towards the floor.

A pinhole depth camera with known extrinsics on the robot (docs/CONVENTIONS.md: OpenCV axes,
``z`` forward along the optical axis, ``x`` right, ``y`` down). Rendering is:

1. **rays** (cached per config): one unit ray per pixel centre through the pinhole, rotated
   by the mount's downward tilt into the robot frame;
2. **cast** from the optical centre into the world (rays that a :class:`omnideep.sim.scene.FloorFan`
   finds clear to the floor take the floor's analytic hit without a cast: the same depths);
3. **depth**: the ``z`` depth along the optical axis, ``t * ray_z``;
4. **noise**: Gaussian (:func:`standard_normal_table`) with a std growing with depth,
   ``sigma(z) = noise_a + noise_b z + noise_c z^2``;
5. **dropouts** (0 = no return): a random fraction ``dropout_rate`` of pixels, surfaces whose
   returned signal ``reflectivity * cos(incidence) / (z / 1 m)^2`` is below
   ``min_signal`` (dark or oblique surfaces far away), incidence beyond
   ``max_incidence_deg``, and anything outside ``[min_range, max_range]``.

Presets: :meth:`RangeCameraConfig.pmd` (PMD 204x204 over 40x40 deg, chapters 2-3 of the
thesis) and :meth:`RangeCameraConfig.kinect` (320x240 over 57x43 deg, later chapters).
"""

from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numba
import numpy as np
from scipy import special

from omnideep.config import check_fields, config_from_dict
from omnideep.sim.omnicam import random_bytes, tile_order, world_rays
from omnideep.sim.scene import FloorFan, Hits, Scene

__all__ = [
    "RangeCameraConfig",
    "RangeCameraGeometry",
    "range_camera_geometry",
    "range_camera_rotation",
    "render_range_camera",
    "Reflectivity",
    "MaterialReflectivity",
    "material_reflectivity",
    "standard_normal_table",
]

#: ``reflectivity(hits) -> (N,)`` float in [0, 1] of the surfaces at the infrared wavelength.
Reflectivity = Callable[[Hits], np.ndarray]


@dataclass(frozen=True)
class RangeCameraConfig:
    """A range camera and its mount on the robot.

    Attributes:
        width, height: depth image size, pixels.
        hfov_deg, vfov_deg: horizontal and vertical field of view, degrees.
        position: ``(x, y, z)`` of the optical centre in the robot frame, metres.
        tilt_deg: downward pitch of the optical axis below the horizontal, degrees.
        min_range, max_range: depths outside this interval give no return, metres.
        noise_a, noise_b, noise_c: depth noise std ``a + b z + c z^2`` (metres, dimensionless,
            per metre); must be >= 0 over the working range.
        dropout_rate: fraction of pixels without a return regardless of the surface.
        min_signal: smallest ``reflectivity cos(incidence) / z^2`` that still returns.
        max_incidence_deg: surfaces seen more obliquely than this give no return, degrees.
        default_reflectivity: surface reflectivity where no reflectivity function is given.
    """

    width: int = 204
    height: int = 204
    hfov_deg: float = 40.0
    vfov_deg: float = 40.0
    position: tuple[float, float, float] = (0.12, 0.0, 0.95)
    tilt_deg: float = 32.0
    min_range: float = 0.3
    max_range: float = 7.0
    noise_a: float = 0.005
    noise_b: float = 0.005
    noise_c: float = 0.001
    dropout_rate: float = 0.01
    min_signal: float = 0.004
    max_incidence_deg: float = 80.0
    default_reflectivity: float = 0.5

    def __post_init__(self) -> None:
        checks = {
            "width/height": self.width > 0 and self.height > 0,
            "hfov_deg/vfov_deg": 0 < self.hfov_deg < 180 and 0 < self.vfov_deg < 180,
            "min_range/max_range": 0 <= self.min_range < self.max_range,
            "noise_a/noise_b/noise_c": self.noise_a >= 0
            and self.noise_c >= 0
            and all(
                self.noise_a + self.noise_b * z + self.noise_c * z * z >= 0
                for z in np.linspace(self.min_range, self.max_range, 16)
            ),
            "dropout_rate": 0 <= self.dropout_rate <= 1,
            "min_signal": self.min_signal >= 0,
            "max_incidence_deg": 0 < self.max_incidence_deg <= 90,
            "default_reflectivity": 0 <= self.default_reflectivity <= 1,
        }
        check_fields(self, checks)

    @classmethod
    def pmd(cls, **overrides: Any) -> RangeCameraConfig:
        """The PMD time-of-flight camera: 204x204 pixels over 40x40 deg, ~2 cm depth noise at 2 m."""
        return dataclasses.replace(cls(), **overrides)

    @classmethod
    def kinect(cls, **overrides: Any) -> RangeCameraConfig:
        """The Kinect: 320x240 over 57x43 deg, 0.5-4.5 m, noise ``1.2 mm + 1.9 mm (z - 0.4)^2``
        (Khoshelham & Elberink 2012), structured light failing on dark or oblique surfaces."""
        kinect = cls(
            width=320,
            height=240,
            hfov_deg=57.0,
            vfov_deg=43.0,
            min_range=0.5,
            max_range=4.5,
            noise_a=0.0012 + 0.0019 * 0.16,
            noise_b=-0.0019 * 0.8,
            noise_c=0.0019,
            dropout_rate=0.02,
            min_signal=0.02,
            max_incidence_deg=75.0,
        )
        return dataclasses.replace(kinect, **overrides)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "rangecam") -> RangeCameraConfig:
        """Build from a mapping; an optional ``preset`` (``"pmd"`` or ``"kinect"``) gives the
        defaults the other keys override."""
        data = dict(data)
        preset = data.pop("preset", "pmd")
        presets = {"pmd": cls.pmd, "kinect": cls.kinect}
        if preset not in presets:
            raise ValueError(f"{source}.preset must be one of {sorted(presets)}, got {preset!r}")
        return config_from_dict(cls, data, source=source, base=presets[preset]())

    @property
    def robot_from_camera(self) -> np.ndarray:
        """``(4, 4)`` extrinsics: camera-frame points (OpenCV axes, metres) to the robot frame."""
        t = np.eye(4)
        t[:3, :3] = range_camera_rotation(self.tilt_deg)
        t[:3, 3] = self.position
        return t

    @property
    def camera_matrix(self) -> np.ndarray:
        """``(3, 3)`` pinhole intrinsics ``K`` (pixel centres at integer coordinates)."""
        fx, fy, cx, cy = self.intrinsics
        return np.array([[fx, 0.0, cx], [0.0, fy, cy], [0.0, 0.0, 1.0]])

    @property
    def intrinsics(self) -> tuple[float, float, float, float]:
        """``(fx, fy, cx, cy)`` in pixels of the pinhole (pixel centres at integer coordinates)."""
        fx = (self.width / 2.0) / math.tan(math.radians(self.hfov_deg) / 2.0)
        fy = (self.height / 2.0) / math.tan(math.radians(self.vfov_deg) / 2.0)
        return fx, fy, (self.width - 1) / 2.0, (self.height - 1) / 2.0


class MaterialReflectivity:
    """Reflectivity looked up per material id (what :func:`material_reflectivity` returns).

    Args:
        albedo: ``(M, 3)`` linear RGB (or ``(M,)``) albedo of each material id; the mean over
            the channels stands in for the infrared reflectivity.
    """

    def __init__(self, albedo: np.ndarray) -> None:
        table = np.asarray(albedo, np.float32)
        if table.ndim not in (1, 2) or (table.ndim == 2 and table.shape[1] != 3):
            raise ValueError(f"material albedo must be (M, 3) or (M,), got {table.shape}")
        table = table.mean(axis=1) if table.ndim == 2 else table
        # read at material + 1: a miss (-1) and unknown ids (clipped to the last row) read 0
        self._table = np.concatenate([[0.0], table, [0.0]]).astype(np.float32)
        self._per_triangle: tuple[Scene, np.ndarray] | None = None  # the last scene's table

    def of_materials(self, material: np.ndarray) -> np.ndarray:
        """``(N,)`` float32 reflectivity of material ids ``(N,)``; 0 for -1 and unknown ids."""
        return np.take(self._table, np.asarray(material, np.int64) + 1, mode="clip")

    def of_triangles(self, scene: Scene, triangle: np.ndarray) -> np.ndarray:
        """``(N,)`` float32 reflectivity of the triangles ``(N,)`` of ``scene`` (as
        :meth:`Scene.intersect` returns them; 0 for a miss): :meth:`of_materials` of their
        materials, through a per-triangle table kept for the last scene."""
        return np.take(self.triangle_table(scene), triangle)

    def triangle_table(self, scene: Scene) -> np.ndarray:
        """``(T + 1,)`` float32 reflectivity of each triangle of ``scene`` (0 for the miss
        row), kept for the last scene."""
        if self._per_triangle is None or self._per_triangle[0] is not scene:
            table = self.of_materials(scene.triangle_materials(np.arange(scene.num_triangles + 1)))
            self._per_triangle = (scene, table)
        return self._per_triangle[1]

    def __call__(self, hits: Hits) -> np.ndarray:
        return self.of_materials(hits.material)


def material_reflectivity(albedo: np.ndarray) -> MaterialReflectivity:
    """A reflectivity function from a per-material albedo table.

    Args:
        albedo: ``(M, 3)`` linear RGB (or ``(M,)``) albedo of each material id; the mean over
            the channels stands in for the infrared reflectivity.

    Returns:
        ``reflectivity(hits) -> (N,)`` float32; 0 for misses and unknown material ids.
    """
    return MaterialReflectivity(albedo)


#: Standard normal quantiles at the midpoints of 2^16 equally likely bins (|z| <= 4.32).
_NORMAL_QUANTILES = special.ndtri((np.arange(1 << 16) + 0.5) / (1 << 16)).astype(np.float32)


def standard_normal_table(rng: np.random.Generator, n: int) -> np.ndarray:
    """``(n,)`` float32 standard normal draws by inverse-transform sampling of a table.

    Each draw picks one of 2^16 equally likely quantiles with 16 random bits: a Gaussian to
    well below a millimetre of depth noise (std 1 - 1e-5, tails cut at 4.3 sigma, which a
    Gaussian passes once in 60 000 draws) at a fifth of the cost of ``rng.standard_normal``.
    """
    return np.take(_NORMAL_QUANTILES, random_bytes(rng, 2 * n).view(np.uint16))


def range_camera_rotation(tilt_deg: float) -> np.ndarray:
    """``R_robot_from_camera`` (3, 3) for a camera looking forward, pitched ``tilt_deg`` down.

    Columns are the camera's ``x`` (right = robot ``-y``), ``y`` (down, tilted) and ``z``
    (the optical axis, forward and down) in robot coordinates.
    """
    t = math.radians(tilt_deg)
    c, s = math.cos(t), math.sin(t)
    return np.array([[0.0, -s, c], [-1.0, 0.0, 0.0], [0.0, -c, -s]])


@dataclass(frozen=True, eq=False)
class RangeCameraGeometry:
    """Cached rays of a range camera.

    Attributes:
        rays_robot: ``(H*W, 3)`` float32 unit rays in the robot frame, in
            :func:`omnideep.sim.omnicam.tile_order`.
        ray_z: ``(H*W,)`` float32 component of each unit ray along the optical axis.
        pixel_index: ``(H*W,)`` int64 row-major pixel index of each ray.
        origin_robot: ``(3,)`` optical centre in the robot frame, metres.
    """

    rays_robot: np.ndarray
    ray_z: np.ndarray
    pixel_index: np.ndarray
    origin_robot: np.ndarray

    @functools.cached_property
    def planar_rays(self) -> np.ndarray:
        """``(3, H*W)`` float32 :attr:`rays_robot` as contiguous component rows."""
        return np.ascontiguousarray(self.rays_robot.T)


@functools.lru_cache(maxsize=8)
def range_camera_geometry(config: RangeCameraConfig) -> RangeCameraGeometry:
    """Rays of every pixel of the range camera (cached per config)."""
    fx, fy, cx, cy = config.intrinsics
    v, u = np.mgrid[0 : config.height, 0 : config.width].astype(np.float64)
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1).reshape(-1, 3)
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    order = tile_order(v.ravel().astype(np.int64), u.ravel().astype(np.int64))
    rays = rays[order]
    rays_robot = np.ascontiguousarray(rays @ range_camera_rotation(config.tilt_deg).T, np.float32)
    rays_robot.setflags(write=False)  # cached and shared: read-only
    return RangeCameraGeometry(
        rays_robot=rays_robot,
        ray_z=rays[:, 2].astype(np.float32),
        pixel_index=order.astype(np.int64),
        origin_robot=np.asarray(config.position, dtype=np.float64),
    )


@functools.lru_cache(maxsize=8)
def _floor_fan(config: RangeCameraConfig) -> FloorFan | None:
    """The clear-to-the-floor test of the camera's rays (``None`` for a camera at or below
    the floor)."""
    if config.position[2] <= 0:
        return None
    geometry = range_camera_geometry(config)
    return FloorFan(geometry.rays_robot, config.position[2])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _depth_image(
    t, triangle, ray_z, rays, normals, cos_yaw, sin_yaw, rho, rho_per_ray, bits, quantiles,
    noise, ranges, min_cos, min_signal, keep_bits, pixel_index, out,
):
    """Steps 3-5 of :func:`render_range_camera` per ray (float32 throughout), scattered into
    the row-major image ``out`` ``(H*W,)``: z depth, noise, dropouts.

    ``t``, ``triangle`` ``(N,)``: the cast; ``ray_z`` ``(N,)``; ``rays`` ``(3, N)`` planar
    robot-frame rays; ``normals`` ``(3, T + 1)`` planar world normals (0 for the miss row),
    turned into the robot frame by ``cos_yaw, sin_yaw``; ``rho``: ``(T + 1,)`` per triangle or
    ``(N,)`` per ray (``rho_per_ray``); ``bits`` ``(2N,)`` uint16: normal quantile indices,
    then dropout draws; ``noise`` ``(3,)`` ``(a, b, c)``; ``ranges`` ``(2,)`` min and max."""
    n_tri = normals.shape[1] - 1
    zero = np.float32(0.0)
    tiny = np.float32(1e-3)
    for i in range(t.shape[0]):
        tri = triangle[i]
        value = zero
        if tri < n_tri:
            depth = t[i] * ray_z[i]
            sigma = noise[2] * depth
            sigma += noise[1]
            sigma *= depth
            sigma += noise[0]
            noisy = quantiles[bits[i]] * sigma + depth
            # the normal in the robot frame against the robot-frame ray (either side)
            n0, n1 = normals[0, tri], normals[1, tri]
            cos_inc = abs(
                (n0 * cos_yaw + sin_yaw * n1) * rays[0, i]
                + (n1 * cos_yaw - sin_yaw * n0) * rays[1, i]
                + normals[2, tri] * rays[2, i]
            )
            near = max(depth, tiny)
            near *= near
            signal = (rho[i] if rho_per_ray else rho[tri]) * cos_inc
            signal /= near
            if (
                depth >= ranges[0]
                and depth <= ranges[1]
                and cos_inc >= min_cos
                and signal >= min_signal
                and bits[t.shape[0] + i] >= keep_bits
            ):
                value = max(noisy, tiny)
        out[pixel_index[i]] = value


def render_range_camera(
    scene: Scene,
    pose: np.ndarray,
    config: RangeCameraConfig,
    rng: np.random.Generator,
    *,
    reflectivity: Reflectivity | None = None,
) -> np.ndarray:
    """Depth image of the range camera on a robot at ``pose``.

    Args:
        scene: the world.
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        config: the camera and its mount.
        rng: random generator (noise and random dropouts).
        reflectivity: infrared reflectivity of the hit surfaces; ``config.default_reflectivity``
            everywhere if ``None``.

    Returns:
        ``(height, width)`` float32 z depth in metres, 0 where there is no return.
    """
    geometry = range_camera_geometry(config)
    # Step 1-2: rays into the world and cast (t and the hit triangle: the camera reads no more).
    rays = world_rays(pose, geometry.rays_robot, geometry.origin_robot)
    fan = _floor_fan(config) if scene.floor_shortcut else None
    clear = None if fan is None else fan.clear(scene, rays[0, :2], float(pose[2]))
    t, triangle = scene.intersect(rays, clear=clear)
    # Steps 3-5 in one pass per ray: z depth along the optical axis, noise growing with depth
    # (2 x 16 random bits per ray: a normal quantile, standard_normal_table's, and the random
    # dropout on a 1 / 65536 grid), dropouts (the normals turned into the robot frame meet
    # the robot-frame rays; either side: only |cos| matters).
    bits = random_bytes(rng, 4 * len(t)).view(np.uint16)
    if reflectivity is None:
        rho, per_ray = np.full(scene.num_triangles + 1, config.default_reflectivity, np.float32), False
    elif isinstance(reflectivity, MaterialReflectivity):
        rho, per_ray = reflectivity.triangle_table(scene), False
    else:
        rho = np.asarray(reflectivity(scene.hits(rays, t, triangle)), np.float32).reshape(-1)
        per_ray = True
        if rho.shape != t.shape:
            raise ValueError(f"reflectivity must return ({len(t)},) values, got {rho.shape}")
    out = np.empty(config.height * config.width, np.float32)
    _depth_image(
        t,
        triangle,
        geometry.ray_z,
        geometry.planar_rays,
        scene.triangle_normals(np.arange(scene.num_triangles + 1)),
        np.float32(math.cos(float(pose[2]))),
        np.float32(math.sin(float(pose[2]))),
        rho,
        per_ray,
        bits,
        _NORMAL_QUANTILES,
        np.array([config.noise_a, config.noise_b, config.noise_c], np.float32),
        np.array([config.min_range, config.max_range], np.float32),
        np.float32(math.cos(math.radians(config.max_incidence_deg))),
        np.float32(config.min_signal),
        min(round(config.dropout_rate * 65536.0), 65536),
        geometry.pixel_index,
        out,
    )
    return out.reshape(config.height, config.width)
