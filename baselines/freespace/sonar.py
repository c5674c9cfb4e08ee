"""Features of the inverse sonar model (thesis 2.3.2, "Inverse Sonar Model").

For every pixel whose ray meets the floor at robot-frame point ``q``, the nearest sonar ray
(the one with the smallest lateral distance among the sonars facing ``q``) gives:

- ``r``: that sonar's range reading discretised to ``range_bins`` (10) values over
  ``[0, max_range]``;
- ``d``: the lateral distance of ``q`` to the sonar's axis, metres;
- ``a``: 1 where ``q`` lies behind the reading (farther along the axis than the echo),
  0 in front of it.

Pixels above the horizon never meet the floor: they are behind every reading (``a = 1``)
at the lateral distance cap. The sonar positions and axes are the Pioneer ring of
:data:`omnideep.sim.sonar.SONAR_RING`.
"""

from __future__ import annotations

import numpy as np

from omnideep.sim.sonar import SONAR_RING

from .omniview import OmniView

__all__ = ["SONAR_FEATURES", "sonar_features"]

#: Columns of :func:`sonar_features`.
SONAR_FEATURES = ("range_bin", "behind", "lateral_m")


def sonar_features(
    sonar: np.ndarray, view: OmniView, *, max_range: float = 5.0, range_bins: int = 10, max_lateral: float = 3.0
) -> np.ndarray:
    """The sonar features of every pixel.

    Args:
        sonar: ``(16,)`` ranges, metres, in ring order.
        view: the omni view's geometry.
        max_range: the sonar's maximum range, metres (readings are clipped to it).
        range_bins: number of discrete range values.
        max_lateral: cap of the lateral distance, metres.

    Returns:
        ``(H, W, 3)`` float32 columns :data:`SONAR_FEATURES` (``range_bin`` in
        ``0 .. range_bins - 1``, ``behind`` 0/1, ``lateral_m``).
    """
    sonar = np.asarray(sonar, np.float64)
    if sonar.shape != (len(SONAR_RING),):
        raise ValueError(f"sonar must be ({len(SONAR_RING)},) ranges, got {sonar.shape}")
    h, w = view.shape
    floor = np.isfinite(view.ground_distance)
    qx = np.where(floor, view.ground_x, 0.0)[floor]
    qy = np.where(floor, view.ground_y, 0.0)[floor]
    px, py = SONAR_RING[:, 0], SONAR_RING[:, 1]
    az = np.radians(SONAR_RING[:, 2])
    dx, dy = np.cos(az), np.sin(az)
    rx = qx[:, None] - px[None, :]
    ry = qy[:, None] - py[None, :]
    along = rx * dx + ry * dy
    lateral = np.abs(rx * dy - ry * dx)
    lateral = np.where(along > 0, lateral, np.inf)
    nearest = np.argmin(lateral, axis=1)
    rows = np.arange(len(nearest))
    reading = np.clip(sonar[nearest], 0.0, max_range)
    feats = np.zeros((h, w, 3), np.float32)
    feats[..., 0] = range_bins - 1  # above the horizon: the far bin
    feats[..., 1] = 1.0
    feats[..., 2] = max_lateral
    rbin = np.minimum((reading / max_range * range_bins).astype(np.int64), range_bins - 1)
    feats[..., 0][floor] = rbin
    feats[..., 1][floor] = (along[rows, nearest] > reading).astype(np.float32)
    feats[..., 2][floor] = np.minimum(lateral[rows, nearest], max_lateral)
    return feats
