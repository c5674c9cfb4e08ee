"""Frames rendered on the fly: the samples of stored shards, split across workers/ranks."""

from __future__ import annotations

import numpy as np
import pytest
from omnideep.datamodules.onthefly import OnTheFlyFrames

from omnideep.data.labelled import LabelledDataset


@pytest.fixture(scope="module")
def tiny_yaml(repo_root):
    return repo_root / "configs" / "data" / "tiny.yaml"


def test_onthefly_frames_are_the_generated_frames(tiny_yaml, tiny_labelled_dataset):
    data = OnTheFlyFrames.from_yaml(tiny_yaml, "groundtruth", frames_per_epoch=2, frames_per_visit=2, num_bins=16, seed=1)
    samples = list(data)
    assert len(samples) == len(data) == 2
    stored = [s for s in LabelledDataset(tiny_labelled_dataset, "groundtruth")]
    images = {f.omni_rgb.tobytes(): t for f, t in stored}
    for s in samples:
        rgb = s["image"].transpose(1, 2, 0)
        assert rgb.tobytes() in images  # the same bytes omnideep generate wrote
        np.testing.assert_array_equal(s["semantic"], images[rgb.tobytes()].semantic)
        assert s["door"].shape == (16,)


def test_onthefly_labels_come_from_depth(tiny_yaml):
    data = OnTheFlyFrames.from_yaml(tiny_yaml, "rangecam", frames_per_epoch=1, num_bins=16, seed=0)
    first = list(data)[0]
    assert (first["semantic"] == 255).mean() > 0.3  # the range camera sees only part of the annulus
    assert first["confidence"].max() > 0
    with pytest.raises(ValueError, match="label_source"):
        OnTheFlyFrames.from_yaml(tiny_yaml, "sonar")


def test_the_datamodule_can_render_its_training_frames(tiny_yaml):
    from omnideep.datamodules.omni import OmniDataModule

    dm = OmniDataModule(render_on_the_fly=True, onthefly_config=str(tiny_yaml), label_source="groundtruth",
                        onthefly_frames=2, batch_size=2, door_bins=16)
    dm.setup("fit")
    batches = list(dm.train_dataloader())
    assert len(batches) == 1 and batches[0]["image"].shape == (2, 3, 256, 256)
    assert batches[0]["door"].shape == (2, 16)
    assert dm.camera.to_dict()["xi"] == 0.85
