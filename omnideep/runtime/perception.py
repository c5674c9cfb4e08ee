"""Percepts from a perception network's outputs (the exported ONNX model on the robot).

The network answers in the omni image (free space, semantics) and per panorama column
(doors); the behaviors and maps want metric space. :class:`OnnxPerception` turns one frame's
outputs into a :class:`~omnideep.navigation.perception.Percept`:

* free space: ``P(floor)`` per omni pixel sampled at each bird's-eye cell's pixel
  (:func:`omnideep.geometry.birdseye.birdseye_grid`, bilinear), NaN outside the annulus.
  With a decision threshold ``t`` other than 0.5 the floor logit is shifted by
  ``-log(t / (1 - t))``, so that the 0.5 the behaviors and the inverse sensor model test
  against stands for ``P(floor) >= t`` (one setting for every consumer of the grid);
* place: the softmax of the place logits;
* doors: the sigmoid of the per-column door logits, and closed / open per column mapped to
  :data:`omnideep.classes.DOOR_STATE` (``closed`` / ``open``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any

import cv2
import numpy as np

from omnideep.classes import DOOR_STATE
from omnideep.frame import Frame
from omnideep.geometry.birdseye import birdseye_grid
from omnideep.navigation.perception import Percept, panorama_azimuths

__all__ = ["OnnxPerception", "softmax", "sigmoid"]


def softmax(logits: np.ndarray, axis: int = 0) -> np.ndarray:
    z = np.asarray(logits, np.float32)
    z = z - z.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def sigmoid(logits: np.ndarray) -> np.ndarray:
    return (1.0 / (1.0 + np.exp(-np.asarray(logits, np.float32)))).astype(np.float32)


def _unbatch(outputs: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    return {k: (v[0] if np.ndim(v) and np.shape(v)[0] == 1 else np.asarray(v)) for k, v in outputs.items()}


class OnnxPerception:
    """Percepts from a network's logits.

    Args:
        model: ``rgb (H, W, 3) uint8 -> {name: logits}`` (an
            :class:`omnideep.export.runtime.PerceptionRuntime`, or anything alike), outputs as
            in models/perception.py (``freespace (2, H, W)``, ``place (4,)``, ``door (A,)``,
            ``door_state (2, A)``; a leading batch axis of 1 is dropped).
        camera: the omni camera model of the frames.
        camera_height: its viewpoint height, metres.
        size: ``(rows, cols)`` of the bird's-eye grid, cells.
        resolution: metres per bird's-eye cell.
        range_regression: image-to-metric regression of thesis 8.3.2
            (:class:`omnideep.mapping.range_regression.RangeRegression`) to use for the
            bird's-eye grid's radial scale instead of the calibrated camera model; None: the
            calibrated model.
        free_threshold: decision threshold of the free-space head: a pixel with
            ``P(floor) >= free_threshold`` comes out as ``>= 0.5`` in the percept (the
            behaviors' and the inverse sensor model's threshold).
        mirror_average: also run the network on the left-right mirrored image and average
            the free-space and place logits with the mirrored-back answer (test-time
            augmentation; twice the network time).
    """

    def __init__(
        self,
        model: Callable[[np.ndarray], Mapping[str, np.ndarray]],
        camera: Any,
        camera_height: float,
        *,
        size: tuple[int, int] = (120, 120),
        resolution: float = 0.05,
        range_regression: Any = None,
        free_threshold: float = 0.5,
        mirror_average: bool = False,
    ) -> None:
        if not 0.0 < free_threshold < 1.0:
            raise ValueError(f"free_threshold must lie in (0, 1), got {free_threshold}")
        self.model = model
        self.mirror_average = bool(mirror_average)
        self._floor_bias = np.float32(math.log(free_threshold / (1.0 - free_threshold)))
        self.resolution = float(resolution)
        if range_regression is None:
            map_uv, valid = birdseye_grid(camera, camera_height=camera_height, size=size, resolution=resolution)
            uv, valid = map_uv.numpy().astype(np.float32), valid.numpy()
        else:
            from omnideep.mapping.range_regression import regression_birdseye_grid

            uv, valid = regression_birdseye_grid(
                range_regression, camera, camera_height=camera_height, size=size, resolution=resolution
            )
            uv = uv.astype(np.float32)
        self._map_x, self._map_y = np.ascontiguousarray(uv[..., 0]), np.ascontiguousarray(uv[..., 1])
        self._valid = np.asarray(valid, dtype=bool)
        self._open = DOOR_STATE.index("open")
        self._closed = DOOR_STATE.index("closed")
        self.last: dict[str, np.ndarray] = {}

    def outputs(self, frame: Frame) -> dict[str, np.ndarray]:
        """The network's per-frame outputs, batch axis dropped (with ``mirror_average``,
        the free-space and place logits averaged with the mirrored image's)."""
        rgb = np.asarray(frame.omni_rgb)
        out = _unbatch(self.model(rgb))
        if self.mirror_average:
            mirrored = _unbatch(self.model(np.ascontiguousarray(rgb[:, ::-1])))
            if "freespace" in out:
                back = np.asarray(mirrored["freespace"])[..., ::-1]
                out["freespace"] = 0.5 * (np.asarray(out["freespace"]) + back)
            if "place" in out:
                out["place"] = 0.5 * (np.asarray(out["place"]) + np.asarray(mirrored["place"]))
        return out

    def floor_probability(self, outputs: Mapping[str, np.ndarray]) -> np.ndarray:
        """``(H, W)`` float32 ``P(floor)`` per omni pixel from :meth:`outputs`' ``freespace``
        logits, shifted by the decision threshold (0.5 stands for ``free_threshold``)."""
        logits = np.asarray(outputs["freespace"], np.float32)
        return sigmoid(logits[1] - logits[0] - self._floor_bias)

    def percept(self, frame: Frame) -> Percept:
        out = self.outputs(frame)
        self.last = out
        free = None
        if "freespace" in out:
            p_floor = self.floor_probability(out)
            bev = cv2.remap(p_floor, self._map_x, self._map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=np.nan)
            free = np.where(self._valid, bev, np.float32(np.nan)).astype(np.float32)
        place = softmax(out["place"], axis=0) if "place" in out else None
        door_prob = door_state = azimuth = None
        if "door" in out:
            door_prob = sigmoid(out["door"]).ravel()
            azimuth = panorama_azimuths(len(door_prob))
            if "door_state" in out:
                is_open = softmax(out["door_state"], axis=0)[1] > 0.5
                door_state = np.where(is_open, self._open, self._closed).astype(np.int64)
        return Percept(
            time=float(frame.time),
            odometry=np.asarray(frame.odometry, np.float64),
            free=free,
            resolution=self.resolution,
            place=None if place is None else place.astype(np.float64),
            door_prob=door_prob,
            door_azimuth=azimuth,
            door_state=door_state,
            laser=np.asarray(frame.laser, np.float64),
        )
