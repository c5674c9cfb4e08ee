"""Per-pixel geometry of the omni view that the free-space experts share.

Every pixel's radius and azimuth about the mirror centre, its ray's elevation, whether it
lies above the horizon circle (thesis 2.3.2: the view extends about 15 degrees above the
horizon, and such pixels are certainly not floor) and, below the horizon, the distance on
the floor from the robot's centre to where its ray meets the floor (metres). Built once per
camera from the dataset's camera dictionary (``manifest.json`` ``camera``) and the camera
height, and cached.
"""

from __future__ import annotations

import functools
import json
from dataclasses import dataclass
from typing import Any

import numpy as np

from omnideep.geometry.camera import camera_from_dict
from omnideep.geometry.frames import annulus_rays

__all__ = ["OmniView", "omni_view"]


@dataclass(frozen=True)
class OmniView:
    """Geometry of every omni pixel (all arrays ``(H, W)``, read-only).

    Attributes:
        valid: bool, inside the mirror annulus.
        radius: pixels from the mirror centre ``(cx, cy)``.
        azimuth: radians, 0 = robot forward, counter-clockwise (docs/CONVENTIONS.md).
        elevation: radians above the horizontal plane through the viewpoint.
        above_horizon: bool, valid pixels with positive elevation.
        ground_x, ground_y: robot-frame floor point of the pixel's ray (metres; ``inf``
            where the ray does not meet the floor).
        ground_distance: ``hypot(ground_x, ground_y)``, metres (``inf`` above the horizon).
        cx, cy: mirror centre, pixels.
        camera_height: metres above the floor.
    """

    valid: np.ndarray
    radius: np.ndarray
    azimuth: np.ndarray
    elevation: np.ndarray
    above_horizon: np.ndarray
    ground_x: np.ndarray
    ground_y: np.ndarray
    ground_distance: np.ndarray
    cx: float
    cy: float
    camera_height: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.valid.shape  # type: ignore[return-value]


def omni_view(camera: dict[str, Any], camera_height: float) -> OmniView:
    """The :class:`OmniView` of a camera (cached per camera dictionary and height).

    Args:
        camera: a camera dictionary (``camera_from_dict`` format), e.g. ``manifest["camera"]``.
        camera_height: height of the viewpoint above the floor, metres.
    """
    if not camera_height > 0:
        raise ValueError(f"camera_height must be > 0 metres, got {camera_height}")
    return _omni_view(json.dumps(camera, sort_keys=True), float(camera_height))


@functools.lru_cache(maxsize=8)
def _omni_view(camera_json: str, camera_height: float) -> OmniView:
    data = json.loads(camera_json)
    model = camera_from_dict(data, source="baseline camera")
    rays, valid = annulus_rays(model)
    rays = rays.astype(np.float64)
    h, w = valid.shape
    cx = float(data.get("cx", (w - 1) / 2))
    cy = float(data.get("cy", (h - 1) / 2))
    vv, uu = np.mgrid[0:h, 0:w].astype(np.float64)
    radius = np.hypot(uu - cx, vv - cy)
    azimuth = np.arctan2(rays[..., 1], rays[..., 0])
    elevation = np.arcsin(np.clip(rays[..., 2], -1.0, 1.0))
    down = valid & (rays[..., 2] < -1e-6)
    t = np.where(down, camera_height / np.where(down, -rays[..., 2], 1.0), 0.0)
    gx = np.where(down, t * rays[..., 0], np.inf)
    gy = np.where(down, t * rays[..., 1], np.inf)
    view = OmniView(
        valid=valid.copy(),
        radius=radius,
        azimuth=azimuth,
        elevation=elevation,
        above_horizon=valid & (elevation > 0),
        ground_x=gx,
        ground_y=gy,
        ground_distance=np.where(down, np.hypot(np.where(down, gx, 0), np.where(down, gy, 0)), np.inf),
        cx=cx,
        cy=cy,
        camera_height=camera_height,
    )
    for a in (view.valid, view.radius, view.azimuth, view.elevation, view.above_horizon, view.ground_x, view.ground_y, view.ground_distance):
        a.setflags(write=False)
    return view
