"""inspect: a good dataset passes with statistics; every kind of damage is named."""

from __future__ import annotations

import json
import shutil

import pytest

from omnideep.data.inspect import inspect_dataset, inspect_root
from omnideep.data.manifest import building_path, shard_path


@pytest.fixture
def copy(tiny_dataset, tmp_path):
    root = tmp_path / "tiny"
    shutil.copytree(tiny_dataset, root)
    return root


def test_a_complete_dataset_passes_with_statistics(tiny_dataset):
    rep = inspect_dataset(tiny_dataset)
    assert rep["ok"], rep["errors"]
    assert rep["frames"] == 12 and rep["shards"] == 3 and rep["sequences"] == 2 and rep["buildings"] == 2
    manifest = json.loads((tiny_dataset / "manifest.json").read_text())
    assert rep["checksum"] == manifest["checksum"]
    for key in ("class_frequencies", "layout_frequencies", "place_frequencies"):
        assert sum(rep[key].values()) == pytest.approx(1.0)
    assert rep["class_frequencies"]["floor"] > 0 and rep["class_frequencies"]["vertical"] > 0
    assert sum(rep["styles"].values()) == 12 and set(rep["styles"]) == {"office", "lab"}


def test_a_corrupted_shard_is_named(copy):
    data = bytearray(shard_path(copy, 1).read_bytes())
    data[len(data) // 2] ^= 0x01
    shard_path(copy, 1).write_bytes(bytes(data))
    rep = inspect_dataset(copy)
    assert not rep["ok"]
    assert any("shard-00001.npz" in e and "checksum mismatch" in e for e in rep["errors"]), rep["errors"]
    assert not any("shard-00000" in e or "shard-00002" in e for e in rep["errors"])
    assert rep["checksum"] is None  # no checksum is given for data that is not all there


def test_a_missing_shard_is_named(copy):
    shard_path(copy, 2).unlink()
    rep = inspect_dataset(copy)
    assert not rep["ok"] and any("shard-00002.npz" in e and "missing" in e for e in rep["errors"])


def test_a_missing_building_is_named(copy):
    building_path(copy, 1).unlink()
    rep = inspect_dataset(copy)
    assert not rep["ok"] and any("building-0001.npz" in e for e in rep["errors"])


def test_a_shard_with_a_wrong_field_is_named_even_with_matching_checksums(copy):
    """A shard rewritten (with its manifest checksums updated) but with another dtype."""
    from omnideep.data.shards import encode_npz, read_npz
    from omnideep.io import sha256_bytes

    arrays, _ = read_npz(shard_path(copy, 0))
    arrays["omni_layout"] = arrays["omni_layout"].astype("int16")
    data, content = encode_npz(arrays)
    shard_path(copy, 0).write_bytes(data)
    manifest = json.loads((copy / "manifest.json").read_text())
    manifest["shards"][0].update(sha256=sha256_bytes(data), content_sha256=content)
    (copy / "manifest.json").write_text(json.dumps(manifest))
    rep = inspect_dataset(copy)
    assert any("shard-00000.npz" in e and "omni_layout" in e and "int16" in e for e in rep["errors"]), rep["errors"]


def test_a_missing_or_broken_manifest_is_named(copy):
    (copy / "manifest.json").write_text("{not json")
    rep = inspect_dataset(copy)
    assert not rep["ok"] and "manifest.json" in rep["errors"][0] and "not valid JSON" in rep["errors"][0]
    (copy / "manifest.json").unlink()
    rep = inspect_root(copy)
    assert not rep["ok"] and "manifest.json" in rep["errors"][0]


def test_an_incomplete_dataset_names_its_missing_shards(tiny_config, tmp_path):
    from omnideep.data.generate import generate_dataset

    generate_dataset(tiny_config, tmp_path / "part", shard_index=0, num_shards=3)
    rep = inspect_dataset(tmp_path / "part")
    assert not rep["ok"]
    assert any("incomplete" in e and "shard-00001" in e and "shard-00002" in e for e in rep["errors"])


def test_a_folder_of_splits_reports_each_and_catches_shared_buildings(tiny_dataset, tmp_path):
    shutil.copytree(tiny_dataset, tmp_path / "a")
    shutil.copytree(tiny_dataset, tmp_path / "b")
    rep = inspect_root(tmp_path)
    assert rep["frames"] == 24 and set(rep["splits"]) == {"tiny", "b"}
    assert not rep["ok"]
    assert any("appears twice" in e for e in rep["errors"])
    assert any("share building seed" in e for e in rep["errors"])


def test_a_manifest_with_a_malformed_row_is_named(copy):
    manifest = json.loads((copy / "manifest.json").read_text())
    del manifest["shards"][1]["content_sha256"]
    (copy / "manifest.json").write_text(json.dumps(manifest))
    rep = inspect_dataset(copy)
    assert not rep["ok"] and "manifest.json" in rep["errors"][0] and "shards[1]" in rep["errors"][0]
