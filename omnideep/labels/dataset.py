"""Label a generated dataset: label shards beside the data, and a quality report.

Layout, beside a dataset folder ``DIR`` (``omnideep generate``)::

    OUT/manifest.json            source, label config, dataset checksum, per-shard entries
    OUT/shard-00003.npz          labels of DIR/shards/shard-00003.npz, frame for frame:
                                 semantic (N, H, W) uint8, layout (N, H, W) uint8,
                                 confidence (N, H, W) uint8 (confidence x 255, rounded),
                                 overhang (N, H, W) uint8 0/1 where the labeller marks it
    OUT/shard-00003.json         its entry: sha256, the data shard's content digest, config digest

``OUT`` defaults to ``DIR/labels/<source>``. Label shards use the dataset's deterministic
archive writer (:func:`omnideep.data.shards.encode_npz`), are written atomically, and a
shard whose entry matches (same data shard, same label config, file checksum) is skipped,
so an interrupted run resumes. Datamodules read a label shard next to its data shard with
:func:`read_label_shard`.

The quality report compares the labels with the renderer's ground truth (evaluation only:
the labellers never see it) with :class:`omnideep.metrics.LabelQuality`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from omnideep.classes import IGNORE, LAYOUT, SEMANTIC
from omnideep.data.manifest import canonical_json, digest, read_manifest
from omnideep.data.shards import encode_npz, read_npz, read_shard
from omnideep.frame import Frame
from omnideep.io import atomic_write_bytes, atomic_write_text, sha256_file
from omnideep.labels.labelset import LabelSet, freespace_from_semantic

__all__ = ["SOURCES", "LabelRun", "label_dataset", "read_label_shard", "label_shard_path", "label_sets"]

Source = Literal["rangecam", "omnidepth"]
#: The depth sources a dataset can be labelled from.
SOURCES: tuple[str, ...] = ("rangecam", "omnidepth")
#: The classes the labels (and the report) speak of: the thesis's three.
LABEL_CLASSES = SEMANTIC[:3]
FORMAT = "omnideep-labels"
FORMAT_VERSION = 1


def label_shard_path(out: Path, index: int) -> Path:
    return Path(out) / f"shard-{index:05d}.npz"


def _entry_path(out: Path, index: int) -> Path:
    return Path(out) / f"shard-{index:05d}.json"


def read_label_shard(path: Path) -> dict[str, np.ndarray]:
    """The arrays of a label shard: ``semantic``, ``layout`` (uint8), ``confidence``
    (float32 in ``[0, 1]``) and, where the labeller marks it, ``overhang`` (bool), each
    ``(N, H, W)``."""
    arrays, _ = read_npz(Path(path))
    for name in ("semantic", "layout", "confidence"):
        if name not in arrays:
            raise ValueError(f"{path}: label shard has no {name!r} entry")
    arrays["confidence"] = arrays["confidence"].astype(np.float32) / 255.0
    if "overhang" in arrays:
        arrays["overhang"] = arrays["overhang"] > 0
    return arrays


def label_sets(arrays: dict[str, np.ndarray]) -> list[LabelSet]:
    """The :class:`LabelSet` of each frame of :func:`read_label_shard`'s arrays."""
    overhang = arrays.get("overhang")
    return [
        LabelSet(
            arrays["semantic"][k], arrays["layout"][k], arrays["confidence"][k],
            None if overhang is None else overhang[k],
        )
        for k in range(len(arrays["semantic"]))
    ]


def _encode_label_shard(labels: list[LabelSet]) -> tuple[bytes, str]:
    arrays = {
        "semantic": np.stack([x.semantic for x in labels]),
        "layout": np.stack([x.layout for x in labels]),
        "confidence": np.stack([np.round(np.clip(x.confidence, 0, 1) * 255).astype(np.uint8) for x in labels]),
    }
    marked = {x.overhang is not None for x in labels}
    if marked == {True}:
        arrays["overhang"] = np.stack([x.overhang for x in labels]).astype(np.uint8)
    elif len(marked) > 1:
        raise ValueError("labels of one shard must all mark the overhang or none")
    return encode_npz(arrays)


