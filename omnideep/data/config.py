"""The split config: dataset size and seeds plus the world's and the simulator's sections.

A split YAML (``configs/data/<split>.yaml``) has the dataset fields of :class:`DatasetConfig`
at the top level and three sections handed to the other modules' configs::

    name: train            # the split; also salts every seed (see below)
    seed: 0
    frames: 8192           # total frames
    num_buildings: 64
    shard_size: 128
    styles: [...]          # appearance styles the buildings draw from (sim/appearance.py)
    building: {...}        # omnideep.sim.building.BuildingConfig
    rig: {...}             # omnideep.sim.simulator.RigConfig (cameras, sensors, noise)
    trajectory: {...}      # omnideep.sim.simulator.TrajectoryConfig (num_frames: frames
                           # per sequence; the last sequence may be shorter)

Every section rejects unknown keys with an error naming the key and the file.

**Seeds.** Every random number of a split derives from ``(seed, split tag)`` through
:class:`numpy.random.SeedSequence`, the split tag being the CRC-32 of ``name``, so two splits
never share a building even with equal ``seed`` (:func:`building_seed`). Sequence ``s`` in
building ``k`` has the root ``SeedSequence([seed, tag, 2, k, s])`` (:func:`sequence_seed`),
whose fixed children the simulator draws the trajectory, odometry step ``f`` and frame
``f``'s sensor noise from: a frame's randomness is a function of ``(seed, split, building,
sequence, frame)`` alone, so any shard regenerates by itself, byte-identical to a full run.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from omnideep.config import config_from_dict, config_to_dict
from omnideep.sim.appearance import STYLES
from omnideep.sim.building import BuildingConfig
from omnideep.sim.simulator import RigConfig, TrajectoryConfig

__all__ = [
    "DatasetConfig",
    "load_config",
    "split_tag",
    "building_seed",
    "sequence_seed",
]

# Purpose tags: keep the seed streams of building layouts and of sequences apart.
_BUILDING, _SEQUENCE = 1, 2


@dataclass(frozen=True)
class DatasetConfig:
    """One split of simulated data.

    Attributes:
        name: split name (``tiny``, ``train``, ``val``, ``test``, ``shift``); salts the seeds.
        seed: base seed (``omnideep generate --seed`` overrides it).
        frames: total number of frames (``--frames`` overrides it); sequences are
            ``trajectory.num_frames`` long, the last one may be shorter.
        num_buildings: distinct buildings; sequence ``s`` runs in building
            ``s % num_buildings``.
        shard_size: frames per shard; the last shard may be shorter.
        styles: appearance styles; building ``k`` gets ``styles[k % len(styles)]``.
        building: the world generator's config.
        rig: the robot and its sensors.
        trajectory: how sequences move.
    """

    name: str
    seed: int = 0
    frames: int = 16
    num_buildings: int = 1
    shard_size: int = 8
    styles: tuple[str, ...] = ()
    building: BuildingConfig = field(default_factory=BuildingConfig)
    rig: RigConfig = field(default_factory=RigConfig)
    trajectory: TrajectoryConfig = field(default_factory=TrajectoryConfig)

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("-", "_").isidentifier():
            raise ValueError(f"DatasetConfig.name must be a simple name like 'train', got {self.name!r}")
        for key in ("frames", "num_buildings", "shard_size"):
            if getattr(self, key) < 1:
                raise ValueError(f"DatasetConfig.{key} must be >= 1, got {getattr(self, key)}")
        if self.seed < 0:
            raise ValueError(f"DatasetConfig.seed must be >= 0, got {self.seed}")
        if not self.styles:
            raise ValueError("DatasetConfig.styles must name at least one appearance style")
        unknown = [s for s in self.styles if s not in STYLES]
        if unknown:
            raise ValueError(f"DatasetConfig.styles: unknown style(s) {unknown} (known: {list(STYLES)})")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any], *, source: str = "dataset config") -> DatasetConfig:
        """Build from a mapping; an unknown key (at any level) raises naming it."""
        return config_from_dict(cls, data, source=source)

    def to_dict(self) -> dict[str, Any]:
        """A JSON/YAML-ready dict that :meth:`from_dict` reads back."""
        return config_to_dict(self)

    def with_overrides(self, *, seed: int | None = None, frames: int | None = None) -> DatasetConfig:
        """A copy with ``seed`` and/or ``frames`` replaced (``None`` keeps the config's)."""
        changes: dict[str, int] = {}
        if seed is not None:
            changes["seed"] = int(seed)
        if frames is not None:
            changes["frames"] = int(frames)
        return replace(self, **changes) if changes else self

    @property
    def frames_per_sequence(self) -> int:
        return self.trajectory.num_frames

    @property
    def num_sequences(self) -> int:
        return -(-self.frames // self.frames_per_sequence)

    @property
    def num_shards(self) -> int:
        return -(-self.frames // self.shard_size)


def load_config(path: str | Path) -> DatasetConfig:
    """Read a split YAML (``yaml.safe_load``); errors name the file and the offending key."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except FileNotFoundError as e:
        raise FileNotFoundError(f"{path}: config file not found") from e
    except yaml.YAMLError as e:
        raise ValueError(f"{path}: not valid YAML ({e})") from e
    if not isinstance(data, Mapping):
        raise ValueError(f"{path}: expected a mapping at the top level, got {type(data).__name__}")
    return DatasetConfig.from_dict(data, source=str(path))


def split_tag(name: str) -> int:
    """The 32-bit tag of a split name that salts its seeds (CRC-32 of the UTF-8 name)."""
    return zlib.crc32(name.encode("utf-8"))


def building_seed(config: DatasetConfig, building: int) -> int:
    """The generator seed of building ``building`` of the split (a 32-bit int)."""
    ss = np.random.SeedSequence([config.seed, split_tag(config.name), _BUILDING, building])
    return int(ss.generate_state(1, dtype=np.uint32)[0])


def sequence_seed(config: DatasetConfig, building: int, sequence: int) -> np.random.SeedSequence:
    """The root seed of sequence ``sequence`` (in building ``building``) for the simulator."""
    return np.random.SeedSequence([config.seed, split_tag(config.name), _SEQUENCE, building, sequence])
