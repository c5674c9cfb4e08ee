"""Training frames rendered by the simulator while training, instead of read from shards.

:class:`OnTheFlyFrames` is an ``IterableDataset`` over a dataset config (``configs/data/*.yaml``):
each epoch it visits random sequences of the split (the same buildings, tours and per-frame
seeds as ``omnideep generate`` would write, through
:class:`omnideep.data.generate.SplitWorld`), renders ``frames_per_visit`` random frames of each
(visiting a sequence costs its building and trajectory once; frames are cheap next to that),
labels them from ``label_source`` (the depth labellers run on the fly as well) and yields
samples of :func:`omnideep.datamodules.omni.frame_sample`.

Every (epoch, DDP rank, DataLoader worker) gets its own random stream from
``SeedSequence([seed, epoch, rank, worker])`` and ``frames_per_epoch / (ranks x workers)``
frames, so processes never render the same choice.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import IterableDataset, get_worker_info

from omnideep.data.config import DatasetConfig, load_config
from omnideep.data.labelled import LabelSource, Targets, groundtruth_targets, targets_from_labels
from omnideep.frame import Frame

__all__ = ["OnTheFlyFrames"]


def _rank_and_world() -> tuple[int, int]:
    if torch.distributed.is_available() and torch.distributed.is_initialized():
        return torch.distributed.get_rank(), torch.distributed.get_world_size()
    return 0, 1


class OnTheFlyFrames(IterableDataset):
    """Simulated training samples rendered as they are consumed.

    Args:
        config: the split to render (buildings, rig, trajectories).
        label_source: ``groundtruth``, ``rangecam`` or ``omnidepth`` pixel targets.
        frames_per_epoch: frames per epoch over all ranks and workers.
        frames_per_visit: frames rendered per visited sequence.
        num_bins: door bins (the network's panorama width).
        door_max_range: metres.
        seed: seed of the frame choice.
        nthreads: ray-casting threads per process.
    """

    def __init__(
        self,
        config: DatasetConfig,
        label_source: LabelSource = "rangecam",
        *,
        frames_per_epoch: int = 256,
        frames_per_visit: int = 8,
        num_bins: int = 256,
        door_max_range: float = 5.0,
        seed: int = 0,
        nthreads: int = 1,
    ) -> None:
        super().__init__()
        if frames_per_epoch < 1 or frames_per_visit < 1:
            raise ValueError(f"frames_per_epoch and frames_per_visit must be >= 1, got {frames_per_epoch}, {frames_per_visit}")
        if label_source not in ("groundtruth", "rangecam", "omnidepth"):
            raise ValueError(f"unknown label_source {label_source!r} (known: groundtruth, rangecam, omnidepth)")
        from omnideep.data.generate import plan_dataset

        self.config = config
        self.plan = plan_dataset(config)
        self.label_source = label_source
        self.frames_per_epoch, self.frames_per_visit = frames_per_epoch, frames_per_visit
        self.num_bins, self.door_max_range, self.seed, self.nthreads = num_bins, door_max_range, seed, nthreads
        self.camera = config.rig.camera
        self.epoch = 0

    @classmethod
    def from_yaml(cls, path: str | Path, label_source: LabelSource = "rangecam", **kwargs) -> OnTheFlyFrames:
        """Read the split config at ``path`` (:func:`omnideep.data.config.load_config`)."""
        return cls(load_config(path), label_source, **kwargs)

    def _share(self) -> tuple[int, int]:
        rank, world = _rank_and_world()
        info = get_worker_info()
        worker, workers = (0, 1) if info is None else (info.id, info.num_workers)
        return rank * workers + worker, world * workers

    def __len__(self) -> int:
        _, parts = self._share()
        return -(-self.frames_per_epoch // parts)

    def _targets(self, frame: Frame, k: int) -> Targets:
        if self.label_source == "groundtruth":
            return groundtruth_targets(frame)
        rig = self.config.rig
        if self.label_source == "rangecam":
            from omnideep.labels.rangecam import rangecam_labels

            labels = rangecam_labels(frame, rig)
        else:
            from omnideep.labels.omnidepth import omnidepth_labels

            rng = np.random.default_rng(np.random.SeedSequence([self.seed, frame.sequence, k]))
            labels = omnidepth_labels(frame, rig.camera, rig.camera_height, rng=rng)
        return targets_from_labels(labels, frame.omni_valid)

    def __iter__(self) -> Iterator[dict[str, np.ndarray]]:
        from omnideep.datamodules.omni import frame_sample

        from omnideep.data.generate import SplitWorld

        part, parts = self._share()
        self.epoch += 1  # each pass is an epoch (workers are persistent, so their copy counts too)
        rng = np.random.default_rng(np.random.SeedSequence([self.seed, self.epoch, part, parts]))
        world = SplitWorld(self.config, nthreads=self.nthreads, cache=1)
        remaining = len(self)
        while remaining > 0:
            sequence = self.plan.sequences[int(rng.integers(len(self.plan.sequences)))]
            count = min(self.frames_per_visit, remaining, sequence.frames)
            for k in np.sort(rng.choice(sequence.frames, size=count, replace=False)):
                frame = next(world.frames(sequence, int(k), int(k) + 1))
                yield frame_sample(
                    frame, self._targets(frame, int(k)), num_bins=self.num_bins, camera=self.camera,
                    camera_height=self.config.rig.camera_height, door_max_range=self.door_max_range,
                )
            remaining -= count