def _labeller(
    source: str, manifest: dict[str, Any], seed: int
) -> tuple[Callable[[Frame, int, int], LabelSet], dict[str, Any]]:
    """A function ``(frame, shard, k) -> LabelSet`` for ``source``, built from the dataset's
    rig, and the labeller's settings (part of the label shards' digest: changing a setting
    relabels instead of resuming on stale shards)."""
    from omnideep.config import config_to_dict
    from omnideep.data.config import DatasetConfig

    config = DatasetConfig.from_dict(manifest["config"], source="manifest.json config")
    rig = config.rig
    if source == "rangecam":
        from omnideep.labels.rangecam import RangecamLabelConfig, rangecam_labels

        settings = RangecamLabelConfig()
        return (lambda frame, shard, k: rangecam_labels(frame, rig, settings)), config_to_dict(settings)
    if source == "omnidepth":
        from omnideep.labels.omnidepth import OmniDepthConfig, omnidepth_labels

        camera = rig.camera
        depth_settings = OmniDepthConfig()

        def label(frame: Frame, shard: int, k: int) -> LabelSet:
            rng = np.random.default_rng(np.random.SeedSequence([seed, shard, k]))
            return omnidepth_labels(frame, camera, rig.camera_height, depth_settings, rng=rng)

        return label, config_to_dict(depth_settings)
    raise ValueError(f"unknown label source {source!r} (known: {list(SOURCES)})")


def _groundtruth_overhang(manifest: dict[str, Any]) -> Callable[[Frame, np.ndarray], np.ndarray]:
    """``(frame, gt_semantic) -> (H, W) bool``: the renderer's floor under its clutter, by the
    overhang rule of the omni-depth labeller on exact ranges and exact classes (evaluation
    only)."""
    from omnideep.data.config import DatasetConfig
    from omnideep.labels.omnidepth import OmniDepthConfig, range_points
    from omnideep.labels.overhang import overhang_mask

    rig = DatasetConfig.from_dict(manifest["config"], source="manifest.json config").rig
    c = OmniDepthConfig()
    floor_id, vertical_id, clutter_id = (SEMANTIC.index(n) for n in ("floor", "vertical", "clutter"))

    def truth(frame: Frame, gt_semantic: np.ndarray) -> np.ndarray:
        points, valid = range_points(frame.omni_range, rig.camera, rig.camera_height)
        return overhang_mask(
            points, valid & (gt_semantic == clutter_id), valid & (gt_semantic == floor_id), gt_semantic == vertical_id,
            min_height=c.clutter_min_height_m, max_height=c.overhang_max_height_m, cell=c.overhang_cell_m,
            dilate_cells=c.overhang_dilate_cells,
        )

    return truth


def _overhang_rates(counts: np.ndarray) -> dict[str, float | None]:
    """Precision and recall of the overhang labels on floor pixels, and the share of floor
    they mark, from ``counts[true, labelled]``."""
    total = int(counts.sum())
    if total == 0:
        return {"floor_fraction": None, "precision": None, "recall": None}
    tp = int(counts[1, 1])
    labelled, true = int(counts[:, 1].sum()), int(counts[1, :].sum())
    return {
        "floor_fraction": labelled / total,
        "true_floor_fraction": true / total,
        "precision": tp / labelled if labelled else None,
        "recall": tp / true if true else None,
    }


@dataclass
class LabelRun:
    """What :func:`label_dataset` did, and the quality of the labels against ground truth."""

    out: Path
    written: list[int] = field(default_factory=list)
    skipped: list[int] = field(default_factory=list)
    report: dict[str, Any] = field(default_factory=dict)


def _frames_with_labels(
    data: Path, out: Path, shards: list[dict[str, Any]], entry_digest: str, label: Callable, run: LabelRun,
    progress: Callable[[int], None] | None,
) -> Iterator[tuple[Frame, LabelSet]]:
    for shard in shards:
        index = shard["index"]
        frames = read_shard(data / shard["file"])
        path, entry_path = label_shard_path(out, index), _entry_path(out, index)
        labels: list[LabelSet] | None = None
        if entry_path.is_file() and path.is_file():
            entry = json.loads(entry_path.read_text())
            if (
                entry.get("config_digest") == entry_digest
                and entry.get("data_content_sha256") == shard["content_sha256"]
                and entry.get("sha256") == sha256_file(path)
            ):
                labels = label_sets(read_label_shard(path))
                run.skipped.append(index)
        if labels is None:
            labels = [label(f, index, k) for k, f in enumerate(frames)]
            blob, content = _encode_label_shard(labels)
            atomic_write_bytes(path, blob)
            entry = {
                "index": index,
                "file": path.name,
                "frames": len(frames),
                "sha256": sha256_file(path),
                "content_sha256": content,
                "data_content_sha256": shard["content_sha256"],
                "config_digest": entry_digest,
            }
            atomic_write_text(entry_path, canonical_json(entry) + "\n")
            run.written.append(index)
        yield from zip(frames, labels, strict=True)
        if progress is not None:
            progress(len(frames))


