"""Labelling a generated dataset: label shards beside the data, resumable, and a report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnideep.classes import IGNORE, SEMANTIC
from omnideep.cli import main
from omnideep.data.config import load_config
from omnideep.data.generate import generate_dataset
from omnideep.data.shards import read_shard
from omnideep.labels.dataset import label_dataset, label_shard_path, read_label_shard


@pytest.fixture(scope="module")
def dataset(tmp_path_factory, repo_root):
    config = load_config(repo_root / "configs" / "data" / "tiny.yaml").with_overrides(frames=8)
    root = tmp_path_factory.mktemp("tiny")
    generate_dataset(config, root)
    return root


def test_rangecam_labels_are_written_beside_the_data_and_scored(dataset, tmp_path):
    run = label_dataset(dataset, "rangecam", out=tmp_path / "rc")
    assert run.written == [0, 1] and run.skipped == []
    arrays = read_label_shard(label_shard_path(tmp_path / "rc", 0))
    frames = read_shard(dataset / "shards" / "shard-00000.npz")
    assert arrays["semantic"].shape == (len(frames), *frames[0].omni_rgb.shape[:2])
    assert arrays["semantic"].dtype == np.uint8 and arrays["confidence"].dtype == np.float32
    labelled = arrays["semantic"] != IGNORE
    assert labelled.any() and (arrays["confidence"][~labelled] == 0).all()
    report = run.report
    for name in ("floor", "vertical", "clutter"):
        assert set(report["semantic"][name]) >= {"precision", "recall", "coverage"}
    assert report["semantic"]["floor"]["precision"] >= 0.97
    assert report["frames"] == 8


def test_a_second_run_skips_complete_shards_and_rewrites_a_damaged_one(dataset, tmp_path):
    out = tmp_path / "rc"
    first = label_dataset(dataset, "rangecam", out=out)
    second = label_dataset(dataset, "rangecam", out=out)
    assert second.written == [] and second.skipped == [0, 1]
    assert second.report == first.report
    path = label_shard_path(out, 1)
    before = path.read_bytes()
    path.write_bytes(before[:-10])
    third = label_dataset(dataset, "rangecam", out=out)
    assert third.written == [1] and third.skipped == [0]
    assert path.read_bytes() == before  # deterministic: the same bytes again


def test_cli_writes_the_report_for_omnidepth(dataset, tmp_path, capsys):
    report = tmp_path / "report.json"
    assert main(["labels", "--data", str(dataset), "--source", "omnidepth", "--out", str(tmp_path / "od"), "--report", str(report)]) == 0
    data = json.loads(report.read_text())
    assert data["source"] == "omnidepth"
    assert data["semantic"]["floor"]["coverage"] > 0.5  # a 360-degree depth sensor sees most of the floor
    # the shard carries the overhang mask, on floor pixels only, and the report scores it
    arrays = read_label_shard(label_shard_path(tmp_path / "od", 0))
    assert arrays["overhang"].dtype == bool and arrays["overhang"].shape == arrays["semantic"].shape
    assert not (arrays["overhang"] & (arrays["semantic"] != SEMANTIC.index("floor"))).any()
    assert set(data["overhang"]) >= {"floor_fraction", "precision", "recall"}


def test_an_unknown_source_is_an_error_naming_it(dataset):
    with pytest.raises(ValueError, match="unknown label source 'lidar'"):
        label_dataset(dataset, "lidar")


def test_noise_study_cli_scores_each_scale(tiny_labelled_dataset, tmp_path):
    import json

    from omnideep.cli import main

    out = tmp_path / "noise.json"
    assert main(["labels", "--data", str(tiny_labelled_dataset), "--source", "rangecam",
                 "--noise-study", str(out), "--noise-frames", "3", "--noise-scales", "0", "3"]) == 0
    report = json.loads(out.read_text())
    assert report["frames"] == 3 and [r["scale"] for r in report["scales"]] == [0.0, 3.0]
    exact, noisy = (r["semantic"]["floor"] for r in report["scales"])
    assert exact["coverage"] > 0 and noisy["coverage"] > 0
    # a perfect sensor returns more floor points (no dropouts) than one with 3x the dropouts
    assert exact["coverage"] >= noisy["coverage"]
    assert report["scales"][0]["noise"]["dropout_rate"] == 0.0
