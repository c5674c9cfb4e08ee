"""Generate a split: plan shards from the config, simulate the missing ones, write the manifest.

Steps of :func:`generate_dataset`:

1. **plan** (:func:`plan_dataset`, from the config alone): ``frames`` frames in sequences of
   ``trajectory.num_frames`` (the last one shorter), sequence ``s`` in building
   ``s % num_buildings``; shard ``i`` holds dataset frames ``[i * shard_size, (i + 1) *
   shard_size)`` and may cut a sequence;
2. **select**: this run owns the shards with ``i % num_shards == shard_index``; a shard whose
   entry and file agree (SHA-256) is skipped, so an interrupted run resumes where it stopped;
3. **simulate**: buildings are generated from :func:`~omnideep.data.config.building_seed`,
   frames as :func:`~omnideep.sim.simulator.simulate_sequence` makes them from each
   sequence's :func:`~omnideep.data.config.sequence_seed`; each shard is written atomically,
   then its entry (and once per building its floor plan and entry);
4. **manifest**: ``manifest.json`` is rewritten from the config and every entry present, so
   runs on several machines combine (see :mod:`omnideep.data.manifest`).

A shard that starts inside a sequence replays only that sequence's trajectory and odometry
chain (no rendering) before rendering its own frames.
"""

from __future__ import annotations

import importlib.metadata
import time
from collections import OrderedDict
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.data.config import DatasetConfig, building_seed, sequence_seed, split_tag
from omnideep.data.manifest import (
    FORMAT,
    FORMAT_VERSION,
    MANIFEST_NAME,
    BuildingEntry,
    FloorPlan,
    ManifestError,
    ShardEntry,
    building_entry_path,
    building_path,
    dataset_checksum,
    digest,
    present_building_entries,
    present_shard_entries,
    read_building_entry,
    read_manifest,
    read_shard_entry,
    shard_entry_path,
    shard_name,
    shard_path,
    write_entry,
    write_manifest,
)
from omnideep.data.shards import FIELD_SPECS, encode_npz, write_shard
from omnideep.frame import Frame
from omnideep.io import atomic_write_bytes, sha256_bytes, sha256_file

__all__ = [
    "SequencePlan",
    "ShardPlan",
    "DatasetPlan",
    "GenerateResult",
    "SplitWorld",
    "plan_dataset",
    "config_digest",
    "owned_shards",
    "generate_dataset",
    "build_manifest",
    "generator_info",
]


@dataclass(frozen=True)
class SequencePlan:
    """Sequence ``index`` runs in ``building`` and holds dataset frames
    ``first_frame .. first_frame + frames``."""

    index: int
    building: int
    first_frame: int
    frames: int


@dataclass(frozen=True)
class ShardPlan:
    """Shard ``index``: dataset frames ``first_frame .. first_frame + frames``, made of
    ``spans`` ``(sequence, start, stop)`` (frame indices within each sequence)."""

    index: int
    first_frame: int
    frames: int
    spans: tuple[tuple[int, int, int], ...]

    @property
    def sequences(self) -> list[int]:
        return [s for s, _, _ in self.spans]


@dataclass(frozen=True)
class DatasetPlan:
    """Everything about a split that follows from its config, before simulating anything."""

    config: DatasetConfig
    sequences: tuple[SequencePlan, ...]
    shards: tuple[ShardPlan, ...]
    digest: str

    @property
    def buildings(self) -> list[int]:
        """Buildings that at least one sequence uses (ascending)."""
        return sorted({s.building for s in self.sequences})

    def shard_buildings(self, shard: int) -> list[int]:
        return sorted({self.sequences[s].building for s in self.shards[shard].sequences})


def generator_info() -> dict[str, str]:
    """The generator's name and the versions its output depends on."""
    import numba
    import open3d

    def version(dist: str) -> str:
        try:
            return importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            return "unknown"

    return {
        "name": "omnideep generate",
        "version": version("omnideep"),
        "numpy": np.__version__,
        "open3d": open3d.__version__,
        "numba": numba.__version__,  # the shading kernels' libm
    }


