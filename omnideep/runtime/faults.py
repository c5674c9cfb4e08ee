"""Faults injected into a run of the main job (issue 7, "Faults").

Sensor faults change what the robot perceives; world faults change the world while the
robot drives:

* ``drop_frames``: frame indices whose camera image is lost (the percept has no free space,
  place or doors: the safety supervisor stops the robot for them);
* ``odometry_spike``: a frame index whose odometry jumps by 1 m (absorbed by the arbiter);
* ``person_at_frame``: at that frame a person steps into the robot's path,
  ``person_distance`` metres ahead, and stays ``person_frames`` frames;
* ``close_door_at_frame``: at that frame the open door nearest ahead of the robot (within
  ``close_door_range`` metres) swings shut: a closed leaf fills its opening.

A world fault builds the changed :class:`omnideep.sim.scene.Scene` from the building's parts
plus the new ones (the simulator is not modified) and adds their floor footprints to the
collision check of :class:`omnideep.runtime.loop.World`; the loop reports each fault as an
event (``metrics.json`` ``events``).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from omnideep.classes import DOOR_STATE, SEMANTIC
from omnideep.config import check_fields, config_from_dict
from omnideep.sim import furniture as fu
from omnideep.sim.appearance import Surface
from omnideep.sim.scene import MeshPart, Scene, box_part

__all__ = ["FaultConfig", "WorldFaults", "footprint_distance"]

_CLOSED = DOOR_STATE.index("closed")
_VERTICAL = SEMANTIC.index("vertical")
_CLUTTER = SEMANTIC.index("clutter")
_LEAF = 0.04  # metres, thickness of the closing door leaf


@dataclass(frozen=True)
class FaultConfig:
    """The faults of a run (the ``faults`` section of a run config).

    Attributes:
        drop_frames: frame indices whose camera image is lost.
        odometry_spike: frame index whose odometry jumps by 1 m, or None.
        person_at_frame: frame at which a person steps in front of the robot, or None.
        person_distance: how far ahead of the robot the person stands, metres.
        person_frames: frames the person stays.
        close_door_at_frame: frame at which the nearest open door ahead closes, or None.
        close_door_range: only a door this near the robot closes, metres.
    """

    drop_frames: tuple[int, ...] = ()
    odometry_spike: int | None = None
    person_at_frame: int | None = None
    person_distance: float = 1.0
    person_frames: int = 25
    close_door_at_frame: int | None = None
    close_door_range: float = 4.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "drop_frames", tuple(int(i) for i in self.drop_frames))
        check_fields(
            self,
            {
                "drop_frames": all(i >= 0 for i in self.drop_frames),
                "odometry_spike": self.odometry_spike is None or self.odometry_spike >= 0,
                "person_at_frame": self.person_at_frame is None or self.person_at_frame >= 0,
                "person_distance": self.person_distance > 0,
                "person_frames": self.person_frames >= 1,
                "close_door_at_frame": self.close_door_at_frame is None
                or self.close_door_at_frame >= 0,
                "close_door_range": self.close_door_range > 0,
            },
        )

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "faults") -> FaultConfig:
        """Build from a mapping; unknown faults raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)


def footprint_distance(xy: np.ndarray, footprint: fu.Footprint) -> float:
    """Distance from a point to an oriented floor rectangle (0 inside), metres."""
    c, s = math.cos(footprint.yaw), math.sin(footprint.yaw)
    dx, dy = float(xy[0]) - footprint.x, float(xy[1]) - footprint.y
    u, v = c * dx + s * dy, -s * dx + c * dy
    ex = max(abs(u) - footprint.half_w, 0.0)
    ey = max(abs(v) - footprint.half_d, 0.0)
    return math.hypot(ex, ey)


@dataclass
class _Change:
    name: str
    parts: list[MeshPart]
    footprint: fu.Footprint
    until: int | None  # frame at which it goes away (None: stays)
    door_row: int | None = None


