"""Per-azimuth door targets of a frame, from the simulator's door poses.

Depth cannot tell a door from a wall, so door targets (like place labels) come from the
simulator, as the thesis's came from hand labels. A door *covers* the panorama columns whose
azimuth lies between its two posts as seen from the robot, when its opening is within
``max_range`` and, given the camera, not hidden behind something closer (checked on the
ground-truth range image along the opening at mid height).

Column ``a`` of an ``A``-column panorama looks at azimuth ``pi - 2 pi (a + 0.5) / A``
(:func:`omnideep.geometry.panorama.panorama_angles`), robot frame, counter-clockwise.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from omnideep.classes import DOOR_STATE, IGNORE
from omnideep.frame import Frame

__all__ = ["door_azimuth_targets", "door_post_azimuths", "column_azimuths", "DOOR_OPEN", "DOOR_CLOSED"]

#: Binary door-state ids of the targets: closed (DOOR_STATE "closed") vs open ("ajar" or "open").
DOOR_CLOSED, DOOR_OPEN = 0, 1
_SAMPLE_HEIGHT = 1.0  # metres above the floor where visibility of the opening is checked
_OCCLUSION_MARGIN = 0.25  # metres a surface must be in front of the opening to hide it


def column_azimuths(num_bins: int) -> np.ndarray:
    """``(A,)`` robot azimuth (radians) of each panorama column centre."""
    if num_bins < 1:
        raise ValueError(f"num_bins must be >= 1, got {num_bins}")
    return math.pi - 2.0 * math.pi * (np.arange(num_bins) + 0.5) / num_bins


def door_post_azimuths(doors: np.ndarray, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robot-frame azimuths of both posts of each door, and the distance to its centre.

    Args:
        doors: ``(K, 7)`` rows ``(door_id, x, y, yaw, width, opening_rad, state)``, world frame.
        pose: ``(3,)`` robot ``(x, y, yaw)`` in the world frame.

    Returns:
        ``(azimuth_a (K,), azimuth_b (K,), distance (K,))`` in radians and metres.
    """
    doors = np.asarray(doors, np.float64).reshape(-1, 7)
    x, y, yaw = (float(v) for v in pose)
    tangent = np.stack([-np.sin(doors[:, 3]), np.cos(doors[:, 3])], axis=1)
    centre = doors[:, 1:3]
    half = 0.5 * doors[:, 4:5] * tangent
    out = []
    for post in (centre - half, centre + half):
        d = post - (x, y)
        out.append(np.arctan2(d[:, 1], d[:, 0]) - yaw)
    distance = np.hypot(centre[:, 0] - x, centre[:, 1] - y)
    return _wrap(out[0]), _wrap(out[1]), distance


def _wrap(a: np.ndarray) -> np.ndarray:
    return (np.asarray(a) + math.pi) % (2.0 * math.pi) - math.pi


def _visible(frame: Frame, door: np.ndarray, camera, camera_height: float) -> bool:
    """Whether some of the opening's points at mid height are seen at their own distance."""
    from omnideep.geometry.frames import robot_to_omni_camera

    x, y, yaw = (float(v) for v in frame.pose)
    c, s = math.cos(yaw), math.sin(yaw)
    t = np.linspace(-0.4, 0.4, 9)[:, None] * door[4]
    tangent = np.array([-math.sin(door[3]), math.cos(door[3])])
    world = door[1:3] + t * tangent
    dx, dy = world[:, 0] - x, world[:, 1] - y
    robot = np.stack([c * dx + s * dy, -s * dx + c * dy, np.full(len(dx), _SAMPLE_HEIGHT)], axis=1)
    cam = robot_to_omni_camera(torch.as_tensor(robot), camera_height)
    pixels, valid = camera.project(cam)
    pixels, valid = pixels.numpy(), valid.numpy()
    h, w = frame.omni_range.shape
    dist = np.linalg.norm(cam.numpy(), axis=1)
    for (u, v), ok, d in zip(pixels, valid, dist, strict=True):
        iu, iv = int(round(u)), int(round(v))
        if ok and 0 <= iu < w and 0 <= iv < h:
            seen = frame.omni_range[iv, iu]
            if seen > 0 and seen >= d - _OCCLUSION_MARGIN:
                return True
    return False


def door_azimuth_targets(
    frame: Frame,
    num_bins: int,
    *,
    max_range: float = 5.0,
    camera=None,
    camera_height: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Door presence and state per panorama column for one frame.

    Args:
        frame: a simulated frame (``doors`` and ``pose`` are read; ``omni_range`` too when the
            camera is given).
        num_bins: panorama columns ``A``.
        max_range: doors whose opening centre is farther than this (metres) are not targets.
        camera: the omni camera model; with ``camera_height`` (metres), doors hidden behind a
            closer surface are dropped. Without them every door in range counts.
        camera_height: mirror viewpoint height above the floor, metres.

    Returns:
        ``presence (A,)`` float32 in ``{0, 1}`` and ``state (A,)`` uint8: :data:`DOOR_CLOSED`,
        :data:`DOOR_OPEN` (ajar or open) on door columns, ``IGNORE`` elsewhere. Where two doors
        overlap the nearer one wins.
    """
    if (camera is None) != (camera_height is None):
        raise ValueError("door_azimuth_targets needs both camera and camera_height, or neither")
    azimuths = column_azimuths(num_bins)
    presence = np.zeros(num_bins, np.float32)
    state = np.full(num_bins, IGNORE, np.uint8)
    doors = np.asarray(frame.doors, np.float64).reshape(-1, 7)
    if len(doors) == 0:
        return presence, state
    a, b, distance = door_post_azimuths(doors, frame.pose)
    closed = DOOR_STATE.index("closed")
    for k in np.argsort(-distance):  # far first, so nearer doors overwrite
        if distance[k] > max_range or distance[k] < 1e-6:
            continue
        if camera is not None and not _visible(frame, doors[k], camera, float(camera_height)):
            continue
        span = _wrap(b[k] - a[k])  # signed angle from post a to post b, |span| < pi
        rel = _wrap(azimuths - a[k])
        inside = (rel * np.sign(span) >= 0) & (np.abs(rel) <= abs(span))
        presence[inside] = 1.0
        state[inside] = DOOR_CLOSED if int(round(doors[k, 6])) == closed else DOOR_OPEN
    return presence, state