def config_digest(config: DatasetConfig) -> str:
    """Digest of what determines a split's bytes: the config, the format and the generator version."""
    return digest({"config": config.to_dict(), "format_version": FORMAT_VERSION, "generator": generator_info()["version"]})


def plan_dataset(config: DatasetConfig) -> DatasetPlan:
    """Sequences and shards of ``config`` (see the module docstring, step 1)."""
    fps, total = config.frames_per_sequence, config.frames
    sequences = tuple(
        SequencePlan(s, s % config.num_buildings, s * fps, min(fps, total - s * fps))
        for s in range(config.num_sequences)
    )
    shards = []
    for i in range(config.num_shards):
        lo, hi = i * config.shard_size, min((i + 1) * config.shard_size, total)
        spans = []
        for s in range(lo // fps, (hi - 1) // fps + 1):
            seq = sequences[s]
            start = max(lo, seq.first_frame) - seq.first_frame
            stop = min(hi, seq.first_frame + seq.frames) - seq.first_frame
            spans.append((s, start, stop))
        shards.append(ShardPlan(i, lo, hi - lo, tuple(spans)))
    return DatasetPlan(config, sequences, tuple(shards), config_digest(config))


def owned_shards(total: int, shard_index: int, num_shards: int) -> list[int]:
    """Shards ``i < total`` with ``i % num_shards == shard_index``."""
    if num_shards < 1 or not 0 <= shard_index < num_shards:
        raise ValueError(f"need 0 <= shard_index < num_shards, got --shard-index {shard_index} --num-shards {num_shards}")
    return list(range(shard_index, total, num_shards))


class SplitWorld:
    """The buildings of a split and their simulators, built on demand and cached.

    Args:
        config: the split.
        nthreads: ray-casting threads (0 = all cores).
        cache: buildings (and sequence trajectories) kept in memory at once.
    """

    def __init__(self, config: DatasetConfig, *, nthreads: int = 0, cache: int = 2) -> None:
        self.config = config
        self.nthreads = nthreads
        self._cache: OrderedDict[int, tuple[Any, Any]] = OrderedDict()
        self._size = cache
        self._sequences: OrderedDict[int, tuple[Any, np.ndarray]] = OrderedDict()

    def style(self, building: int) -> str:
        return self.config.styles[building % len(self.config.styles)]

    def _get(self, building: int) -> tuple[Any, Any]:
        if building in self._cache:
            self._cache.move_to_end(building)
            return self._cache[building]
        from omnideep.sim.building import generate_building
        from omnideep.sim.simulator import Simulator

        b = generate_building(self.config.building, seed=building_seed(self.config, building), style=self.style(building))
        entry = (b, Simulator(b, self.config.rig, nthreads=self.nthreads))
        self._cache[building] = entry
        while len(self._cache) > self._size:
            self._cache.popitem(last=False)
        return entry

    def building(self, building: int) -> Any:
        """The generated ``Building`` number ``building``."""
        return self._get(building)[0]

    def _sequence(self, sequence: SequencePlan) -> tuple[Any, np.ndarray]:
        """Trajectory and odometry of ``sequence`` (the last ``cache`` ones are kept)."""
        from omnideep.sim.simulator import sequence_odometry, sequence_trajectory

        if sequence.index in self._sequences:
            self._sequences.move_to_end(sequence.index)
            return self._sequences[sequence.index]
        root = sequence_seed(self.config, sequence.building, sequence.index)
        tr = sequence_trajectory(self.building(sequence.building), self.config.trajectory, seed=root)
        if len(tr) < sequence.frames:
            raise RuntimeError(
                f"sequence {sequence.index}: the trajectory has {len(tr)} frames, the plan needs "
                f"{sequence.frames} (trajectory.num_frames={self.config.trajectory.num_frames})"
            )
        self._sequences[sequence.index] = (tr, sequence_odometry(tr, self.config.rig.odometry, seed=root))
        while len(self._sequences) > self._size:
            self._sequences.popitem(last=False)
        return self._sequences[sequence.index]

    def trajectory(self, sequence: SequencePlan) -> Any:
        """The ``Trajectory`` (poses, times) of ``sequence``; cheap next to rendering it."""
        return self._sequence(sequence)[0]

    def frames(self, sequence: SequencePlan, start: int, stop: int) -> Iterator[Frame]:
        """Frames ``start .. stop`` of ``sequence``, each with ``extra["building"]``.

        The frames of :func:`omnideep.sim.simulator.simulate_sequence` for the sequence's
        root seed, rendered alone: the trajectory and the odometry chain are replayed (no
        rendering), then only the asked frames are rendered, each from its own seed.
        """
        from omnideep.sim.simulator import frame_rng

        trajectory, odometry = self._sequence(sequence)
        _, sim = self._get(sequence.building)
        root = sequence_seed(self.config, sequence.building, sequence.index)
        for k in range(start, stop):
            frame = sim.render(
                trajectory.poses[k],
                odometry=odometry[k],
                time=float(trajectory.times[k]),
                index=k,
                sequence=sequence.index,
                rng=frame_rng(root, k),
            )
            frame.extra["building"] = np.int32(sequence.building)
            yield frame


@dataclass
class GenerateResult:
    """What one :func:`generate_dataset` run did."""

    root: Path
    planned: int
    owned: list[int]
    written: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    complete: bool = False
    frames_written: int = 0
    seconds: float = 0.0


def _shard_complete(root: Path, plan: DatasetPlan, index: int) -> bool:
    if not shard_entry_path(root, index).is_file() or not shard_path(root, index).is_file():
        return False
    try:
        entry = read_shard_entry(root, index)
    except ManifestError:
        return False
    return entry.config_digest == plan.digest and sha256_file(shard_path(root, index)) == entry.sha256


def _building_complete(root: Path, plan: DatasetPlan, index: int) -> bool:
    if not building_entry_path(root, index).is_file() or not building_path(root, index).is_file():
        return False
    try:
        entry = read_building_entry(root, index)
    except ManifestError:
        return False
    return entry.config_digest == plan.digest and sha256_file(building_path(root, index)) == entry.sha256


def _check_same_config(root: Path, plan: DatasetPlan) -> None:
    """Refuse a folder that holds another config's dataset."""
    if (root / MANIFEST_NAME).is_file():
        try:
            other = read_manifest(root)["config_digest"]
        except ManifestError:
            other = None  # unreadable: it is rewritten at the end
        if other is not None and other != plan.digest:
            raise ValueError(
                f"{root / MANIFEST_NAME}: the folder holds a dataset of another config or generator "
                f"version (digest {other[:12]}, this run {plan.digest[:12]}); use another --out"
            )
    for i in range(len(plan.shards)):
        if shard_entry_path(root, i).is_file():
            try:
                entry = read_shard_entry(root, i)
            except ManifestError:
                continue
            if entry.config_digest != plan.digest:
                raise ValueError(f"{shard_entry_path(root, i)}: written by another config; use another --out")


def _write_building(root: Path, plan: DatasetPlan, index: int, building: Any, style: str) -> None:
    fp = FloorPlan.from_building(building)
    data, _ = encode_npz(fp.arrays())
    atomic_write_bytes(building_path(root, index), data)
    x0, x1, y0, y1 = fp.extent
    entry = BuildingEntry(
        index=index,
        file=str(building_path(root, index).relative_to(root)),
        sha256=sha256_bytes(data),
        seed=int(building.seed),
        style=style,
        map_origin=[fp.origin[0], fp.origin[1]],
        map_resolution=fp.resolution,
        map_shape=list(fp.place_map.shape),
        ceiling_height=float(building.ceiling_height),
        num_doors=int(len(np.asarray(building.doors).reshape(-1, 7))),
        config_digest=plan.digest,
        info={
            "extent_m": [x1 - x0, y1 - y0],
            "num_waypoints": int(len(fp.waypoints)),
            "num_lights": int(len(fp.lights)),
            "num_triangles": int(sum(len(p.triangles) for p in building.parts)),
        },
    )
    write_entry(building_entry_path(root, index), entry)


def _fields(entry: ShardEntry | None) -> dict[str, Any]:
    if entry is None:
        return {}
    out: dict[str, Any] = {}
    for name, spec in FIELD_SPECS.items():
        shape = [entry.dims.get(d, d) if isinstance(d, str) else d for d in spec.shape]
        out[name] = {"dtype": str(spec.dtype), "shape": shape}
    for name, (dtype, shape) in sorted(entry.extra.items()):
        out["extra." + name] = {"dtype": dtype, "shape": list(shape)}
    return out


def _rig_description(config: DatasetConfig) -> dict[str, Any]:
    """The rig with the derived camera data a consumer needs (intrinsics, extrinsics)."""
    from omnideep.sim.rangecam import range_camera_rotation

    rig = config.rig
    fx, fy, cx, cy = rig.rangecam.intrinsics
    return {
        **rig.to_dict(),
        "rangecam_intrinsics": {"fx": fx, "fy": fy, "cx": cx, "cy": cy, "width": rig.rangecam.width, "height": rig.rangecam.height},
        "rangecam_extrinsics": {
            "position_robot_m": list(rig.rangecam.position),
            "R_robot_from_camera": np.asarray(range_camera_rotation(rig.rangecam.tilt_deg)).tolist(),
        },
    }


def build_manifest(plan: DatasetPlan, root: Path) -> dict[str, Any]:
    """The manifest of ``root`` from ``plan`` and the entries present (deterministic)."""
    config = plan.config
    shards = present_shard_entries(root, len(plan.shards), plan.digest)
    buildings = present_building_entries(root, config.num_buildings, plan.digest)
    shard_rows, missing = [], []
    for s in plan.shards:
        e = shards.get(s.index)
        if e is None:
            missing.append(shard_name(s.index))
        shard_rows.append(
            {
                "index": s.index,
                "file": str(shard_path(root, s.index).relative_to(root)),
                "first_frame": s.first_frame,
                "frames": s.frames,
                "sequences": s.sequences,
                "sha256": e.sha256 if e else None,
                "content_sha256": e.content_sha256 if e else None,
                "bytes": e.bytes if e else None,
            }
        )
    building_rows = []
    for k in plan.buildings:
        e = buildings.get(k)
        row = {"index": k, "seed": building_seed(config, k), "style": config.styles[k % len(config.styles)],
               "file": str(building_path(root, k).relative_to(root)), "sha256": None}
        if e is not None:
            row.update({key: v for key, v in asdict(e).items() if key not in ("index", "config_digest")})
        building_rows.append(row)
    complete = not missing and all(r["sha256"] for r in building_rows)
    first = shards[min(shards)] if shards else None
    return {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "generator": generator_info(),
        "split": config.name,
        "seed": config.seed,
        "config": config.to_dict(),
        "config_digest": plan.digest,
        "counts": {
            "frames": config.frames,
            "shards": len(plan.shards),
            "sequences": len(plan.sequences),
            "buildings": len(plan.buildings),
            "shard_size": config.shard_size,
            "frames_per_sequence": config.frames_per_sequence,
            "frames_present": sum(e.frames for e in shards.values()),
            "shards_present": len(shards),
        },
        "fields": _fields(first),
        "camera": config.rig.camera.to_dict(),
        "rig": _rig_description(config),
        "seeding": {
            "split_tag": split_tag(config.name),
            "scheme": "building k: generate_building(seed=building_seed = SeedSequence([seed, split_tag, 1, k])"
            ".generate_state(1)[0]); sequence s in building k: root SeedSequence([seed, split_tag, 2, k, s]), "
            "trajectory, odometry step f and frame f's noise from its fixed children "
            "(omnideep.data.config, omnideep.sim.simulator)",
        },
        "buildings": building_rows,
        "sequences": [asdict(s) for s in plan.sequences],
        "shards": shard_rows,
        "complete": complete,
        "missing_shards": missing,
        "checksum": dataset_checksum([r["content_sha256"] for r in shard_rows]) if not missing else None,
    }




def generate_dataset(
    config: DatasetConfig,
    out: Path,
    *,
    shard_index: int = 0,
    num_shards: int = 1,
    nthreads: int = 0,
    progress: bool = False,
    world: SplitWorld | None = None,
) -> GenerateResult:
    """Write the shards of ``config`` owned by this run into ``out`` and rewrite its manifest.

    Args:
        config: the split (with any ``--seed``/``--frames`` override applied).
        out: the dataset folder (created if missing).
        shard_index, num_shards: this run's share of the shards (``i % num_shards == shard_index``).
        nthreads: ray-casting threads (0 = all cores).
        progress: show a progress bar on stderr.
        world: a prepared :class:`SplitWorld` (built from ``config`` if ``None``).

    Returns:
        A :class:`GenerateResult`; ``complete`` tells whether the folder now holds every shard.

    Raises:
        ValueError: bad ``shard_index``/``num_shards``, or ``out`` holds another config's data.
    """
    t0 = time.perf_counter()
    root = Path(out)
    plan = plan_dataset(config)
    owned = owned_shards(len(plan.shards), shard_index, num_shards)
    root.mkdir(parents=True, exist_ok=True)
    _check_same_config(root, plan)
    result = GenerateResult(root=root, planned=len(plan.shards), owned=owned)
    todo = [i for i in owned if not _shard_complete(root, plan, i)]
    result.skipped = [i for i in owned if i not in todo]
    needed_buildings = sorted({b for i in owned for b in plan.shard_buildings(i)})
    missing_buildings = [b for b in needed_buildings if not _building_complete(root, plan, b)]
    world = world or SplitWorld(config, nthreads=nthreads)

    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    bar = Progress(
        TextColumn(f"[bold]{config.name}[/bold] {{task.description}}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("frames"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        disable=not progress,
    )
    with bar:
        task = bar.add_task("", total=sum(plan.shards[i].frames for i in todo))
        for b in missing_buildings:
            bar.update(task, description=f"building {b}")
            _write_building(root, plan, b, world.building(b), world.style(b))
        for i in todo:
            shard = plan.shards[i]
            bar.update(task, description=shard_name(i))
            frames: list[Frame] = []
            for seq_index, start, stop in shard.spans:
                for frame in world.frames(plan.sequences[seq_index], start, stop):
                    frames.append(frame)
                    bar.advance(task)
            info = write_shard(shard_path(root, i), frames)
            arrays0 = frames[0]
            dims = {"H": int(arrays0.omni_rgb.shape[0]), "W": int(arrays0.omni_rgb.shape[1]),
                    "h": int(arrays0.rangecam_depth.shape[0]), "w": int(arrays0.rangecam_depth.shape[1])}
            extra = {k: [str(np.asarray(v).dtype), list(np.asarray(v).shape)] for k, v in sorted(arrays0.extra.items())}
            write_entry(
                shard_entry_path(root, i),
                ShardEntry(
                    index=i,
                    file=str(shard_path(root, i).relative_to(root)),
                    frames=info.frames,
                    first_frame=shard.first_frame,
                    sha256=info.sha256,
                    content_sha256=info.content_sha256,
                    bytes=info.bytes,
                    dims=dims,
                    extra=extra,
                    sequences=shard.sequences,
                    buildings=plan.shard_buildings(i),
                    config_digest=plan.digest,
                ),
            )
            result.written.append(i)
            result.frames_written += info.frames
    manifest = build_manifest(plan, root)
    write_manifest(root, manifest)
    result.complete = manifest["complete"]
    result.seconds = time.perf_counter() - t0
    return result