@dataclass
class WorldFaults:
    """The world faults of one run, applied frame by frame to a simulator.

    Args:
        config: the faults.
        building: the world (its ``parts``, ``doors``, ``is_free``).
        sim: the :class:`omnideep.sim.simulator.Simulator` rendering it (its ``scene`` and
            ``doors`` are replaced while a fault is active).
        nthreads: ray-casting threads of the changed scenes.
    """

    config: FaultConfig
    building: Any
    sim: Any
    nthreads: int = 1
    active: list[_Change] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._base_scene = self.sim.scene
        self._base_doors = np.asarray(self.sim.doors, np.float32).copy()
        self._next_id = 1 + max((int(p.object_id) for p in self.building.parts), default=0)
        self._material = next(
            (int(p.material) for p in self.building.parts if int(p.semantic) == _CLUTTER),
            int(self.building.parts[0].material),
        )

    def is_free(self, xy: np.ndarray, radius: float) -> bool:
        """Whether a disc at ``xy`` (world, metres) clears every object a fault added."""
        return all(footprint_distance(xy, c.footprint) >= radius for c in self.active)

    def step(self, frame: int, pose: np.ndarray) -> list[dict[str, Any]]:
        """Apply the faults due at ``frame`` (robot at world ``pose``); the events they make."""
        c = self.config
        events: list[dict[str, Any]] = []
        changed = False
        for change in [a for a in self.active if a.until is not None and frame >= a.until]:
            self.active.remove(change)
            events.append({"step": frame, "fault": f"{change.name}_gone"})
            changed = True
        if c.person_at_frame is not None and frame == c.person_at_frame:
            change = self._person(pose)
            self.active.append(change)
            events.append(
                {
                    "step": frame,
                    "fault": "person_in_front",
                    "at": [round(change.footprint.x, 3), round(change.footprint.y, 3)],
                    "frames": c.person_frames,
                }
            )
            changed = True
        if c.close_door_at_frame is not None and frame == c.close_door_at_frame:
            change = self._close_door(pose)
            if change is None:
                events.append(
                    {
                        "step": frame,
                        "fault": "door_closed",
                        "door": None,
                        "message": f"no open door within {c.close_door_range:g} m ahead",
                    }
                )
            else:
                self.active.append(change)
                events.append(
                    {
                        "step": frame,
                        "fault": "door_closed",
                        "door": int(self._base_doors[change.door_row, 0]),
                        "at": [round(change.footprint.x, 3), round(change.footprint.y, 3)],
                    }
                )
                changed = True
        if changed:
            self._rebuild()
        return events

    def _person(self, pose: np.ndarray) -> _Change:
        c = self.config
        x = float(pose[0] + c.person_distance * math.cos(pose[2]))
        y = float(pose[1] + c.person_distance * math.sin(pose[2]))
        mats = {
            Surface.CLOTHING: self._material,
            Surface.SKIN: self._material,
            Surface.FABRIC: self._material,
        }
        # Facing the robot (the person's front is its -y).
        piece = fu.person(
            x,
            y,
            float(pose[2]) - math.pi / 2,
            (0.45, 0.25, 1.7),
            object_id=self._new_id(),
            mats=mats,
        )
        assert piece.footprint is not None
        return _Change(
            "person",
            list(piece.parts),
            piece.footprint,
            until=self.config.person_at_frame + c.person_frames,
        )

    def _close_door(self, pose: np.ndarray) -> _Change | None:
        c = self.config
        best = None
        for k, (_, x, y, _yaw, _width, _, state) in enumerate(self._base_doors):
            if int(state) == _CLOSED:
                continue
            d = math.hypot(x - pose[0], y - pose[1])
            ahead = math.cos(math.atan2(y - pose[1], x - pose[0]) - pose[2])
            if d <= c.close_door_range and ahead > 0 and (best is None or d < best[0]):
                best = (d, k)
        if best is None:
            return None
        k = best[1]
        _, x, y, yaw, width, _, _ = (float(v) for v in self._base_doors[k])
        height = 2.0
        leaf = box_part(
            (x - _LEAF / 2, y - width / 2, 0.0),
            (x + _LEAF / 2, y + width / 2, height),
            semantic=_VERTICAL,
            object_id=int(self._base_doors[k, 0]),
            material=self._material,
            yaw=yaw,
        )
        footprint = fu.Footprint(x, y, _LEAF / 2, width / 2, yaw)
        return _Change("door", [leaf], footprint, until=None, door_row=k)

    def _new_id(self) -> int:
        self._next_id += 1
        return self._next_id - 1

    def _rebuild(self) -> None:
        doors = self._base_doors.copy()
        for change in self.active:
            if change.door_row is not None:
                doors[change.door_row, 6] = _CLOSED
        self.sim.doors = doors
        extra = [p for change in self.active for p in change.parts]
        self.sim.scene = (
            Scene(list(self.building.parts) + extra, nthreads=self.nthreads)
            if extra
            else self._base_scene
        )
