"""The dataset folder layout, its JSON manifest, and how sharded runs combine.

Layout of a dataset folder ``DIR`` (one split)::

    DIR/manifest.json                the dataset: generator, config, seeds, camera, rig,
                                     buildings, sequences, every planned shard, checksum
    DIR/shards/shard-00003.npz       frames [3 * shard_size, 4 * shard_size) (omnideep.data.shards)
    DIR/shards/shard-00003.json      that shard's entry: frames, sha256, bytes, dims, ...
    DIR/buildings/building-0001.npz  floor-plan rasters of building 1 (place_map, free_map, ...)
    DIR/buildings/building-0001.json that building's entry: seed, style, map origin, sha256, ...

A shard counts as complete when its entry exists and the shard file's SHA-256 equals the
entry's; the entry is written (atomically) only after the shard itself, so a crash leaves a
shard that will be regenerated, never a wrong one. Entries carry the digest of the config
that made them; a folder holding another config's shards is refused.

**Combining runs on N machines.** Shards are planned from the config alone, and shard ``s``
belongs to the run with ``s % num_shards == shard_index``. Each run writes its shards, their
entries and the buildings those shards use, then rewrites ``manifest.json`` from the config
and *every* entry present in ``DIR``: ``complete`` is true (and ``missing_shards`` empty)
only once every planned shard is there. So:

* on a shared file system, point all N jobs at one ``DIR``; whichever finishes last writes
  the complete manifest;
* on separate disks, copy every machine's ``shards/`` and ``buildings/`` into one ``DIR``
  (file names never collide unless their contents are identical) and run the same
  ``omnideep generate --config C --out DIR`` once more: it verifies every checksum, skips
  what is complete, generates whatever is still missing and writes the complete manifest.

Rerunning is always safe, and the manifest holds no time stamps or host names, so a merged
dataset's manifest and shards are byte-identical to a single machine's run.
The dataset ``checksum`` (:func:`dataset_checksum`) is the SHA-256 of the shards' content
digests in shard order: equal for any two folders whose shard bytes are equal, and also
across machines whose zlib builds compress the same arrays to different bytes.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.io import atomic_write_text, sha256_bytes

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "MANIFEST_NAME",
    "ManifestError",
    "ShardEntry",
    "BuildingEntry",
    "canonical_json",
    "digest",
    "shard_path",
    "shard_entry_path",
    "building_path",
    "building_entry_path",
    "write_entry",
    "read_shard_entry",
    "read_building_entry",
    "present_shard_entries",
    "present_building_entries",
    "dataset_checksum",
    "write_manifest",
    "read_manifest",
    "FloorPlan",
    "read_floor_plan",
]

FORMAT = "omnideep-dataset"
FORMAT_VERSION = 1
MANIFEST_NAME = "manifest.json"
SHARD_DIR = "shards"
BUILDING_DIR = "buildings"


class ManifestError(ValueError):
    """A manifest or entry file is missing, unparseable or inconsistent (the message names it)."""


def canonical_json(obj: Any) -> str:
    """JSON with sorted keys and fixed separators: equal objects give equal text."""
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)


def digest(obj: Any) -> str:
    """Hex SHA-256 of :func:`canonical_json` of ``obj``."""
    return sha256_bytes(canonical_json(obj).encode("utf-8"))


def shard_name(index: int) -> str:
    return f"shard-{index:05d}"


def building_name(index: int) -> str:
    return f"building-{index:04d}"


def shard_path(root: Path, index: int) -> Path:
    """``root/shards/shard-NNNNN.npz``."""
    return Path(root) / SHARD_DIR / f"{shard_name(index)}.npz"


def shard_entry_path(root: Path, index: int) -> Path:
    """``root/shards/shard-NNNNN.json``."""
    return Path(root) / SHARD_DIR / f"{shard_name(index)}.json"


def building_path(root: Path, index: int) -> Path:
    """``root/buildings/building-NNNN.npz``."""
    return Path(root) / BUILDING_DIR / f"{building_name(index)}.npz"


def building_entry_path(root: Path, index: int) -> Path:
    """``root/buildings/building-NNNN.json``."""
    return Path(root) / BUILDING_DIR / f"{building_name(index)}.json"


@dataclass(frozen=True)
class ShardEntry:
    """What one written shard holds.

    Attributes:
        index: shard number.
        file: path relative to the dataset folder.
        frames: number of frames.
        first_frame: dataset-wide number of its first frame.
        sha256: hex SHA-256 of the shard file.
        content_sha256: its content digest (:func:`omnideep.data.shards.content_digest`).
        bytes: file size.
        dims: symbolic dims of :data:`omnideep.data.shards.FIELD_SPECS` (``H, W, h, w``).
        extra: ``Frame.extra`` names -> ``[dtype, per-frame shape]``.
        sequences: dataset sequence numbers it covers (ascending).
        buildings: building numbers it covers (ascending).
        config_digest: :func:`digest` of the config that made it.
    """

    index: int
    file: str
    frames: int
    first_frame: int
    sha256: str
    content_sha256: str
    bytes: int
    dims: dict[str, int]
    extra: dict[str, list]
    sequences: list[int]
    buildings: list[int]
    config_digest: str


@dataclass(frozen=True)
class BuildingEntry:
    """One building's floor plan file and metadata.

    Attributes:
        index: building number in the split.
        file: path relative to the dataset folder.
        sha256: hex SHA-256 of the file.
        seed: the building's generator seed.
        style: its appearance style.
        map_origin: world ``(x0, y0)`` of the rasters' lower-left corner, metres.
        map_resolution: metres per cell.
        map_shape: ``(rows, cols)`` of ``place_map`` / ``free_map``.
        ceiling_height: metres.
        num_doors: doors in the building.
        config_digest: :func:`digest` of the config that made it.
        info: further metadata of the building (free-form, JSON).
    """

    index: int
    file: str
    sha256: str
    seed: int
    style: str
    map_origin: list[float]
    map_resolution: float
    map_shape: list[int]
    ceiling_height: float
    num_doors: int
    config_digest: str
    info: dict[str, Any] = field(default_factory=dict)


def write_entry(path: Path, entry: ShardEntry | BuildingEntry) -> None:
    """Write an entry as JSON, atomically."""
    atomic_write_text(Path(path), json.dumps(asdict(entry), indent=2, sort_keys=True) + "\n")


def _read_json(path: Path) -> Any:
    try:
        return json.loads(Path(path).read_text())
    except FileNotFoundError as e:
        raise ManifestError(f"{path}: file is missing") from e
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise ManifestError(f"{path}: not valid JSON ({e})") from e


def _entry_from_json(cls: type, path: Path) -> Any:
    data = _read_json(path)
    names = {f.name for f in fields(cls)}
    required = {f.name for f in fields(cls) if f.name != "info"}
    if not isinstance(data, dict) or not required <= set(data) or not set(data) <= names:
        got = sorted(data) if isinstance(data, dict) else type(data).__name__
        raise ManifestError(f"{path}: expected the fields {sorted(names)}, got {got}")
    return cls(**data)


def read_shard_entry(root: Path, index: int) -> ShardEntry:
    """The entry of shard ``index``; :class:`ManifestError` naming the file if absent or bad."""
    return _entry_from_json(ShardEntry, shard_entry_path(root, index))


def read_building_entry(root: Path, index: int) -> BuildingEntry:
    """The entry of building ``index``; :class:`ManifestError` naming the file if absent or bad."""
    return _entry_from_json(BuildingEntry, building_entry_path(root, index))


def _present(root: Path, count: int, reader: Any, path_of: Any, digest_: str) -> dict[int, Any]:
    out = {}
    for i in range(count):
        if not path_of(root, i).is_file():
            continue
        try:
            entry = reader(root, i)
        except ManifestError:
            continue  # an unreadable entry counts as absent: its item is regenerated
        if entry.config_digest == digest_:
            out[i] = entry
    return out


def present_shard_entries(root: Path, num_shards: int, config_digest: str) -> dict[int, ShardEntry]:
    """Readable shard entries of this config in ``root`` (the shard files are not checked)."""
    return _present(root, num_shards, read_shard_entry, shard_entry_path, config_digest)


def present_building_entries(root: Path, num_buildings: int, config_digest: str) -> dict[int, BuildingEntry]:
    """Readable building entries of this config in ``root`` (the files are not checked)."""
    return _present(root, num_buildings, read_building_entry, building_entry_path, config_digest)


def dataset_checksum(shard_digests: list[str]) -> str:
    """Hex SHA-256 over the shards' content digests in shard order."""
    return sha256_bytes("\n".join(shard_digests).encode("ascii"))


