"""Lightning DataModule over generated omni datasets (shards + label shards).

A training sample is one omni frame with its targets (docs/training.md):

* pixel targets (``semantic``, ``freespace``, ``layout``, ``confidence``) from ``label_source``
  for training (``rangecam`` by default: self-supervised) and from ``eval_label_source`` for
  validation / test (``groundtruth`` by default), read through
  :class:`omnideep.data.labelled.LabelledDataset`;
* ``place`` and per-azimuth ``door`` / ``door_state`` always from the simulator
  (:func:`omnideep.labels.doors.door_azimuth_targets`, bins = panorama columns).

Frames are read once in :meth:`OmniDataModule.setup` (optionally every ``frame_stride``-th
frame, up to ``max_frames``) and kept in memory in compact dtypes (about 0.5 MB per 256 x 256
frame); batches are collated to the tensors of the contract and augmented on the device after
transfer (:class:`datamodules.augment.OmniAugment`, training only). With
``render_on_the_fly`` the training frames are rendered by the simulator instead
(:mod:`datamodules.onthefly`).

Batch dict (``B`` frames, ``H x W`` omni image, ``A`` door bins): ``image (B, 3, H, W)``
float32 in ``[0, 1]``; ``valid (B, H, W)`` bool (mirror annulus); ``semantic``, ``freespace``,
``layout`` ``(B, H, W)`` int64 with ``IGNORE``; ``confidence (B, H, W)`` float32; ``place (B,)``
int64; ``door (B, A)`` float32 in ``{0, 1}``; ``door_state (B, A)`` int64 (0 closed, 1 open,
``IGNORE`` where no door).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, Literal

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from omnideep.data.labelled import LabelledDataset, Targets
from omnideep.frame import Frame
from omnideep.geometry.camera import CameraModel, camera_from_dict

__all__ = ["OmniDataModule", "OmniFrames", "frame_sample", "collate_samples", "load_samples"]

LabelSourceName = Literal["rangecam", "omnidepth", "groundtruth"]


def frame_sample(
    frame: Frame,
    targets: Targets,
    *,
    num_bins: int,
    camera: CameraModel | None = None,
    camera_height: float | None = None,
    door_max_range: float = 5.0,
) -> dict[str, np.ndarray]:
    """One frame as a compact training sample (numpy; :func:`collate_samples` makes tensors).

    Args:
        frame: the frame (omni image, valid mask, place, doors, pose).
        targets: its pixel targets (any label source).
        num_bins: door bins ``A`` (the network's panorama width).
        camera, camera_height: the omni camera and its height (metres), to drop doors hidden
            behind closer surfaces (:func:`omnideep.labels.doors.door_azimuth_targets`).
        door_max_range: metres; farther doors are not targets.

    Returns:
        ``image (3, H, W)`` uint8, ``valid (H, W)`` bool, ``semantic``/``freespace``/``layout``
        ``(H, W)`` uint8, ``confidence (H, W)`` uint8 (x 255), ``place ()`` int64,
        ``door (A,)`` float32, ``door_state (A,)`` uint8.
    """
    from omnideep.labels.doors import door_azimuth_targets

    rgb = np.asarray(frame.omni_rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"frame.omni_rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    presence, state = door_azimuth_targets(
        frame, num_bins, max_range=door_max_range, camera=camera, camera_height=camera_height
    )
    return {
        "image": np.ascontiguousarray(rgb.transpose(2, 0, 1)),
        "valid": np.asarray(frame.omni_valid, bool),
        "semantic": np.asarray(targets.semantic, np.uint8),
        "freespace": np.asarray(targets.freespace, np.uint8),
        "layout": np.asarray(targets.layout, np.uint8),
        "confidence": np.round(np.clip(targets.confidence, 0.0, 1.0) * 255.0).astype(np.uint8),
        "place": np.asarray(int(frame.place), np.int64),
        "door": presence.astype(np.float32),
        "door_state": state.astype(np.uint8),
    }


def collate_samples(samples: Sequence[dict[str, np.ndarray]]) -> dict[str, torch.Tensor]:
    """Stack samples of :func:`frame_sample` into the batch dict of the module docstring."""
    if not samples:
        raise ValueError("collate_samples needs at least one sample")

    def stack(key: str) -> torch.Tensor:
        return torch.from_numpy(np.stack([s[key] for s in samples]))

    return {
        "image": stack("image").float().div_(255.0),
        "valid": stack("valid"),
        "semantic": stack("semantic").long(),
        "freespace": stack("freespace").long(),
        "layout": stack("layout").long(),
        "confidence": stack("confidence").float().div_(255.0),
        "place": stack("place").long(),
        "door": stack("door").float(),
        "door_state": stack("door_state").long(),
    }


def _dataset_camera(root: Path, manifest: dict[str, Any]) -> tuple[CameraModel, float]:
    try:
        return camera_from_dict(manifest["camera"], source=f"{root}/manifest.json camera"), float(
            manifest["rig"]["camera_height"]
        )
    except KeyError as err:
        raise ValueError(f"{root}/manifest.json: no {err.args[0]!r} entry (regenerate the dataset)") from None


def load_samples(
    root: str | Path,
    label_source: LabelSourceName,
    *,
    num_bins: int,
    max_frames: int | None = None,
    frame_stride: int = 1,
    door_max_range: float = 5.0,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[list[dict[str, np.ndarray]], CameraModel]:
    """Every ``frame_stride``-th frame of a dataset (at most ``max_frames``) as samples.

    Shards are read one at a time (and skipped when none of their frames is kept), so a
    subset of a large split costs only its own shards; with ``max_frames`` only the shards up
    to frame ``(max_frames - 1) * frame_stride`` are needed (labelled).

    Returns:
        The samples and the dataset's camera model (from its manifest).

    Raises:
        ValueError: bad stride, incomplete dataset, missing label shards (named by
            :class:`~omnideep.data.labelled.LabelledDataset`).
    """
    if frame_stride < 1:
        raise ValueError(f"frame_stride must be >= 1, got {frame_stride}")
    if max_frames is not None and max_frames < 1:
        raise ValueError(f"max_frames must be >= 1, got {max_frames}")
    # Only the shards holding frames 0, stride, ..., (max_frames - 1) * stride are read (and
    # need label shards: `omnideep labels --first-shards N` labels a training subset).
    span = None if max_frames is None else (max_frames - 1) * frame_stride + 1
    data = LabelledDataset(root, label_source, max_frames=span)
    camera, height = _dataset_camera(data.root, data.manifest)
    wanted = range(0, len(data), frame_stride)
    limit = len(wanted) if max_frames is None else min(len(wanted), max_frames)
    samples: list[dict[str, np.ndarray]] = []
    for shard in data.shards:
        first, count = int(shard["first_frame"]), int(shard["frames"])
        keep = [k for k in range(count) if (first + k) % frame_stride == 0]
        if not keep or len(samples) >= limit:
            continue
        items = data.read(shard)
        for k in keep:
            if len(samples) >= limit:
                break
            frame, targets = items[k]
            samples.append(
                frame_sample(frame, targets, num_bins=num_bins, camera=camera, camera_height=height,
                             door_max_range=door_max_range)
            )
        if progress is not None:
            progress(len(samples), limit)
    return samples, camera


class OmniFrames(Dataset):
    """An in-memory list of samples (:func:`frame_sample`) as a map-style dataset."""

    def __init__(self, samples: list[dict[str, np.ndarray]]) -> None:
        self.samples = samples

    def __len__(self) -> int:
        return len(self.samples)

    def __getitem__(self, index: int) -> dict[str, np.ndarray]:
        return self.samples[index]


class OmniDataModule(L.LightningDataModule):
    """Generated omni datasets for ``omnideep fit|validate|test|predict``.

    Args:
        train_dir: training split (``omnideep generate`` + ``omnideep labels``); not needed
            with ``render_on_the_fly``.
        val_dir, test_dir, predict_dir: evaluation splits (``None``: that stage has no data).
        label_source: pixel targets for training: ``rangecam``, ``omnidepth`` (self-supervised,
            from ``DIR/labels/<source>``) or ``groundtruth``.
        eval_label_source: pixel targets for validation and test.
        batch_size: frames per batch.
        num_workers: DataLoader worker processes.
        augment: random azimuth turn and photometric jitter on training batches.
        max_frames: at most this many training frames (after ``frame_stride``).
        frame_stride: keep every n-th training frame (consecutive frames of a 5 Hz tour are
            near duplicates; a stride spreads a subset over more sequences).
        eval_max_frames, eval_frame_stride: the same for validation / test / predict.
        door_bins: door targets per azimuth ``A``; must equal the network's panorama width.
        door_max_range: metres; farther doors are not door targets.
        render_on_the_fly: render training frames with the simulator from ``onthefly_config``
            instead of reading ``train_dir``.
        onthefly_config: a dataset YAML (e.g. ``configs/data/train.yaml``) for on-the-fly frames.
        onthefly_frames: frames per epoch when rendering on the fly.
        seed: seed of the on-the-fly frame choice.
    """

    def __init__(
        self,
        train_dir: str | None = None,
        val_dir: str | None = None,
        test_dir: str | None = None,
        predict_dir: str | None = None,
        label_source: LabelSourceName = "rangecam",
        eval_label_source: LabelSourceName = "groundtruth",
        batch_size: int = 8,
        num_workers: int = 0,
        augment: bool = True,
        max_frames: int | None = None,
        frame_stride: int = 1,
        eval_max_frames: int | None = None,
        eval_frame_stride: int = 1,
        door_bins: int = 256,
        door_max_range: float = 5.0,
        render_on_the_fly: bool = False,
        onthefly_config: str | None = None,
        onthefly_frames: int = 256,
        seed: int = 0,
    ) -> None:
        super().__init__()
        if batch_size < 1:
            raise ValueError(f"data.batch_size must be >= 1, got {batch_size}")
        if door_bins < 4:
            raise ValueError(f"data.door_bins must be >= 4, got {door_bins}")
        if render_on_the_fly and onthefly_config is None:
            raise ValueError("data.render_on_the_fly needs data.onthefly_config (a dataset YAML such as configs/data/train.yaml)")
        self.save_hyperparameters()
        self.train_dir, self.val_dir, self.test_dir, self.predict_dir = train_dir, val_dir, test_dir, predict_dir
        self.label_source, self.eval_label_source = label_source, eval_label_source
        self.batch_size, self.num_workers, self.augment = batch_size, num_workers, augment
        self.max_frames, self.frame_stride = max_frames, frame_stride
        self.eval_max_frames, self.eval_frame_stride = eval_max_frames, eval_frame_stride
        self.door_bins, self.door_max_range = door_bins, door_max_range
        self.render_on_the_fly, self.onthefly_config = render_on_the_fly, onthefly_config
        self.onthefly_frames, self.seed = onthefly_frames, seed
        self.camera: CameraModel | None = None
        self.datasets: dict[str, Dataset] = {}
        self.augmenter: torch.nn.Module | None = None

    # -- loading -------------------------------------------------------------------------

    def _load(self, root: str | None, source: LabelSourceName, stage: str, *, max_frames: int | None, stride: int) -> OmniFrames:
        if root is None:
            raise ValueError(f"stage {stage!r} needs data.{stage}_dir (a generated dataset folder)")
        from rich.progress import Progress

        with Progress(transient=True) as bar:
            task = bar.add_task(f"reading {stage} frames from {root}", total=None)
            samples, camera = load_samples(
                root, source, num_bins=self.door_bins, max_frames=max_frames, frame_stride=stride,
                door_max_range=self.door_max_range,
                progress=lambda done, total: bar.update(task, completed=done, total=total),
            )
        if not samples:
            raise ValueError(f"{root}: no frames selected for {stage} (max_frames={max_frames}, stride={stride})")
        self._check_camera(camera, root)
        return OmniFrames(samples)

    def _check_camera(self, camera: CameraModel, where: str) -> None:
        if self.camera is None:
            self.camera = camera
        elif camera.to_dict() != self.camera.to_dict():
            raise ValueError(f"{where}: its camera {camera.to_dict()} differs from the other splits' {self.camera.to_dict()}")

    def setup(self, stage: str) -> None:
        """Read the splits the stage needs (``fit``: train + val; ``validate``; ``test``; ``predict``)."""
        ev = {"max_frames": self.eval_max_frames, "stride": self.eval_frame_stride}
        if stage == "fit" and "train" not in self.datasets:
            if self.render_on_the_fly:
                from omnideep.datamodules.onthefly import OnTheFlyFrames

                self.datasets["train"] = OnTheFlyFrames.from_yaml(
                    self.onthefly_config, self.label_source, frames_per_epoch=self.onthefly_frames,
                    num_bins=self.door_bins, door_max_range=self.door_max_range, seed=self.seed,
                )
                self._check_camera(self.datasets["train"].camera, str(self.onthefly_config))
            else:
                self.datasets["train"] = self._load(
                    self.train_dir, self.label_source, "train", max_frames=self.max_frames, stride=self.frame_stride
                )
        if stage in ("fit", "validate") and self.val_dir is not None and "val" not in self.datasets:
            self.datasets["val"] = self._load(self.val_dir, self.eval_label_source, "val", **ev)
        if stage == "validate" and self.val_dir is None:
            raise ValueError("stage 'validate' needs data.val_dir (a generated dataset folder)")
        if stage == "test" and "test" not in self.datasets:
            self.datasets["test"] = self._load(self.test_dir, self.eval_label_source, "test", **ev)
        if stage == "predict" and "predict" not in self.datasets:
            self.datasets["predict"] = self._load(self.predict_dir, "groundtruth", "predict", **ev)
        if self.augment and self.augmenter is None and self.camera is not None:
            from omnideep.datamodules.augment import OmniAugment

            center = _camera_center(self.camera)
            self.augmenter = OmniAugment(center)

    # -- loaders -------------------------------------------------------------------------

    def _loader(self, split: str, *, shuffle: bool) -> DataLoader:
        dataset = self.datasets[split]
        iterable = isinstance(dataset, torch.utils.data.IterableDataset)
        return DataLoader(
            dataset,
            batch_size=self.batch_size,
            shuffle=shuffle and not iterable,
            num_workers=self.num_workers,
            collate_fn=collate_samples,
            persistent_workers=self.num_workers > 0,
            drop_last=False,
        )

    def train_dataloader(self) -> DataLoader:
        return self._loader("train", shuffle=True)

    def val_dataloader(self) -> DataLoader | list:
        return self._loader("val", shuffle=False) if "val" in self.datasets else []

    def test_dataloader(self) -> DataLoader:
        return self._loader("test", shuffle=False)

    def predict_dataloader(self) -> DataLoader:
        return self._loader("predict", shuffle=False)

    def on_after_batch_transfer(self, batch: dict[str, torch.Tensor], dataloader_idx: int) -> dict[str, torch.Tensor]:
        """Augment training batches on their device (validation, test and predict are not)."""
        trainer = getattr(self, "trainer", None)
        if self.augmenter is not None and trainer is not None and trainer.training:
            batch = self.augmenter.to(batch["image"].device)(batch)
        return batch


def _camera_center(camera: CameraModel) -> tuple[float, float]:
    data = camera.to_dict()
    try:
        return float(data["cx"]), float(data["cy"])
    except KeyError:
        raise ValueError(f"camera {data.get('model')!r} has no centre (cx, cy) to rotate about") from None
