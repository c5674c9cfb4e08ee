"""Class vocabularies shared by the simulator, the labels, the models and the metrics.

Integer ids are stored in shards; names are what reports and configs use. ``IGNORE`` (255)
marks pixels with no label (outside the mirror annulus, or "unknown" in self-supervised
labels).
"""

from __future__ import annotations

__all__ = ["IGNORE", "SEMANTIC", "LAYOUT", "PLACE", "DOOR_STATE", "FREESPACE"]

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
