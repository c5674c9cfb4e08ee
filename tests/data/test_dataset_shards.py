"""The shard format: round trip, reproducible bytes, validation, atomic writes."""

from __future__ import annotations

import zipfile
from dataclasses import fields

import numpy as np
import pytest

from omnideep.data.shards import (
    FIELD_SPECS,
    ShardError,
    encode_shard,
    read_shard,
    read_shard_arrays,
    write_shard,
)
from omnideep.frame import Frame
from omnideep.io import sha256_file


def _assert_frames_equal(a: Frame, b: Frame) -> None:
    for f in fields(Frame):
        if f.name == "extra":
            assert sorted(a.extra) == sorted(b.extra)
            for k in a.extra:
                np.testing.assert_array_equal(a.extra[k], b.extra[k])
            continue
        va, vb = np.asarray(getattr(a, f.name)), np.asarray(getattr(b, f.name))
        np.testing.assert_array_equal(va.reshape(-1, 7) if f.name == "doors" else va, vb, err_msg=f.name)


def test_round_trip_preserves_every_field(tmp_path, frames):
    info = write_shard(tmp_path / "s.npz", frames)
    assert info.frames == len(frames) and info.sha256 == sha256_file(tmp_path / "s.npz")
    back = read_shard(tmp_path / "s.npz")
    assert len(back) == len(frames)
    for a, b in zip(frames, back, strict=True):
        _assert_frames_equal(a, b)
    # ragged doors: frame i had i % 3 doors
    assert [len(f.doors) for f in back] == [i % 3 for i in range(len(frames))]


def test_stored_dtypes_and_shapes_follow_the_spec(tmp_path, frames):
    write_shard(tmp_path / "s.npz", frames)
    arrays = read_shard_arrays(tmp_path / "s.npz")
    for name, spec in FIELD_SPECS.items():
        assert arrays[name].dtype == spec.dtype, name
    assert arrays["omni_rgb"].shape == (5, 16, 16, 3)
    assert arrays["place"].shape == (5,)
    assert arrays["doors_offsets"].tolist() == [0, 0, 1, 3, 3, 4]


def test_np_load_reads_a_shard_without_pickles(tmp_path, frames):
    write_shard(tmp_path / "s.npz", frames)
    with np.load(tmp_path / "s.npz", allow_pickle=False) as npz:
        assert "omni_semantic" in npz.files and "extra.building" in npz.files


def test_same_frames_give_identical_bytes_with_fixed_zip_metadata(frames):
    (a, da), (b, db) = encode_shard(frames), encode_shard(frames)
    assert a == b and da == db
    import io

    with zipfile.ZipFile(io.BytesIO(a)) as zf:
        assert {i.date_time for i in zf.infolist()} == {(1980, 1, 1, 0, 0, 0)}


def test_different_content_changes_bytes(frames):
    before, digest = encode_shard(frames)
    frames[2].omni_rgb[0, 0, 0] ^= 1
    after, digest2 = encode_shard(frames)
    assert after != before and digest2 != digest


def test_wrong_shape_is_refused_naming_frame_and_field(frames):
    frames[3].omni_range = np.zeros((15, 16), np.float32)
    with pytest.raises(ShardError, match=r"frame 3 field 'omni_range'.*\(15, 16\)"):
        encode_shard(frames)


def test_wrong_laser_length_is_refused(frames):
    frames[0].laser = np.zeros(180, np.float32)
    with pytest.raises(ShardError, match=r"'laser'.*\(181,\)"):
        encode_shard(frames)


def test_extra_fields_must_agree_across_frames(frames):
    frames[1].extra = {}
    with pytest.raises(ShardError, match="frame 1 has extra fields"):
        encode_shard(frames)


def test_reader_names_the_shard_and_field_with_a_wrong_dtype(tmp_path, frames):
    from omnideep.data.shards import encode_npz, frames_to_arrays

    arrays = frames_to_arrays(frames)
    arrays["omni_semantic"] = arrays["omni_semantic"].astype(np.int64)
    (tmp_path / "bad.npz").write_bytes(encode_npz(arrays)[0])
    with pytest.raises(ShardError, match=r"bad\.npz: field 'omni_semantic' has dtype int64"):
        read_shard_arrays(tmp_path / "bad.npz")


def test_reader_names_a_truncated_shard(tmp_path, frames):
    data, _ = encode_shard(frames)
    (tmp_path / "cut.npz").write_bytes(data[: len(data) // 2])
    with pytest.raises(ShardError, match=r"cut\.npz"):
        read_shard_arrays(tmp_path / "cut.npz")


def test_interrupted_write_leaves_no_partial_shard(tmp_path, frames, monkeypatch):
    import omnideep.io

    def boom(fd):
        raise KeyboardInterrupt

    monkeypatch.setattr(omnideep.io.os, "fsync", boom)
    with pytest.raises(KeyboardInterrupt):
        write_shard(tmp_path / "s.npz", frames)
    assert list(tmp_path.iterdir()) == []


def test_content_digest_ignores_compression_but_tracks_content(tmp_path, frames):
    from omnideep.data.shards import content_digest

    info = write_shard(tmp_path / "s.npz", frames)
    assert content_digest(tmp_path / "s.npz") == info.content_sha256
    # the same entries stored without compression: other bytes, same content digest
    with zipfile.ZipFile(tmp_path / "s.npz") as src, zipfile.ZipFile(tmp_path / "stored.npz", "w") as dst:
        for item in src.infolist():
            dst.writestr(item.filename, src.read(item), compress_type=zipfile.ZIP_STORED)
    assert sha256_file(tmp_path / "stored.npz") != info.sha256
    assert content_digest(tmp_path / "stored.npz") == info.content_sha256


def test_a_flipped_byte_is_caught(tmp_path, frames):
    info = write_shard(tmp_path / "s.npz", frames)
    data = bytearray((tmp_path / "s.npz").read_bytes())
    data[len(data) // 3] ^= 0xFF
    (tmp_path / "s.npz").write_bytes(bytes(data))
    with pytest.raises(ShardError, match=r"s\.npz"):
        read_shard_arrays(tmp_path / "s.npz")
    assert sha256_file(tmp_path / "s.npz") != info.sha256


def test_memory_layout_does_not_change_the_bytes():
    from omnideep.data.shards import encode_npz

    a = np.arange(12, dtype=np.float32).reshape(3, 4)
    assert encode_npz({"a": a}) == encode_npz({"a": np.asfortranarray(a)})


def test_floor_plan_round_trip_keeps_scalars_scalar(tmp_path):
    from omnideep.data.manifest import FloorPlan, read_floor_plan
    from omnideep.data.shards import encode_npz

    place = np.full((4, 6), 255, np.uint8)
    place[1:3, 1:5] = 1
    plan = FloorPlan(place, place != 255, (1.5, -2.0), 0.05, np.ones((2, 7)), np.zeros((3, 3)), np.zeros((1, 4)))
    (tmp_path / "b.npz").write_bytes(encode_npz(plan.arrays())[0])
    back = read_floor_plan(tmp_path / "b.npz")
    assert back.origin == (1.5, -2.0) and back.resolution == 0.05
    np.testing.assert_array_equal(back.place_map, place)
    assert back.extent == pytest.approx((1.5, 1.8, -2.0, -1.8))
