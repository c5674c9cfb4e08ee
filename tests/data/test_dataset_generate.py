"""Generation: determinism, resumability, sharding across machines, seeding contract."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from dataset_helpers import dataset_files

from omnideep.data.config import sequence_seed
from omnideep.data.generate import SplitWorld, generate_dataset, owned_shards, plan_dataset
from omnideep.data.manifest import shard_path


def test_plan_cuts_sequences_into_shards(tiny_config):
    plan = plan_dataset(tiny_config)
    assert [(s.index, s.building, s.first_frame, s.frames) for s in plan.sequences] == [(0, 0, 0, 6), (1, 1, 6, 6)]
    assert [s.spans for s in plan.shards] == [((0, 0, 4),), ((0, 4, 6), (1, 0, 2)), ((1, 2, 6),)]


def test_plan_with_a_short_last_sequence_and_shard(tiny_config):
    plan = plan_dataset(tiny_config.with_overrides(frames=9))
    assert [s.frames for s in plan.sequences] == [6, 3]
    assert [s.frames for s in plan.shards] == [4, 4, 1]


def test_owned_shards_are_disjoint_and_cover_everything():
    parts = [owned_shards(10, i, 3) for i in range(3)]
    assert sorted(sum(parts, [])) == list(range(10))
    with pytest.raises(ValueError, match="shard_index"):
        owned_shards(10, 3, 3)


def test_same_config_and_seed_give_identical_bytes(tiny_config, tiny_dataset, tmp_path):
    generate_dataset(tiny_config, tmp_path / "again")
    assert dataset_files(tmp_path / "again") == dataset_files(tiny_dataset)


def test_fewer_frames_give_the_same_first_shard_and_another_seed_changes_it(tiny_config, tiny_dataset, tmp_path):
    generate_dataset(tiny_config.with_overrides(frames=4), tmp_path / "f4")
    first = shard_path(tiny_dataset, 0).read_bytes()
    assert shard_path(tmp_path / "f4", 0).read_bytes() == first
    generate_dataset(tiny_config.with_overrides(frames=4, seed=1), tmp_path / "s1")
    assert shard_path(tmp_path / "s1", 0).read_bytes() != first


def test_a_deleted_shard_is_the_only_one_rewritten(tiny_config, tiny_dataset, tmp_path):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    shard_path(root, 1).unlink()
    before = {p: p.stat().st_mtime_ns for p in root.rglob("*.npz")}
    result = generate_dataset(tiny_config, root)
    assert result.written == [1] and result.skipped == [0, 2] and result.complete
    assert all(p.stat().st_mtime_ns == t for p, t in before.items())
    assert dataset_files(root) == dataset_files(tiny_dataset)


def test_a_corrupted_shard_is_rewritten(tiny_config, tiny_dataset, tmp_path):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    data = bytearray(shard_path(root, 2).read_bytes())
    data[100] ^= 0xFF
    shard_path(root, 2).write_bytes(bytes(data))
    assert generate_dataset(tiny_config, root).written == [2]
    assert dataset_files(root) == dataset_files(tiny_dataset)


def test_an_interrupted_run_leaves_no_partial_shard_and_resumes(tiny_config, tiny_dataset, tmp_path, monkeypatch):
    root = tmp_path / "d"
    calls = {"n": 0}
    real = SplitWorld.frames

    def flaky(self, sequence, start, stop):
        for frame in real(self, sequence, start, stop):
            calls["n"] += 1
            if calls["n"] == 6:  # inside shard 1
                raise KeyboardInterrupt
            yield frame

    monkeypatch.setattr(SplitWorld, "frames", flaky)
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(tiny_config, root)
    monkeypatch.undo()
    names = sorted(p.name for p in (root / "shards").iterdir())
    assert names == ["shard-00000.json", "shard-00000.npz"], names  # no temp file, no shard 1
    result = generate_dataset(tiny_config, root)
    assert result.written == [1, 2] and result.skipped == [0]
    assert dataset_files(root) == dataset_files(tiny_dataset)


def test_shared_folder_runs_combine_into_the_full_dataset(tiny_config, tiny_dataset, tmp_path):
    root = tmp_path / "shared"
    first = generate_dataset(tiny_config, root, shard_index=1, num_shards=2)
    assert first.written == [1] and not first.complete
    manifest = json.loads((root / "manifest.json").read_text())
    assert manifest["complete"] is False and manifest["missing_shards"] == ["shard-00000", "shard-00002"]
    assert manifest["checksum"] is None
    second = generate_dataset(tiny_config, root, shard_index=0, num_shards=2)
    assert second.written == [0, 2] and second.complete
    assert dataset_files(root) == dataset_files(tiny_dataset)


def test_separate_machines_merge_by_copying_and_rerunning(tiny_config, tiny_dataset, tmp_path):
    parts = []
    for i in range(3):
        part = tmp_path / f"machine{i}"
        result = generate_dataset(tiny_config, part, shard_index=i, num_shards=3)
        assert result.written == [i]
        parts.append(set(p.name for p in (part / "shards").glob("*.npz")))
    assert parts == [{"shard-00000.npz"}, {"shard-00001.npz"}, {"shard-00002.npz"}]  # disjoint
    merged = tmp_path / "merged"
    for i in range(3):
        shutil.copytree(tmp_path / f"machine{i}", merged, dirs_exist_ok=True)
    result = generate_dataset(tiny_config, merged)
    assert result.written == [] and result.skipped == [0, 1, 2] and result.complete
    assert dataset_files(merged) == dataset_files(tiny_dataset)


def test_a_folder_of_another_config_is_refused(tiny_config, tiny_dataset, tmp_path):
    root = tmp_path / "d"
    shutil.copytree(tiny_dataset, root)
    with pytest.raises(ValueError, match="another config"):
        generate_dataset(tiny_config.with_overrides(seed=5), root)


def test_frames_equal_simulate_sequence_of_the_sequence_seed(tiny_config):
    """Generation renders frames alone; they must be the simulator's own sequence frames."""
    from omnideep.sim.simulator import simulate_sequence

    plan = plan_dataset(tiny_config)
    seq = plan.sequences[1]
    world = SplitWorld(tiny_config)
    ours = list(world.frames(seq, 2, 5))
    ref = list(
        simulate_sequence(
            world.building(seq.building),
            tiny_config.rig,
            tiny_config.trajectory,
            seed=sequence_seed(tiny_config, seq.building, seq.index),
            sequence=seq.index,
        )
    )[2:5]
    for a, b in zip(ours, ref, strict=True):
        for name, value in b.arrays().items():
            np.testing.assert_array_equal(a.arrays()[name], value, err_msg=name)
        assert a.extra["building"] == seq.building
