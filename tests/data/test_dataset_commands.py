"""The dataset commands end to end through omnideep.cli.main: generate, inspect, preview, bench."""

from __future__ import annotations

import json

import numpy as np
import pytest

from omnideep.cli import main


@pytest.fixture(scope="module")
def tiny_yaml(repo_root):
    return str(repo_root / "configs" / "data" / "tiny.yaml")


def _inspect_json(path, capsys) -> tuple[int, dict]:
    capsys.readouterr()
    code = main(["inspect", str(path), "--json"])
    return code, json.loads(capsys.readouterr().out)


def test_generate_then_inspect_json_and_a_second_folder_gives_the_same_checksum(tiny_yaml, tmp_path, capsys):
    assert main(["generate", "--config", tiny_yaml, "--out", str(tmp_path / "a")]) == 0
    code, a = _inspect_json(tmp_path / "a", capsys)
    assert code == 0 and a["ok"] and a["frames"] == 12 and len(a["checksum"]) == 64
    assert {"split", "shards", "class_frequencies", "place_frequencies"} <= set(a)
    assert main(["generate", "--config", tiny_yaml, "--out", str(tmp_path / "b")]) == 0
    _, b = _inspect_json(tmp_path / "b", capsys)
    assert b["checksum"] == a["checksum"]
    # --seed changes the content, --frames the size
    assert main(["generate", "--config", tiny_yaml, "--out", str(tmp_path / "c"), "--seed", "3", "--frames", "5"]) == 0
    _, c = _inspect_json(tmp_path / "c", capsys)
    assert c["frames"] == 5 and c["checksum"] != a["checksum"] and c["seed"] == 3


def test_sharded_generate_and_inspect_exit_codes(tiny_yaml, tmp_path, capsys):
    out = str(tmp_path / "d")
    assert main(["generate", "--config", tiny_yaml, "--out", out, "--shard-index", "0", "--num-shards", "2"]) == 0
    assert "incomplete" in capsys.readouterr().out
    code, rep = _inspect_json(out, capsys)
    assert code == 1 and not rep["ok"] and any("shard-00001" in e for e in rep["errors"])
    assert main(["generate", "--config", tiny_yaml, "--out", out, "--shard-index", "1", "--num-shards", "2"]) == 0
    code, rep = _inspect_json(out, capsys)
    assert code == 0 and rep["frames"] == 12
    (tmp_path / "d" / "shards" / "shard-00002.npz").write_bytes(b"garbage")
    capsys.readouterr()
    assert main(["inspect", out]) == 1
    assert "shard-00002.npz" in capsys.readouterr().err


def test_generate_reports_bad_arguments(tiny_yaml, tmp_path, capsys):
    assert main(["generate", "--config", tiny_yaml, "--out", str(tmp_path), "--shard-index", "2", "--num-shards", "2"]) == 2
    assert "shard_index" in capsys.readouterr().err
    assert main(["generate", "--config", str(tmp_path / "none.yaml"), "--out", str(tmp_path)]) == 2
    assert "none.yaml" in capsys.readouterr().err


def _png_size(path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")


def test_preview_writes_a_png_from_a_config_and_from_a_dataset(tiny_yaml, tiny_dataset, tmp_path):
    assert main(["preview", "--config", tiny_yaml, "--out", str(tmp_path / "c.png"), "--frames", "2"]) == 0
    w, h = _png_size(tmp_path / "c.png")
    assert w > 1000 and h > 300
    assert main(["preview", "--data", str(tiny_dataset), "--out", str(tmp_path / "d.png"), "--frames", "3"]) == 0
    w3, h3 = _png_size(tmp_path / "d.png")
    assert w3 == w and h3 > h  # one more row


def test_select_diverse_shows_every_place_then_spreads():
    from omnideep.data.contact_sheet import select_diverse

    places = np.array([0] * 10 + [1] * 10 + [2] * 2 + [0] * 8 + [3] * 5)
    groups = np.repeat(np.arange(7), 5)
    picks = select_diverse(places, groups, 6)
    assert len(picks) == 6 and set(places[picks]) == {0, 1, 2, 3}
    assert len(set(groups[picks])) >= 5
    assert select_diverse(places[:3], groups[:3], 6) == [0, 1, 2]


def test_bench_sim_writes_frames_per_second(tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "sim", "--frames", "2", "--repeats", "2", "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["frames_per_s"] > 0 and result["repeats"] == 2 and result["frames"] == 2
    assert result["frames_per_cpu_s"] > 0 and result["cpu_ms_per_frame"] > 0
    assert result["omni_image"] == [256, 256] and result["threads"] == 1 and result["cpu"]
    assert "frames/s" in capsys.readouterr().out