def label_dataset(
    data: Path,
    source: str,
    *,
    out: Path | None = None,
    seed: int = 0,
    first_shards: int | None = None,
    progress: Callable[[int], None] | None = None,
) -> LabelRun:
    """Label every frame of the dataset at ``data`` from ``source`` and score the labels.

    Args:
        data: a complete dataset folder (``omnideep generate``).
        source: ``"rangecam"`` or ``"omnidepth"``.
        out: folder for the label shards (default ``data/labels/<source>``).
        seed: seed of the labeller's own noise (the omni-depth sensor's).
        first_shards: label (and score) only the first this many shards (a training subset;
            readers such as :class:`omnideep.data.labelled.LabelledDataset` with
            ``max_frames`` within them work on it).
        progress: called with the number of frames after each shard.

    Returns:
        A :class:`LabelRun` whose ``report`` holds, for ``floor``, ``vertical`` and ``clutter``,
        ``precision``, ``recall`` and ``coverage`` against the renderer's ground truth, plus
        the layout and free-space figures.
    """
    from omnideep.metrics import LabelQuality, confusion, freespace_rates_from_confusion

    if source not in SOURCES:
        raise ValueError(f"unknown label source {source!r} (known: {list(SOURCES)})")
    data = Path(data)
    manifest = read_manifest(data)
    if not manifest.get("complete", False):
        raise ValueError(f"{data}: the dataset is incomplete (missing shards {manifest.get('missing_shards')})")
    out = Path(out) if out is not None else data / "labels" / source
    label, settings = _labeller(source, manifest, seed)
    true_overhang = _groundtruth_overhang(manifest)
    shards = list(manifest["shards"])
    if first_shards is not None:
        if first_shards < 1:
            raise ValueError(f"first_shards must be >= 1, got {first_shards}")
        shards = shards[:first_shards]
    label_config = {"source": source, "seed": seed, "format_version": FORMAT_VERSION, "settings": settings}
    entry_digest = digest({"label": label_config, "data_config_digest": manifest["config_digest"]})

    run = LabelRun(out=out)
    semantic_q = LabelQuality(LABEL_CLASSES)
    layout_q = LabelQuality(LAYOUT)
    free_counts = np.zeros((2, 2), np.int64)
    overhang_counts = np.zeros((2, 2), np.int64)  # [true, labelled] on the labels' floor pixels
    for frame, lab in _frames_with_labels(data, out, shards, entry_digest, label, run, progress):
        valid = frame.omni_valid
        gt_sem = np.where(frame.omni_semantic < len(LABEL_CLASSES), frame.omni_semantic, IGNORE).astype(np.uint8)
        semantic_q.update(lab.semantic, gt_sem, valid)
        layout_q.update(lab.layout, frame.omni_layout, valid)
        free_counts += confusion(lab.freespace, freespace_from_semantic(gt_sem), 2, valid=valid)
        if lab.overhang is not None:
            floor = valid & (lab.semantic == SEMANTIC.index("floor"))
            truth = true_overhang(frame, gt_sem)
            np.add.at(overhang_counts, (truth[floor].astype(int), lab.overhang[floor].astype(int)), 1)

    run.report = {
        "format": FORMAT,
        "source": source,
        "dataset": str(data),
        "split": manifest["split"],
        "dataset_checksum": manifest["checksum"],
        "frames": int(sum(int(x["frames"]) for x in shards)),
        "semantic": semantic_q.result(),
        "layout": layout_q.result(),
        "freespace": freespace_rates_from_confusion(free_counts),
        "overhang": _overhang_rates(overhang_counts),
    }
    atomic_write_text(
        out / "manifest.json",
        json.dumps(
            {
                "format": FORMAT,
                "format_version": FORMAT_VERSION,
                "label": label_config,
                "config_digest": entry_digest,
                "dataset_checksum": manifest["checksum"],
                "shards": [json.loads(_entry_path(out, x["index"]).read_text()) for x in shards],
            },
            indent=2,
            sort_keys=True,
        )
        + "\n",
    )
    return run