def write_manifest(root: Path, manifest: dict[str, Any]) -> Path:
    """Write ``root/manifest.json`` atomically (sorted keys, so equal content gives equal bytes)."""
    path = Path(root) / MANIFEST_NAME
    atomic_write_text(path, json.dumps(manifest, indent=2, sort_keys=True, allow_nan=False) + "\n")
    return path


#: Keys every manifest has.
MANIFEST_KEYS = (
    "format",
    "format_version",
    "generator",
    "split",
    "seed",
    "config",
    "config_digest",
    "counts",
    "fields",
    "camera",
    "rig",
    "seeding",
    "buildings",
    "sequences",
    "shards",
    "complete",
    "missing_shards",
    "checksum",
)


def read_manifest(root: Path) -> dict[str, Any]:
    """Read and check ``root/manifest.json``.

    Raises:
        ManifestError: naming the file when it is missing, not JSON, of another format or
            version, or lacks a key.
    """
    path = Path(root) / MANIFEST_NAME
    data = _read_json(path)
    if not isinstance(data, dict):
        raise ManifestError(f"{path}: expected a JSON object, got {type(data).__name__}")
    if data.get("format") != FORMAT:
        raise ManifestError(f"{path}: 'format' must be {FORMAT!r}, got {data.get('format')!r}")
    if data.get("format_version") != FORMAT_VERSION:
        raise ManifestError(
            f"{path}: 'format_version' {data.get('format_version')!r} is not supported (expected {FORMAT_VERSION})"
        )
    missing = [k for k in MANIFEST_KEYS if k not in data]
    if missing:
        raise ManifestError(f"{path}: missing key(s) {missing}")
    for key, row_keys in _ROW_KEYS.items():
        rows = data[key]
        if not isinstance(rows, list):
            raise ManifestError(f"{path}: {key!r} must be a list, got {type(rows).__name__}")
        for i, row in enumerate(rows):
            lacking = [k for k in row_keys if not isinstance(row, dict) or k not in row]
            if lacking:
                raise ManifestError(f"{path}: {key}[{i}] lacks {lacking}")
    return data


