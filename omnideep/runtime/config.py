"""Settings of the main job (``omnideep run``), read from ``configs/run/*.yaml``."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import yaml

from omnideep.config import check_fields, config_from_dict
from omnideep.mapping.inverse_sensor import InverseSensorConfig
from omnideep.mapping.mcl import MCLConfig
from omnideep.mapping.occupancy import OccupancyConfig
from omnideep.navigation.missions import NavigationConfig
from omnideep.sim.building import BuildingConfig
from omnideep.sim.simulator import RigConfig

__all__ = ["RunConfig", "DEFAULT_MISSION", "SHIPPED_MODEL", "load_run_config"]

#: The default mission: corridors, a doorway and a room, in the command language
#: (:mod:`omnideep.navigation.language`).
DEFAULT_MISSION = (
    "follow the corridor and enter the first room on the left, then get out of the room, "
    "then follow the corridor until the end"
)
#: The ONNX perception model shipped with the package (see omnideep/assets/MODEL_CARD.md).
SHIPPED_MODEL = Path(__file__).resolve().parents[1] / "assets" / "perception-small.onnx"


@dataclass(frozen=True)
class RunConfig:
    """One run of the robot in one building.

    Attributes:
        seed: building seed (the default is no seed of a dataset split: an unseen building).
        style: appearance style of the building (:data:`omnideep.sim.appearance.STYLES`).
        building: how the building is drawn.
        rig: the robot's sensors (must match the perception model's camera).
        perception: ``onnx`` (the shipped or given model) or ``groundtruth`` (the renderer's
            labels: for testing the loop apart from the models).
        model: ONNX file; ``None`` takes :data:`SHIPPED_MODEL`.
        threads: onnxruntime intra-op threads.
        range_regression: JSON of the laser-fitted image-to-metric regression (thesis 8.3.2,
            ``omnideep bench metric --save``) to place the ONNX model's free space on the floor
            instead of the calibrated camera model; None: the calibrated model.
        free_threshold: decision threshold on the ONNX model's ``P(floor)``: a pixel is
            floor for the behaviors and the maps when ``P(floor) >= free_threshold``
            (:class:`omnideep.runtime.perception.OnnxPerception`).
        mirror_average: the ONNX model also sees the mirrored image, and its free-space and
            place answers are averaged with it (``OnnxPerception.mirror_average``).
        mission: the mission sentence.
        rate_hz: frame rate of the loop (the simulated robot's clock), Hz.
        max_steps: mission frames at most.
        birdseye_size: ``(rows, cols)`` of the local bird's-eye grid, cells.
        birdseye_resolution: metres per local cell.
        map_resolution: metres per map cell.
        map_max_range: the occupancy map, and the local grids localisation matches against
            it, take the bird's-eye free space only this near the robot, metres (None: the
            whole local grid); see docs/mapping.md.
        map_range_gate: nearest-view fusion of the occupancy map, metres
            (:class:`omnideep.mapping.occupancy.OccupancyConfig` ``range_gate``; None: plain
            log-odds).
        map_free_threshold: the occupancy map's, and localisation's, local grids take a cell
            for floor where the perceived free probability is at least this
            (:class:`omnideep.mapping.inverse_sensor.InverseSensorConfig` ``free_threshold``);
            the behaviors keep ``free_threshold``. See docs/mapping.md.
        map_p_min: a floor cell's occupancy in the map's update is clipped to at least this
            (:class:`omnideep.mapping.occupancy.OccupancyConfig` ``p_min``): the evidence one
            view gives for floor.
        particles: Monte Carlo localisation particles.
        mcl: the other parameters of Monte Carlo localisation
            (:class:`omnideep.mapping.mcl.MCLConfig`; its ``num_particles`` is ``particles``),
            e.g. ``mcl: {switch_ratio: 1.0}`` for the thesis's heaviest-cluster estimate.
        localisation_steps: frames of the global-localisation drive.
        localisation_speed: forward speed of the ``wander`` drive, m/s.
        localisation_drive: ``path`` (the mission's trajectory replayed from a random frame
            of it, :mod:`omnideep.runtime.path_drive`: the drive stays where the map knows
            the building) or ``wander`` (straight on with obstacle avoidance, from a random
            mapped waypoint).
        converged_within: the estimate counts as converged once within this distance of the
            true pose (metres) and ``converged_yaw_within`` of its heading (radians) for
            ``converged_frames`` frames in a row.
        converged_yaw_within: see ``converged_within`` (pi: the position alone, the criterion of the runs before 2026-12-14).
        converged_frames: see ``converged_within``.
        kidnap_at: frame of the localisation drive at which the robot is carried to a random
            pose without its odometry noticing (the kidnapped-robot trial); None: no kidnap.
        mcap_image_every: log every n-th omni image to the MCAP file (poses every frame).
        navigation: every parameter of the behaviors, obstacle avoidance, door passing, the
            safety supervisor and the arbiter
            (:class:`omnideep.navigation.missions.NavigationConfig`; e.g.
            ``navigation: {arbiter: {footprint_margin: 0.05}}``).
        faults: fault injection (:class:`omnideep.runtime.faults.FaultConfig`):
            ``drop_frames`` (frame indices whose camera image is lost), ``odometry_spike``
            (a frame index whose odometry jumps by 1 m), ``person_at_frame`` (a person steps
            in front of the robot; ``person_distance``, ``person_frames``),
            ``close_door_at_frame`` (the nearest open door ahead closes;
            ``close_door_range``).
    """

    seed: int = 4242
    style: str = "office"
    building: BuildingConfig = field(default_factory=BuildingConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    perception: Literal["onnx", "groundtruth"] = "onnx"
    model: str | None = None
    threads: int = 1
    range_regression: str | None = None
    free_threshold: float = 0.5
    mirror_average: bool = True
    mission: str = DEFAULT_MISSION
    rate_hz: float = 5.0
    max_steps: int = 1500
    birdseye_size: tuple[int, int] = (120, 120)
    birdseye_resolution: float = 0.05
    map_resolution: float = 0.05
    map_max_range: float | None = 1.5
    map_range_gate: float | None = 0.3
    map_free_threshold: float = 0.7
    map_p_min: float = 0.25
    particles: int = 1500
    mcl: MCLConfig = field(default_factory=MCLConfig)
    localisation_steps: int = 150
    localisation_speed: float = 0.35
    localisation_drive: Literal["path", "wander"] = "path"
    converged_within: float = 0.5
    converged_yaw_within: float = 0.5
    converged_frames: int = 5
    kidnap_at: int | None = None
    mcap_image_every: int = 5
    navigation: NavigationConfig = field(default_factory=NavigationConfig)
    faults: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "perception": self.perception in ("onnx", "groundtruth"),
                "rate_hz": self.rate_hz > 0,
                "max_steps": self.max_steps >= 1,
                "birdseye_resolution": self.birdseye_resolution > 0,
                "map_resolution": self.map_resolution > 0,
                "map_max_range": self.map_max_range is None or self.map_max_range > 0,
                "map_range_gate": self.map_range_gate is None or self.map_range_gate > 0,
                "map_free_threshold": 0 < self.map_free_threshold < 1,
                "map_p_min": 0 < self.map_p_min < 0.5,
                "particles": self.particles >= 10,
                "localisation_steps": self.localisation_steps >= 0,
                "localisation_drive": self.localisation_drive in ("path", "wander"),
                "converged_within": self.converged_within > 0,
                "converged_yaw_within": 0 < self.converged_yaw_within <= math.pi,
                "converged_frames": self.converged_frames >= 1,
                "threads": self.threads >= 1,
                "free_threshold": 0.0 < self.free_threshold < 1.0,
                "mcap_image_every": self.mcap_image_every >= 1,
            },
        )
        if self.mcl.num_particles not in (MCLConfig().num_particles, self.particles):
            raise ValueError(
                f"RunConfig.mcl.num_particles ({self.mcl.num_particles}) differs from particles "
                f"({self.particles}): set the number of particles with `particles`"
            )
        from omnideep.runtime.faults import FaultConfig

        try:
            FaultConfig.from_dict(dict(self.faults), source="RunConfig.faults")
        except ValueError as e:
            raise ValueError(f"RunConfig.faults: unknown fault or bad value ({e})") from None

    @property
    def model_path(self) -> Path:
        return Path(self.model) if self.model else SHIPPED_MODEL

    def map_inverse_sensor(self) -> InverseSensorConfig:
        """The vision inverse sensor model of the occupancy map and of localisation's local
        grids (``map_free_threshold``, ``map_max_range``)."""
        return InverseSensorConfig(free_threshold=self.map_free_threshold, max_range=self.map_max_range)

    def map_occupancy(self) -> OccupancyConfig:
        """The occupancy map's filter (``map_p_min``, ``map_range_gate``)."""
        return OccupancyConfig(p_min=self.map_p_min, range_gate=self.map_range_gate)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "run config") -> RunConfig:
        """Build from a mapping; unknown fields raise a ``ValueError`` naming them."""
        return config_from_dict(cls, data, source=source)


def load_run_config(path: str | Path | None, **overrides: Any) -> RunConfig:
    """Read a run config YAML (``None``: the defaults) and apply keyword overrides."""
    data: dict[str, Any] = {}
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise ValueError(f"{path}: no such run config")
        loaded = yaml.safe_load(path.read_text()) or {}
        if not isinstance(loaded, dict):
            raise ValueError(f"{path}: a run config is a mapping, got {type(loaded).__name__}")
        data.update(loaded)
    data.update({k: v for k, v in overrides.items() if v is not None})
    return RunConfig.from_dict(data, source=str(path or "run config"))
