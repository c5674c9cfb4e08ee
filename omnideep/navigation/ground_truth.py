"""Ground-truth perception: a :class:`Percept` from a simulated :class:`omnideep.frame.Frame`.

For tests and for running the behaviors before (or beside) the learned models:

* **free space**: the frame's per-pixel semantic ground truth (``floor`` = free) warped to the
  metric bird's-eye view with the camera's own grid
  (:func:`omnideep.geometry.birdseye.birdseye_grid`, nearest pixel, since labels are not
  interpolated); cells outside the mirror annulus or on unlabelled pixels are ``NaN``;
* **place**: one-hot of the frame's place (None outside the building);
* **doors**: each door of the building within ``door_range`` metres whose centre the robot
  can see (the straight line to it crosses no wall or furniture cell of the building's free
  map, ignoring the last ``0.3 m``, the door's own frame) marks the panorama columns between
  its two posts with probability 1 and its state.
"""

from __future__ import annotations

import math

import numpy as np

from omnideep.classes import PLACE, SEMANTIC
from omnideep.frame import Frame
from omnideep.geometry.birdseye import birdseye_grid
from omnideep.navigation.perception import Percept, panorama_azimuths
from omnideep.sim.robot import wrap_angle

__all__ = ["GroundTruthPerception"]

_FLOOR = SEMANTIC.index("floor")


class GroundTruthPerception:
    """Turns simulated frames into percepts.

    Args:
        building: the world (``free_map``, ``map_origin``, ``map_resolution``), for door visibility.
        camera: the omni camera model of the frames.
        camera_height: its viewpoint height, metres.
        size: ``(rows, cols)`` of the bird's-eye grid.
        resolution: metres per bird's-eye cell.
        panorama_width: door-probability columns.
        door_range: doors farther than this are not reported, metres.
    """

    def __init__(
        self,
        building,
        camera,
        camera_height: float,
        *,
        size: tuple[int, int] = (120, 120),
        resolution: float = 0.05,
        panorama_width: int = 256,
        door_range: float = 6.0,
    ) -> None:
        self.building = building
        self.size = size
        self.resolution = resolution
        map_uv, valid = birdseye_grid(
            camera, camera_height=camera_height, size=size, resolution=resolution
        )
        uv = np.rint(map_uv.numpy()).astype(np.int64)
        self._u = np.clip(uv[..., 0], 0, camera.width - 1)
        self._v = np.clip(uv[..., 1], 0, camera.height - 1)
        self._valid = valid.numpy().astype(bool)
        self.azimuth = panorama_azimuths(panorama_width)
        self.door_range = door_range

    def free_space(self, frame: Frame) -> np.ndarray:
        """``(rows, cols)`` float32 bird's-eye free space of a frame: 1 floor, 0 not, NaN unknown."""
        sem = frame.omni_semantic[self._v, self._u]
        ok = self._valid & frame.omni_valid[self._v, self._u] & (sem != 255)
        return np.where(ok, (sem == _FLOOR).astype(np.float32), np.float32(np.nan)).astype(
            np.float32
        )

    def _visible(self, a: np.ndarray, b: np.ndarray) -> bool:
        b_ = self.building
        d = b - a
        length = float(np.hypot(*d))
        n = max(int((length - 0.3) / (0.5 * b_.map_resolution)), 0)
        if n == 0:
            return True
        t = np.linspace(0.0, (length - 0.3) / length, n)
        pts = a[None, :] + t[:, None] * d[None, :]
        i = np.floor((pts[:, 0] - b_.map_origin[0]) / b_.map_resolution).astype(np.int64)
        j = np.floor((pts[:, 1] - b_.map_origin[1]) / b_.map_resolution).astype(np.int64)
        rows, cols = b_.free_map.shape
        inside = (i >= 0) & (i < cols) & (j >= 0) & (j < rows)
        if not inside.all():
            return False
        return bool(b_.free_map[j, i].all())

    def doors(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """``(door_prob (W_p,), door_state (W_p,))`` of the doors the robot sees."""
        prob = np.zeros(len(self.azimuth), np.float32)
        state = np.full(len(self.azimuth), -1, np.int64)
        pose = np.asarray(frame.pose, np.float64)
        for _, x, y, yaw, width, _, st in np.asarray(frame.doors, np.float64).reshape(-1, 7):
            centre = np.array([x, y])
            if np.hypot(*(centre - pose[:2])) > self.door_range or not self._visible(
                pose[:2], centre
            ):
                continue
            along = np.array([-math.sin(yaw), math.cos(yaw)]) * width / 2.0
            b1, b2 = (
                math.atan2(p[1] - pose[1], p[0] - pose[0]) - pose[2]
                for p in (centre + along, centre - along)
            )
            # The columns between the posts, on the side of the door's centre.
            half = float(wrap_angle(b1 - b2)) / 2.0
            mid = float(wrap_angle(b2 + half))
            on = np.abs(wrap_angle(self.azimuth - mid)) <= abs(half)
            prob[on] = 1.0
            state[on] = int(st)
        return prob, state

    def percept(self, frame: Frame) -> Percept:
        """The frame's ground-truth percept."""
        place = None
        if 0 <= int(frame.place) < len(PLACE):
            place = np.zeros(len(PLACE))
            place[int(frame.place)] = 1.0
        door_prob, door_state = self.doors(frame)
        return Percept(
            time=float(frame.time),
            odometry=np.asarray(frame.odometry, np.float64),
            free=self.free_space(frame),
            resolution=self.resolution,
            place=place,
            door_prob=door_prob,
            door_azimuth=self.azimuth,
            door_state=door_state,
            laser=np.asarray(frame.laser),
        )
