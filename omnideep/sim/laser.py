"""The 2D laser range finder (SICK LMS-200): 181 horizontal beams over 180 deg.

Beam ``i`` looks at azimuth ``-pi/2 + i * pi/180`` in the robot frame (right to left,
docs/CONVENTIONS.md) from the scanner centre on the robot's ``x`` axis, ``height`` above the
floor. Rendering is: cast the beams; range = hit distance; Gaussian noise (the LMS-200's
~1 cm statistical error); a small fraction of random max-range readings (lost returns);
``max_range`` where nothing lies within range.
"""

from __future__ import annotations

import functools
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import config_from_dict
from omnideep.sim.omnicam import world_rays
from omnideep.sim.scene import Scene

__all__ = ["LaserConfig", "laser_azimuths", "render_laser"]


@dataclass(frozen=True)
class LaserConfig:
    """A SICK LMS-200 on the robot.

    Attributes:
        num_beams: beams over the field of view (181 at 1 deg).
        fov_deg: angular field of view, degrees, centred on the robot's forward axis.
        mount_x: scanner centre on the robot's ``x`` axis, metres forward of the base.
        height: scanner height above the floor, metres.
        max_range: the reading where nothing is hit within range, metres.
        min_range: closer hits read as ``min_range``, metres.
        noise_std: range noise std, metres.
        dropout_rate: fraction of beams whose return is lost (read ``max_range``).
    """

    num_beams: int = 181
    fov_deg: float = 180.0
    mount_x: float = 0.16
    height: float = 0.3
    max_range: float = 8.0
    min_range: float = 0.0
    noise_std: float = 0.01
    dropout_rate: float = 0.002

    def __post_init__(self) -> None:
        if self.num_beams < 2 or not 0 < self.fov_deg <= 360:
            raise ValueError(f"LaserConfig: need num_beams >= 2 and 0 < fov_deg <= 360, got {self}")
        if not 0 <= self.min_range < self.max_range or self.height <= 0:
            raise ValueError(
                f"LaserConfig: need 0 <= min_range < max_range and height > 0, got {self}"
            )
        if self.noise_std < 0 or not 0 <= self.dropout_rate <= 1:
            raise ValueError(
                f"LaserConfig: need noise_std >= 0 and 0 <= dropout_rate <= 1, got {self}"
            )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "laser") -> LaserConfig:
        return config_from_dict(cls, data, source=source)


def laser_azimuths(config: LaserConfig) -> np.ndarray:
    """``(num_beams,)`` beam azimuths in radians in the robot frame, right to left."""
    half = np.deg2rad(config.fov_deg) / 2.0
    return np.linspace(-half, half, config.num_beams)


@functools.lru_cache(maxsize=8)
def _beams(config: LaserConfig) -> tuple[np.ndarray, np.ndarray]:
    az = laser_azimuths(config)
    rays = np.stack([np.cos(az), np.sin(az), np.zeros_like(az)], axis=1).astype(np.float32)
    return rays, np.array([config.mount_x, 0.0, config.height])


def render_laser(
    scene: Scene, pose: np.ndarray, config: LaserConfig, rng: np.random.Generator
) -> np.ndarray:
    """One laser scan from a robot at ``pose``.

    Args:
        scene: the world.
        pose: ``(3,)`` robot pose ``(x, y, yaw)``, world frame.
        config: the scanner.
        rng: random generator (noise and lost returns).

    Returns:
        ``(num_beams,)`` float32 ranges in metres from the scanner centre.
    """
    rays, origin = _beams(config)
    hits = scene.cast_rays(world_rays(pose, rays, origin))
    noisy = hits.t + config.noise_std * rng.standard_normal(len(rays))
    lost = rng.random(len(rays)) < config.dropout_rate
    ranges = np.where(hits.hit & (hits.t <= config.max_range) & ~lost, noisy, config.max_range)
    return np.clip(ranges, config.min_range, config.max_range).astype(np.float32)
