"""OmniDataModule: batches of the contract from shards and label shards, subsets, errors."""

from __future__ import annotations

import shutil

import numpy as np
import pytest
import torch
from omnideep.datamodules.omni import OmniDataModule, load_samples

from omnideep.classes import IGNORE
from omnideep.data.labelled import LabelledDataset
from omnideep.labels.doors import door_azimuth_targets

BINS = 32


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def datamodule(tiny_labelled_dataset):
    dm = OmniDataModule(
        train_dir=str(tiny_labelled_dataset), val_dir=str(tiny_labelled_dataset), label_source="rangecam",
        batch_size=4, door_bins=BINS, frame_stride=2,
    )
    dm.setup("fit")
    return dm


def test_batches_follow_the_contract(datamodule, tiny_labelled_dataset):
    batch = next(iter(datamodule.train_dataloader()))
    h, w = 256, 256
    shapes = {
        "image": ((4, 3, h, w), torch.float32), "valid": ((4, h, w), torch.bool),
        "semantic": ((4, h, w), torch.int64), "freespace": ((4, h, w), torch.int64),
        "layout": ((4, h, w), torch.int64), "confidence": ((4, h, w), torch.float32),
        "place": ((4,), torch.int64), "door": ((4, BINS), torch.float32), "door_state": ((4, BINS), torch.int64),
    }
    assert {k: (tuple(v.shape), v.dtype) for k, v in batch.items()} == shapes
    assert 0 <= batch["image"].min() and batch["image"].max() <= 1
    for key in ("semantic", "freespace", "layout"):
        assert (batch[key][~batch["valid"]] == IGNORE).all()
    assert (batch["confidence"][batch["semantic"] == IGNORE] == 0).all()
    assert set(torch.unique(batch["door"]).tolist()) <= {0.0, 1.0}
    assert ((batch["door_state"] != IGNORE) == (batch["door"] > 0)).all()


def test_validation_uses_ground_truth_and_the_stride(datamodule, tiny_labelled_dataset):
    assert len(datamodule.datasets["train"]) == 6  # 12 frames, every second one
    assert len(datamodule.datasets["val"]) == 12
    gt = list(LabelledDataset(tiny_labelled_dataset, "groundtruth"))
    val = datamodule.datasets["val"][3]
    frame, targets = gt[3]
    np.testing.assert_array_equal(val["semantic"], targets.semantic)
    assert int(val["place"]) == frame.place
    presence, state = door_azimuth_targets(
        frame, BINS, camera=datamodule.camera, camera_height=1.1
    )
    np.testing.assert_array_equal(val["door"], presence)
    np.testing.assert_array_equal(val["door_state"], state)
    # Training samples are self-supervised: they differ from ground truth somewhere.
    train0 = datamodule.datasets["train"][0]
    assert (train0["semantic"] != gt[0][1].semantic).any()


def test_max_frames_and_stride_read_only_what_is_kept(tiny_labelled_dataset):
    samples, camera = load_samples(tiny_labelled_dataset, "groundtruth", num_bins=8, max_frames=3, frame_stride=5)
    assert len(samples) == 3 and camera.to_dict()["width"] == 256
    with pytest.raises(ValueError, match="frame_stride"):
        load_samples(tiny_labelled_dataset, "groundtruth", num_bins=8, frame_stride=0)


def test_augmentation_runs_on_training_batches_only(datamodule):
    batch = next(iter(datamodule.val_dataloader()))

    class _Trainer:
        training = False

    datamodule.trainer = _Trainer()
    try:
        same = datamodule.on_after_batch_transfer(dict(batch), 0)
        assert torch.equal(same["image"], batch["image"])
        _Trainer.training = True
        torch.manual_seed(0)
        moved = datamodule.on_after_batch_transfer(dict(batch), 0)
        assert not torch.equal(moved["image"], batch["image"])
        assert moved["door"].sum() == batch["door"].sum()  # doors roll, none appear or vanish
    finally:
        datamodule.trainer = None


def test_missing_labels_and_dirs_are_named(tiny_labelled_dataset, tmp_path):
    copy = tmp_path / "nolabels"
    shutil.copytree(tiny_labelled_dataset, copy, ignore=shutil.ignore_patterns("labels"))
    dm = OmniDataModule(train_dir=str(copy), label_source="omnidepth", door_bins=BINS)
    with pytest.raises(ValueError, match="omnideep labels --data"):
        dm.setup("fit")
    with pytest.raises(ValueError, match="test_dir"):
        OmniDataModule(train_dir=str(copy)).setup("test")
    with pytest.raises(ValueError, match="onthefly_config"):
        OmniDataModule(render_on_the_fly=True)


def test_a_labelled_prefix_of_shards_is_enough_for_max_frames(tiny_labelled_dataset, tmp_path):
    copy = tmp_path / "prefix"
    shutil.copytree(tiny_labelled_dataset, copy)
    (copy / "labels" / "rangecam" / "shard-00002.npz").unlink()  # shards hold 4 frames each
    samples, _ = load_samples(copy, "rangecam", num_bins=8, max_frames=4, frame_stride=2)  # frames 0..6
    assert len(samples) == 4
    with pytest.raises(ValueError, match="shard"):
        load_samples(copy, "rangecam", num_bins=8, max_frames=5, frame_stride=2)  # frame 8: shard 2
