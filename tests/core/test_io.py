"""Atomic writes leave the old file or the new one, with ordinary permissions."""

from __future__ import annotations

import os
import stat

import pytest

from omnideep.io import atomic_write_bytes, atomic_write_text, sha256_bytes, sha256_file


def test_atomic_write_replaces_content_and_leaves_no_temp(tmp_path):
    target = tmp_path / "sub" / "a.json"
    atomic_write_text(target, "one")
    atomic_write_text(target, "two")
    assert target.read_text() == "two"
    assert [p.name for p in target.parent.iterdir()] == ["a.json"]


def test_atomic_write_has_umask_permissions(tmp_path):
    umask = os.umask(0o022)
    try:
        atomic_write_bytes(tmp_path / "f.bin", b"x")
    finally:
        os.umask(umask)
    assert stat.S_IMODE((tmp_path / "f.bin").stat().st_mode) == 0o644


def test_failed_write_keeps_the_old_file(tmp_path, monkeypatch):
    target = tmp_path / "keep.txt"
    atomic_write_text(target, "old")

    def boom(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", boom)
    with pytest.raises(OSError, match="disk full"):
        atomic_write_text(target, "new")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["keep.txt"]


def test_sha256_of_file_equals_sha256_of_bytes(tmp_path):
    atomic_write_bytes(tmp_path / "b", b"abc" * 1000)
    assert sha256_file(tmp_path / "b") == sha256_bytes(b"abc" * 1000)
