"""Class vocabularies shared by the simulator, the labels, the models and the metrics.

Integer ids are stored in shards; names are what reports and configs use. ``IGNORE`` (255)
marks pixels with no label (outside the mirror annulus, or "unknown" in self-supervised
labels). :func:`layout_from_normals` is the one rule that turns a surface normal into a
layout class, for the renderer's ground truth and for every label source alike.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["IGNORE", "SEMANTIC", "LAYOUT", "PLACE", "DOOR_STATE", "FREESPACE", "layout_from_normals"]

#: Label value of pixels without a class.
IGNORE = 255

#: Free-space classes (thesis ch. 2-3): floor is free, everything else is an obstacle.
FREESPACE = ("obstacle", "floor")

#: Semantic classes (thesis ch. 4, 7.4). ``ceiling`` and ``void`` (no surface within range)
#: are rendered as ground truth where visible; the thesis's three classes are the first three.
SEMANTIC = ("floor", "vertical", "clutter", "ceiling", "void")

#: Surface-layout classes (thesis ch. 5): the orientation of the surface normal in the
#: robot's Manhattan frame. plane-x: normal along the robot's x axis (a wall facing the robot
#: ahead or behind), plane-y: normal along y, plane-z: horizontal surfaces (floor, table tops).
LAYOUT = ("plane-x", "plane-y", "plane-z")

#: Place categories (thesis ch. 6).
PLACE = ("room", "corridor", "doorway", "open_space")

#: Door states.
DOOR_STATE = ("closed", "ajar", "open")


def layout_from_normals(normals_world: np.ndarray, yaw: float, hit: np.ndarray) -> np.ndarray:
    """Layout class ids (:data:`omnideep.classes.LAYOUT`) of surface normals, in the robot frame.

    The normal is turned by ``-yaw`` into the robot frame; its dominant axis gives plane-x
    (0: facing the robot's forward/backward), plane-y (1: its left/right) or plane-z (2:
    horizontal surfaces). Rays without a hit get ``IGNORE``.

    Args:
        normals_world: ``(N, 3)`` unit normals, world frame.
        yaw: robot yaw, radians.
        hit: ``(N,)`` bool.

    Returns:
        ``(N,)`` uint8.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    n = np.abs(normals_world)
    # |R(-yaw) n| per axis; z is unchanged by a yaw.
    ax = np.abs(c * normals_world[:, 0] + s * normals_world[:, 1])
    ay = np.abs(-s * normals_world[:, 0] + c * normals_world[:, 1])
    layout = np.where(n[:, 2] >= np.maximum(ax, ay), 2, np.where(ax >= ay, 0, 1)).astype(np.uint8)
    layout[~hit] = IGNORE
    return layout