#: Keys every row of the manifest's lists has.
_ROW_KEYS = {
    "shards": ("index", "file", "first_frame", "frames", "sha256", "content_sha256"),
    "buildings": ("index", "file", "seed", "style", "sha256"),
    "sequences": ("index", "building", "first_frame", "frames"),
}


@dataclass(frozen=True)
class FloorPlan:
    """A building's top-down rasters as stored in ``buildings/building-NNNN.npz``.

    Attributes:
        place_map: ``(rows, cols)`` uint8 :data:`omnideep.classes.PLACE` ids, 255 outside;
            row ``j`` counts from the bottom (``y`` grows with ``j``), docs/CONVENTIONS.md.
        free_map: ``(rows, cols)`` bool, floor free of walls, doors and furniture.
        origin: world ``(x0, y0)`` of the lower-left corner, metres.
        resolution: metres per cell.
        doors: ``(K, 7)`` float32 door rows at generation time (as ``Frame.doors``).
        waypoints: ``(P, 3)`` float32 ``(x, y, place_id)``.
        lights: ``(L, 4)`` float32 ``(x, y, z, intensity)``.
    """

    place_map: np.ndarray
    free_map: np.ndarray
    origin: tuple[float, float]
    resolution: float
    doors: np.ndarray
    waypoints: np.ndarray
    lights: np.ndarray

    def arrays(self) -> dict[str, np.ndarray]:
        """The stored entries, in file order."""
        return {
            "place_map": np.asarray(self.place_map, np.uint8),
            "free_map": np.asarray(self.free_map, np.bool_),
            "map_origin": np.asarray(self.origin, np.float64),
            "map_resolution": np.asarray(self.resolution, np.float64),
            "doors": np.asarray(self.doors, np.float32).reshape(-1, 7),
            "waypoints": np.asarray(self.waypoints, np.float32).reshape(-1, 3),
            "lights": np.asarray(self.lights, np.float32).reshape(-1, 4),
        }

    @classmethod
    def from_building(cls, building: Any) -> FloorPlan:
        """The floor plan of an ``omnideep.sim.building.Building``."""
        return cls(
            place_map=np.asarray(building.place_map, np.uint8),
            free_map=np.asarray(building.free_map, np.bool_),
            origin=(float(building.map_origin[0]), float(building.map_origin[1])),
            resolution=float(building.map_resolution),
            doors=np.asarray(building.doors, np.float32).reshape(-1, 7),
            waypoints=np.asarray(building.waypoints, np.float32).reshape(-1, 3),
            lights=np.asarray(building.lights, np.float32).reshape(-1, 4),
        )

    @classmethod
    def from_arrays(cls, arrays: dict[str, np.ndarray], *, source: str) -> FloorPlan:
        """Inverse of :meth:`arrays`; raises :class:`ManifestError` naming ``source`` if malformed."""
        want = ("place_map", "free_map", "map_origin", "map_resolution", "doors", "waypoints", "lights")
        missing = [k for k in want if k not in arrays]
        if missing:
            raise ManifestError(f"{source}: missing entries {missing}")
        pm, fm = arrays["place_map"], arrays["free_map"]
        if pm.dtype != np.uint8 or pm.ndim != 2 or fm.dtype != np.bool_ or fm.shape != pm.shape:
            raise ManifestError(
                f"{source}: place_map must be uint8 (rows, cols) and free_map bool of the same shape, "
                f"got {pm.dtype}{pm.shape} and {fm.dtype}{fm.shape}"
            )
        x0, y0 = (float(v) for v in arrays["map_origin"])
        return cls(pm, fm, (x0, y0), float(arrays["map_resolution"]), arrays["doors"], arrays["waypoints"], arrays["lights"])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the rasters, world metres (for ``imshow``)."""
        rows, cols = self.place_map.shape
        x0, y0 = self.origin
        return (x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution)


def read_floor_plan(path: Path) -> FloorPlan:
    """The floor plan at ``path``; errors name the file."""
    from omnideep.data.shards import ShardError, read_npz

    try:
        arrays, _ = read_npz(Path(path))
    except ShardError as e:
        raise ManifestError(str(e)) from e
    return FloorPlan.from_arrays(arrays, source=str(path))
