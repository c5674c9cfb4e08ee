"""Frames with their pixel targets from one label source, shard by shard.

One reader for everyone who trains or scores on a dataset (the datamodules, the classical
baselines, ``omnideep eval``): frames come from ``DATA/shards``; pixel targets come from the
renderer's ground truth (``groundtruth``) or from the label shards ``omnideep labels`` wrote
beside the data (``rangecam``, ``omnidepth``, at ``DATA/labels/<source>``). Place and door
targets always come from the simulator (depth cannot give them).

Targets of one frame (:class:`Targets`), all ``(H, W)`` in the omni image:
``semantic`` (ids of ``SEMANTIC[:3]``), ``layout`` (ids of ``LAYOUT``), ``freespace`` (ids of
``FREESPACE``) as uint8 with :data:`~omnideep.classes.IGNORE` where unknown, and
``confidence`` float32 in ``[0, 1]`` (1 for ground truth on valid pixels).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from omnideep.classes import IGNORE
from omnideep.data.manifest import read_manifest
from omnideep.data.shards import read_shard
from omnideep.frame import Frame
from omnideep.labels.dataset import label_sets, read_label_shard
from omnideep.labels.labelset import LabelSet, freespace_from_semantic

__all__ = ["LabelSource", "LABEL_SOURCES", "Targets", "LabelledDataset", "groundtruth_targets", "targets_from_labels"]

LabelSource = Literal["rangecam", "omnidepth", "groundtruth"]
#: Where pixel targets can come from.
LABEL_SOURCES: tuple[str, ...] = ("rangecam", "omnidepth", "groundtruth")
_NUM_SEMANTIC = 3  # floor / vertical / clutter; ceiling and void are not scored


@dataclass
class Targets:
    """Pixel targets of one omni frame (see the module docstring)."""

    semantic: np.ndarray
    layout: np.ndarray
    freespace: np.ndarray
    confidence: np.ndarray


def groundtruth_targets(frame: Frame) -> Targets:
    """The renderer's exact labels as :class:`Targets` (ceiling, void and pixels outside the
    mirror annulus become ``IGNORE``)."""
    valid = np.asarray(frame.omni_valid, bool)
    semantic = np.where(frame.omni_semantic < _NUM_SEMANTIC, frame.omni_semantic, IGNORE).astype(np.uint8)
    semantic[~valid] = IGNORE
    layout = np.where(valid, frame.omni_layout, IGNORE).astype(np.uint8)
    return Targets(
        semantic=semantic,
        layout=layout,
        freespace=freespace_from_semantic(semantic),
        confidence=(valid & (semantic != IGNORE)).astype(np.float32),
    )


def targets_from_labels(labels: LabelSet, valid: np.ndarray) -> Targets:
    """:class:`Targets` of a depth labeller's output (``IGNORE`` and zero confidence outside
    the mirror annulus ``valid (H, W)``)."""
    valid = np.asarray(valid, bool)
    semantic = np.where(valid, labels.semantic, IGNORE).astype(np.uint8)
    layout = np.where(valid, labels.layout, IGNORE).astype(np.uint8)
    confidence = np.where(semantic != IGNORE, labels.confidence, 0.0).astype(np.float32)
    return Targets(semantic, layout, freespace_from_semantic(semantic, labels.overhang), confidence)


class LabelledDataset:
    """A generated dataset read shard by shard with the targets of one label source.

    Args:
        root: dataset folder (``omnideep generate``), complete.
        label_source: ``"groundtruth"``, ``"rangecam"`` or ``"omnidepth"``; the latter two need
            ``omnideep labels --data ROOT --source S`` to have run.
        max_frames: stop after this many frames (whole sequences are not guaranteed).
        per_sequence: keep only the first this many frames of every sequence (a subset that
            still covers every building; each kept run is contiguous, as on the robot).

    Raises:
        ValueError: unknown source, incomplete dataset, or missing label shards (the message
            names the folder and the command that makes them).
    """

    def __init__(
        self,
        root: str | Path,
        label_source: LabelSource = "groundtruth",
        *,
        max_frames: int | None = None,
        per_sequence: int | None = None,
    ) -> None:
        if label_source not in LABEL_SOURCES:
            raise ValueError(f"unknown label_source {label_source!r} (known: {list(LABEL_SOURCES)})")
        self.root = Path(root)
        self.label_source = label_source
        self.manifest = read_manifest(self.root)
        if not self.manifest.get("complete", False):
            raise ValueError(f"{self.root}: the dataset is incomplete (missing shards {self.manifest.get('missing_shards')})")
        self.max_frames = max_frames
        if per_sequence is not None and per_sequence < 1:
            raise ValueError(f"per_sequence must be >= 1, got {per_sequence}")
        self.per_sequence = per_sequence
        if label_source != "groundtruth":
            labels = self.label_dir
            missing = [s["index"] for s in self.shards if not (labels / Path(s["file"]).name).is_file()]
            if missing:
                raise ValueError(
                    f"{labels}: no {label_source} label shards for shards {missing[:5]}"
                    f"{'...' if len(missing) > 5 else ''}; run `omnideep labels --data {self.root} --source {label_source}`"
                )

    @property
    def label_dir(self) -> Path:
        return self.root / "labels" / self.label_source

    @property
    def shards(self) -> list[dict]:
        """Manifest entries of the shards read, in order (those holding the first
        ``max_frames`` frames)."""
        shards = list(self.manifest["shards"])
        if self.max_frames is None:
            return shards
        out, seen = [], 0
        for s in shards:
            if seen >= self.max_frames:
                break
            out.append(s)
            seen += self._frames_read(s)
        return out

    def _frames_read(self, shard: dict) -> int:
        """Frames of ``shard`` the iteration yields (before ``max_frames``): all of them, or with
        ``per_sequence`` those among the first ``per_sequence`` frames of their sequence."""
        if self.per_sequence is None:
            return int(shard["frames"])
        first, last = int(shard["first_frame"]), int(shard["first_frame"]) + int(shard["frames"])
        count = 0
        for q in self.manifest["sequences"]:
            start = int(q["first_frame"])
            end = start + min(int(q["frames"]), self.per_sequence)
            count += max(0, min(end, last) - max(start, first))
        return count

    def __len__(self) -> int:
        total = int(self.manifest["counts"]["frames"])
        if self.per_sequence is not None:
            total = sum(min(int(q["frames"]), self.per_sequence) for q in self.manifest["sequences"])
        return total if self.max_frames is None else min(total, self.max_frames)

    def read(self, shard: dict) -> list[tuple[Frame, Targets]]:
        """Frames and targets of one shard (an entry of :attr:`shards`)."""
        frames = read_shard(self.root / shard["file"])
        if self.label_source == "groundtruth":
            return [(f, groundtruth_targets(f)) for f in frames]
        arrays = read_label_shard(self.label_dir / Path(shard["file"]).name)
        if len(arrays["semantic"]) != len(frames):
            raise ValueError(
                f"{self.label_dir / Path(shard['file']).name}: {len(arrays['semantic'])} label frames "
                f"for {len(frames)} data frames; relabel with `omnideep labels`"
            )
        return [(f, targets_from_labels(lab, f.omni_valid)) for f, lab in zip(frames, label_sets(arrays), strict=True)]

    def __iter__(self) -> Iterator[tuple[Frame, Targets]]:
        """Frames in recording order (sequence by sequence), with their targets."""
        seen = 0
        taken: dict[int, int] = {}
        for shard in self.shards:
            for item in self.read(shard):
                if self.max_frames is not None and seen >= self.max_frames:
                    return
                if self.per_sequence is not None:
                    sequence = int(item[0].sequence)
                    if taken.get(sequence, 0) >= self.per_sequence:
                        continue
                    taken[sequence] = taken.get(sequence, 0) + 1
                yield item
                seen += 1

    def sequences(self) -> Iterator[list[tuple[Frame, Targets]]]:
        """Consecutive runs of frames of one sequence (``Frame.sequence``), in order: what a
        method that carries state from frame to frame (as on the robot) consumes."""
        run: list[tuple[Frame, Targets]] = []
        for item in self:
            if run and item[0].sequence != run[-1][0].sequence:
                yield run
                run = []
            run.append(item)
        if run:
            yield run


