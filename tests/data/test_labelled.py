"""LabelledDataset: frames with targets from each label source."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from omnideep.classes import IGNORE
from omnideep.data.labelled import LabelledDataset, groundtruth_targets


def test_groundtruth_targets_ignore_ceiling_void_and_outside(tiny_labelled_dataset):
    frame, targets = next(iter(LabelledDataset(tiny_labelled_dataset, "groundtruth")))
    assert targets.semantic.shape == frame.omni_rgb.shape[:2]
    assert np.all(targets.semantic[~frame.omni_valid] == IGNORE)
    assert np.all(targets.semantic[frame.omni_semantic >= 3] == IGNORE)
    kept = targets.semantic != IGNORE
    assert np.array_equal(targets.semantic[kept], frame.omni_semantic[kept])
    assert np.array_equal(targets.freespace[kept], (frame.omni_semantic[kept] == 0).astype(np.uint8))
    assert np.all(targets.confidence[kept] == 1) and np.all(targets.confidence[~kept] == 0)


@pytest.mark.parametrize("source", ["rangecam", "omnidepth"])
def test_depth_sources_read_their_label_shards(tiny_labelled_dataset, source):
    data = LabelledDataset(tiny_labelled_dataset, source)
    items = list(data)
    assert len(items) == len(data) == 12
    for frame, t in items:
        gt = groundtruth_targets(frame)
        assert np.all(t.semantic[~frame.omni_valid] == IGNORE)
        assert np.all(t.confidence[t.semantic == IGNORE] == 0)
        assert (t.semantic != IGNORE).any()
        assert not np.array_equal(t.semantic, gt.semantic)  # self-supervised, not the renderer's


def test_sequences_split_on_sequence_id(tiny_labelled_dataset):
    runs = list(LabelledDataset(tiny_labelled_dataset, "groundtruth").sequences())
    assert [len(r) for r in runs] == [6, 6]
    assert all(len({f.sequence for f, _ in r}) == 1 for r in runs)


def test_max_frames(tiny_labelled_dataset):
    assert len(list(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=5))) == 5


def test_per_sequence_keeps_the_first_frames_of_every_sequence(tiny_labelled_dataset):
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth", per_sequence=2)
    runs = list(data.sequences())
    assert len(data) == 4 and [len(r) for r in runs] == [2, 2]
    assert [r[0][0].sequence for r in runs] == [0, 1]
    full = list(LabelledDataset(tiny_labelled_dataset, "groundtruth"))
    assert runs[1][0][0].time == full[6][0].time  # the second sequence starts at its first frame
    both = LabelledDataset(tiny_labelled_dataset, "groundtruth", per_sequence=2, max_frames=3)
    got = [(f.sequence, f.time) for f, _ in both]
    assert len(both) == 3 and got == [(f.sequence, f.time) for r in runs for f, _ in r][:3]  # reaches sequence 1
    with pytest.raises(ValueError, match="per_sequence"):
        LabelledDataset(tiny_labelled_dataset, "groundtruth", per_sequence=0)


def test_missing_labels_name_the_command(tiny_labelled_dataset, tmp_path):
    copy = tmp_path / "d"
    shutil.copytree(tiny_labelled_dataset, copy)
    shutil.rmtree(copy / "labels" / "omnidepth")
    with pytest.raises(ValueError, match="omnideep labels"):
        LabelledDataset(copy, "omnidepth")
    with pytest.raises(ValueError, match="unknown label_source"):
        LabelledDataset(copy, "lidar")


def test_a_labelled_subset_reads_with_max_frames(tiny_labelled_dataset, tmp_path):
    from omnideep.labels.dataset import label_dataset

    copy = tmp_path / "d"
    shutil.copytree(tiny_labelled_dataset, copy)
    shutil.rmtree(copy / "labels" / "rangecam")
    run = label_dataset(copy, "rangecam", first_shards=2)
    assert run.written == [0, 1] and run.report["frames"] == 8
    assert len(list(LabelledDataset(copy, "rangecam", max_frames=8))) == 8
    with pytest.raises(ValueError, match=r"shards \[2\]"):
        LabelledDataset(copy, "rangecam", max_frames=9)
