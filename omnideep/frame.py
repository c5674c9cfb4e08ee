"""The one record a sensor step produces (simulator, recorded log or real robot alike).

A :class:`Frame` holds numpy arrays only, so the runtime needs neither torch nor the
simulator to read one. Shards store frames; the datamodules, the labels, the baselines and
the runtime all consume them. Units and frames follow docs/CONVENTIONS.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["Frame", "FRAME_ARRAYS"]


@dataclass
class Frame:
    """What the robot perceives at one time step, plus ground truth for evaluation.

    Sensor data:
        omni_rgb: ``(H, W, 3)`` uint8 omni camera image.
        rangecam_depth: ``(h, w)`` float32 depth along the range camera's optical axis in
            metres; 0 where the sensor returned nothing (dropout or out of range).
        laser: ``(181,)`` float32 ranges in metres, beam ``i`` at azimuth
            ``-pi/2 + i * pi/180`` (right to left); ``max_range`` where nothing was hit.
        sonar: ``(16,)`` float32 ranges in metres (Pioneer ring order, see sim/sonar.py).
        odometry: ``(3,)`` float64 ``(x, y, yaw)`` of the noisy odometry estimate in the odom
            frame (metres, radians).
        time: seconds since the start of the sequence.

    Ground truth (evaluation only; never a training label):
        pose: ``(3,)`` float64 ``(x, y, yaw)`` in the world frame.
        omni_range: ``(H, W)`` float32 distance along each pixel's ray, metres; 0 where invalid.
        omni_semantic: ``(H, W)`` uint8 ids of :data:`omnideep.classes.SEMANTIC`, 255 invalid.
        omni_layout: ``(H, W)`` uint8 ids of :data:`omnideep.classes.LAYOUT`, 255 where none.
        omni_instance: ``(H, W)`` int32 object ids (0 = structure, doors have their own ids,
            -1 = no surface or outside the mirror annulus).
        omni_valid: ``(H, W)`` bool, the mirror annulus.
        place: id of :data:`omnideep.classes.PLACE` at the robot's position.
        doors: ``(K, 7)`` float32 rows ``(door_id, x, y, yaw, width, opening_rad, state)``,
            world frame; ``state`` is an id of :data:`omnideep.classes.DOOR_STATE`.
    """

    omni_rgb: np.ndarray
    rangecam_depth: np.ndarray
    laser: np.ndarray
    sonar: np.ndarray
    odometry: np.ndarray
    pose: np.ndarray
    omni_range: np.ndarray
    omni_semantic: np.ndarray
    omni_layout: np.ndarray
    omni_instance: np.ndarray
    omni_valid: np.ndarray
    doors: np.ndarray
    place: int = 0
    time: float = 0.0
    sequence: int = 0
    index: int = 0
    extra: dict[str, np.ndarray] = field(default_factory=dict)

    def arrays(self) -> dict[str, np.ndarray]:
        """The frame as named numpy arrays (scalars as 0-d arrays), ``extra`` included."""
        out = {f.name: np.asarray(getattr(self, f.name)) for f in fields(self) if f.name != "extra"}
        out.update(self.extra)
        return out


#: Names of the arrays every frame carries.
FRAME_ARRAYS = tuple(f.name for f in fields(Frame) if f.name != "extra")
