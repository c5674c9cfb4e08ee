"""The Pioneer 3DX ring of 16 ultrasonic (Polaroid) sonars.

Ring order (as the Pioneer firmware numbers them, ARIA's ``p3dx`` parameters): sonars 0-7 are
the front array from the left side clockwise to the right side, at azimuths
``90, 50, 30, 10, -10, -30, -50, -90`` deg; sonars 8-15 the rear array from the right side
clockwise to the left side, at ``-90, -130, -150, -170, 170, 150, 130, 90`` deg (the front
angles mirrored to the back). Positions are the transducers' on the body (metres, robot frame).

Each sonar has a wide beam: a cone of ``beam_half_angle_deg`` around its axis, sampled with a
few rays. A ray returns an echo only where it meets the surface within
``specular_angle_deg`` of the surface normal (smooth indoor walls reflect ultrasound like a
mirror, so at grazing incidence the echo leaves and the sonar reads nothing); the reading
is the nearest echoing ray's distance, with noise, clamped to ``[min_range, max_range]``;
``max_range`` when no ray echoes.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import config_from_dict
from omnideep.sim.omnicam import world_rays
from omnideep.sim.scene import Scene

__all__ = ["SONAR_RING", "SonarConfig", "sonar_rays", "render_sonar"]

#: ``(16, 3)`` rows ``(x, y, azimuth_deg)`` of the Pioneer 3DX sonars in the robot frame
#: (metres, degrees), in ring order.
SONAR_RING = np.array(
    [
        [0.069, 0.136, 90.0],
        [0.114, 0.119, 50.0],
        [0.148, 0.078, 30.0],
        [0.166, 0.027, 10.0],
        [0.166, -0.027, -10.0],
        [0.148, -0.078, -30.0],
        [0.114, -0.119, -50.0],
        [0.069, -0.136, -90.0],
        [-0.157, -0.136, -90.0],
        [-0.203, -0.119, -130.0],
        [-0.237, -0.078, -150.0],
        [-0.255, -0.027, -170.0],
        [-0.255, 0.027, 170.0],
        [-0.237, 0.078, 150.0],
        [-0.203, 0.119, 130.0],
        [-0.157, 0.136, 90.0],
    ]
)


@dataclass(frozen=True)
class SonarConfig:
    """The sonar ring.

    Attributes:
        height: transducer height above the floor, metres.
        min_range, max_range: reading limits, metres (no echo reads ``max_range``).
        beam_half_angle_deg: half-angle of the beam cone, degrees.
        rings: concentric rings of rays sampling the cone (besides the axis ray).
        rays_per_ring: rays on each ring.
        specular_angle_deg: largest angle between a ray and the surface normal that still
            echoes back, degrees.
        noise_std: range noise std, metres.
        noise_relative: extra range noise std per metre of range.
        dropout_rate: fraction of readings lost (``max_range``), e.g. cross-talk.
    """

    height: float = 0.2
    min_range: float = 0.1
    max_range: float = 5.0
    beam_half_angle_deg: float = 15.0
    rings: int = 2
    rays_per_ring: int = 8
    specular_angle_deg: float = 35.0
    noise_std: float = 0.01
    noise_relative: float = 0.01
    dropout_rate: float = 0.005

    def __post_init__(self) -> None:
        if not 0 <= self.min_range < self.max_range or self.height <= 0:
            raise ValueError(
                f"SonarConfig: need 0 <= min_range < max_range and height > 0, got {self}"
            )
        if not 0 < self.beam_half_angle_deg < 90 or not 0 < self.specular_angle_deg <= 90:
            raise ValueError(
                f"SonarConfig: need 0 < beam_half_angle_deg < 90 and 0 < specular_angle_deg <= 90, got {self}"
            )
        if self.rings < 0 or self.rays_per_ring < 1:
            raise ValueError(f"SonarConfig: need rings >= 0 and rays_per_ring >= 1, got {self}")
        if self.noise_std < 0 or self.noise_relative < 0 or not 0 <= self.dropout_rate <= 1:
            raise ValueError(f"SonarConfig: invalid noise or dropout_rate: {self}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "sonar") -> SonarConfig:
        return config_from_dict(cls, data, source=source)

    @property
    def rays_per_sonar(self) -> int:
        return 1 + self.rings * self.rays_per_ring


@functools.lru_cache(maxsize=8)
def sonar_rays(config: SonarConfig) -> tuple[np.ndarray, np.ndarray]:
    """The rays of every sonar's cone in the robot frame.

    Returns:
        ``origins (16 * R, 3)`` and unit ``directions (16 * R, 3)``, sonar-major (the ``R`` rays
        of sonar 0 first), ``R = config.rays_per_sonar``.
    """
    # Step 1: the cone about the +x axis: the axis ray plus rings at evenly spaced angles.
    cone = [np.array([1.0, 0.0, 0.0])]
    for k in range(1, config.rings + 1):
        a = math.radians(config.beam_half_angle_deg) * k / config.rings
        for j in range(config.rays_per_ring):
            phi = 2 * math.pi * (j + 0.5 * (k % 2)) / config.rays_per_ring
            cone.append(
                np.array([math.cos(a), math.sin(a) * math.cos(phi), math.sin(a) * math.sin(phi)])
            )
    cone = np.stack(cone)
    # Step 2: turn the cone to each sonar's azimuth and place it at its transducer.
    az = np.deg2rad(SONAR_RING[:, 2])
    c, s = np.cos(az)[:, None], np.sin(az)[:, None]
    dirs = np.stack(
        [
            c * cone[None, :, 0] - s * cone[None, :, 1],
            s * cone[None, :, 0] + c * cone[None, :, 1],
            np.broadcast_to(cone[None, :, 2], (16, len(cone))),
        ],
        axis=-1,
    )
    origins = np.broadcast_to(
        np.concatenate([SONAR_RING[:, :2], np.full((16, 1), config.height)], axis=1)[:, None, :],
        dirs.shape,
    )
    return origins.reshape(-1, 3).astype(np.float32), dirs.reshape(-1, 3).astype(np.float32)


def render_sonar(
    scene: Scene, pose: np.ndarray, config: SonarConfig, rng: np.random.Generator
) -> np.ndarray:
    """The 16 sonar readings of a robot at ``pose``.

    Args:
        scene: the world.
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        config: the ring's beam and noise model.
        rng: random generator (noise and lost readings).

    Returns:
        ``(16,)`` float32 ranges in metres, ring order.
    """
    origins_r, dirs_r = sonar_rays(config)
    x, y, yaw = np.asarray(pose, dtype=np.float64)
    c, s = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]], dtype=np.float32)
    rays = world_rays(pose, dirs_r, np.zeros(3))
    rays[:, :3] = origins_r @ rot.T + np.array([x, y, 0.0], np.float32)
    hits = scene.cast_rays(rays)
    directions = rays[:, 3:]
    # Step 1: a ray echoes where it meets the surface close to its normal.
    cos_inc = np.abs(np.einsum("ij,ij->i", hits.normal, directions))
    echo = hits.hit & (cos_inc >= math.cos(math.radians(config.specular_angle_deg)))
    # Step 2: the sonar reads its nearest echo.
    t = np.where(echo, hits.t, np.inf).reshape(16, config.rays_per_sonar).min(axis=1)
    # Step 3: noise, lost readings, limits.
    noisy = t + (
        config.noise_std + config.noise_relative * np.where(np.isfinite(t), t, 0.0)
    ) * rng.standard_normal(16)
    lost = rng.random(16) < config.dropout_rate
    ranges = np.where(np.isfinite(t) & (t <= config.max_range) & ~lost, noisy, config.max_range)
    return np.clip(ranges, config.min_range, config.max_range).astype(np.float32)
