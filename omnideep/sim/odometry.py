"""Wheel odometry with the odometry motion model's noise (Thrun et al., *Probabilistic
Robotics*, table 5.6, ``sample_motion_model_odometry``).

A motion between two poses is decomposed into a first rotation ``rot1``, a translation
``trans`` and a second rotation ``rot2``. Each is perturbed by zero-mean Gaussian noise
whose *variance* grows with the motion (``alpha1..alpha4``, docs/CONVENTIONS.md)::

    var(rot1)  = alpha1 rot1^2 + alpha2 trans^2
    var(trans) = alpha3 trans^2 + alpha4 (rot1^2 + rot2^2)
    var(rot2)  = alpha1 rot2^2 + alpha2 trans^2

alpha1: rotation noise from rotation, alpha2: rotation from translation, alpha3:
translation from translation, alpha4: translation from rotation (all dimensionless, as
variances per squared motion). The simulator feeds the *true* motion of the robot in and
integrates the perturbed motion onto the odometry estimate, which starts at ``(0, 0, 0)`` in
the odom frame (the robot's pose at the start of a sequence).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.config import config_from_dict
from omnideep.sim.robot import wrap_angle

__all__ = ["OdometryConfig", "decompose_motion", "sample_motion_model_odometry", "Odometry"]

#: Below this translation (metres) a motion is a pure rotation and ``rot1`` is taken as 0.
_MIN_TRANSLATION = 1e-6


@dataclass(frozen=True)
class OdometryConfig:
    """Noise of the odometry motion model (variances per squared motion, dimensionless).

    Defaults are a Pioneer on a hard indoor floor: ~4% translation std, ~1 deg per metre of
    heading drift from translation, ~10% rotation std from rotation.
    """

    alpha1: float = 0.01
    alpha2: float = 0.0003
    alpha3: float = 0.0016
    alpha4: float = 0.0001

    def __post_init__(self) -> None:
        for name in ("alpha1", "alpha2", "alpha3", "alpha4"):
            if getattr(self, name) < 0:
                raise ValueError(f"OdometryConfig.{name} must be >= 0, got {getattr(self, name)}")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "odometry") -> OdometryConfig:
        return config_from_dict(cls, data, source=source)


def decompose_motion(
    prev: np.ndarray, curr: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The motion ``prev -> curr`` as ``(rot1, trans, rot2)`` (radians, metres, radians).

    Args:
        prev, curr: ``(..., 3)`` poses ``(x, y, yaw)`` in one frame.
    """
    prev = np.asarray(prev, dtype=np.float64)
    curr = np.asarray(curr, dtype=np.float64)
    if prev.shape[-1:] != (3,) or curr.shape != prev.shape:
        raise ValueError(
            f"prev and curr must both have shape (..., 3), got {prev.shape} and {curr.shape}"
        )
    dx = curr[..., 0] - prev[..., 0]
    dy = curr[..., 1] - prev[..., 1]
    trans = np.hypot(dx, dy)
    moving = trans > _MIN_TRANSLATION
    rot1 = np.where(moving, wrap_angle(np.arctan2(dy, dx) - prev[..., 2]), 0.0)
    rot2 = wrap_angle(curr[..., 2] - prev[..., 2] - rot1)
    return rot1, trans, rot2


def _magnitude(rot: np.ndarray) -> np.ndarray:
    """Size of a rotation for the noise model; a reversing robot (``rot`` near pi) turns little."""
    return np.minimum(np.abs(wrap_angle(rot)), np.abs(wrap_angle(rot - np.pi)))


def sample_motion_model_odometry(
    pose: np.ndarray,
    prev: np.ndarray,
    curr: np.ndarray,
    config: OdometryConfig,
    rng: np.random.Generator,
) -> np.ndarray:
    """Sample where ``pose`` ends up after the motion ``prev -> curr`` (table 5.6).

    Args:
        pose: ``(3,)`` or ``(N, 3)`` starting pose(s) of the estimate (e.g. the odometry
            estimate, or particles).
        prev, curr: ``(3,)`` the motion's start and end poses (e.g. the true robot poses).
        config: the noise parameters.
        rng: the random generator (one standard normal drawn per motion component and pose).

    Returns:
        Poses of ``pose``'s shape.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape[-1:] != (3,) or pose.ndim > 2:
        raise ValueError(f"pose must have shape (3,) or (N, 3), got {pose.shape}")
    # Step 1: decompose the motion.
    rot1, trans, rot2 = decompose_motion(prev, curr)
    r1, r2 = _magnitude(rot1), _magnitude(rot2)
    # Step 2: perturb each component (the model's arguments are variances).
    std_rot1 = np.sqrt(config.alpha1 * r1**2 + config.alpha2 * trans**2)
    std_trans = np.sqrt(config.alpha3 * trans**2 + config.alpha4 * (r1**2 + r2**2))
    std_rot2 = np.sqrt(config.alpha1 * r2**2 + config.alpha2 * trans**2)
    z = rng.standard_normal(pose.shape[:-1] + (3,))
    rot1_hat = rot1 - std_rot1 * z[..., 0]
    trans_hat = trans - std_trans * z[..., 1]
    rot2_hat = rot2 - std_rot2 * z[..., 2]
    # Step 3: apply the perturbed motion to the pose.
    heading = pose[..., 2] + rot1_hat
    return np.stack(
        [
            pose[..., 0] + trans_hat * np.cos(heading),
            pose[..., 1] + trans_hat * np.sin(heading),
            wrap_angle(heading + rot2_hat),
        ],
        axis=-1,
    )


class Odometry:
    """The robot's noisy odometry estimate along a sequence, in the odom frame.

    Args:
        config: noise parameters.
        start: the robot's true world pose at the start of the sequence (the odom frame's
            origin); the estimate starts at ``(0, 0, 0)``.
    """

    def __init__(self, config: OdometryConfig, start: np.ndarray) -> None:
        self.config = config
        self._true = np.asarray(start, dtype=np.float64).copy()
        if self._true.shape != (3,):
            raise ValueError(f"start must have shape (3,), got {self._true.shape}")
        self.estimate = np.zeros(3)

    def update(self, true_pose: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Move to the robot's new true world pose; returns the new ``(3,)`` estimate."""
        true_pose = np.asarray(true_pose, dtype=np.float64)
        self.estimate = sample_motion_model_odometry(
            self.estimate, self._true, true_pose, self.config, rng
        )
        self._true = true_pose.copy()
        return self.estimate.copy()
