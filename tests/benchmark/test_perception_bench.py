"""bench perception: config checks, the per-task tables, a resumable run on the tiny world, the report."""

from __future__ import annotations

import json

import pytest
import torch
import yaml

from omnideep.benchmark import perception as bench
from omnideep.benchmark.perception import load_bench_config, run_perception_bench, summarise
from omnideep.benchmark.report import headline_rows, write_report

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def _write(tmp_path, data) -> str:
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_config_errors_name_the_field(tmp_path):
    with pytest.raises(ValueError, match="unknown field.*'bogus'"):
        load_bench_config(_write(tmp_path, {"bogus": 1}))
    with pytest.raises(ValueError, match="repeated: \\['a'\\]"):
        load_bench_config(_write(tmp_path, {"learned": [{"name": "a", "checkpoint": "x"}, {"name": "a", "checkpoint": "y"}]}))
    with pytest.raises(ValueError, match="unknown task 'sky'"):
        load_bench_config(_write(tmp_path, {"train": {"train": "d"}, "baselines": [{"task": "sky", "method": "m"}]}))
    with pytest.raises(ValueError, match="train split 'other'"):
        load_bench_config(_write(tmp_path, {"train": {"train": "d"}, "baselines": [{"task": "door", "method": "m", "train": "other"}]}))
    with pytest.raises(FileNotFoundError):
        load_bench_config(tmp_path / "none.yaml")


def _result(fpr, tpr, acc, cpu_ms, rejection=None):
    out = {"freespace": {"fpr": fpr, "tpr": tpr}, "latency_cpu_ms": cpu_ms, "ms_per_frame": cpu_ms * 2}
    if acc is not None:
        out["semantic"] = {"pixel_accuracy": acc, "miou": acc - 0.1}
    if rejection:
        out["rejection"] = {"by": rejection}
    return out


def test_summarise_ranks_each_task_and_divides_the_speeds():
    entries = {"net": {"kind": "learned"}, "a": {"kind": "engineered", "task": "freespace"},
               "b": {"kind": "engineered", "task": "freespace"}, "s": {"kind": "engineered", "task": "semantic"}}
    results = {
        "net": {"test": _result(0.02, 0.95, 0.90, 5.0, {"ignorance": {"error_at_0": 0.05, "error_at_0.2": 0.01}})},
        "a": {"test": _result(0.10, 0.90, None, 100.0) | {"cpu_ms_per_frame": 100.0}},
        "b": {"test": _result(0.03, 0.80, None, 50.0) | {"cpu_ms_per_frame": 50.0}},
        "s": {"test": {"semantic": {"pixel_accuracy": 0.85, "miou": 0.6}, "cpu_ms_per_frame": 400.0}},
    }
    tasks = summarise(results, entries, ["test"])["tasks"]
    free = tasks["freespace"]
    # f = (2 FPR + FNR) / 3: a = (0.2 + 0.1) / 3 = 0.1, b = (0.06 + 0.2) / 3 = 0.0867 -> b is better
    assert free["best"]["engineered"]["test"] == "b" and free["best"]["learned"]["test"] == "net"
    assert free["speedup"] == pytest.approx(50.0 / 5.0)
    assert [r["name"] for r in tasks["semantic"]["rows"]] == ["net", "s"]  # a, b are free-space methods
    assert tasks["semantic"]["speedup"] == pytest.approx(400.0 / 5.0)
    assert tasks["rejection"]["rows"][0]["name"] == "net [ignorance]"
    assert tasks["place"]["rows"] == [] and tasks["place"]["speedup"] is None


@pytest.fixture(scope="module")
def tiny_bench(tiny_labelled_dataset, tmp_path_factory):
    from omnideep.models.perception import PerceptionNet

    from omnideep.sim.simulator import RigConfig

    tmp = tmp_path_factory.mktemp("bench")
    torch.manual_seed(0)
    net = PerceptionNet(camera=RigConfig().camera.to_dict(), width=4, panorama_height=32, panorama_width=64,
                        dropout=0.2)
    ckpt = tmp / "net.ckpt"
    torch.save({"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "net_config": net.config}, ckpt)
    config = {
        "splits": {"test": str(tiny_labelled_dataset), "shift": str(tmp / "not-generated")},
        "train": {"train": str(tiny_labelled_dataset)},
        "zind": str(tmp / "no-tour"),
        "per_sequence": 2,
        "mc_samples": 2,
        "learned": [{"name": "net", "checkpoint": str(ckpt)}, {"name": "untrained", "checkpoint": str(tmp / "x.ckpt")}],
        "baselines": [{"task": "freespace", "method": "backprojection", "max_frames": 4}],
    }
    work = tmp / "work"
    summary = run_perception_bench(load_bench_config(_write(tmp, config)), work, log=lambda _: None)
    return summary, config, work, tmp


def test_tiny_run_scores_both_kinds_and_notes_what_is_missing(tiny_bench):
    summary, _, work, _ = tiny_bench
    assert summary["splits"] == ["test"]
    notes = " ".join(summary["notes"])
    assert "split shift" in notes and "no zind_data.json" in notes and "x.ckpt not found" in notes
    free = summary["tasks"]["freespace"]
    assert free["best"]["learned"]["test"] == "net"
    assert free["best"]["engineered"]["test"] == "freespace-backprojection"
    row = next(r for r in free["rows"] if r["name"] == "net")
    assert row["test"]["frames"] == 4 and row["test"]["cpu_ms"] > 0 and row["test"]["size_bytes"] > 0
    scores = {r.get("score") for r in summary["tasks"]["rejection"]["rows"] if r["entry"] == "net"}
    assert {"mc_dropout", "entropy", "confidence", "ignorance"} <= scores
    assert free["speedup"] is not None and free["speedup"] > 0
    assert len(list((work / "models").glob("*.skops"))) == 1 and len(list((work / "onnx").glob("*.onnx"))) == 1
    json.dumps(summary, allow_nan=False)  # strict JSON


def test_a_second_run_reuses_every_result(tiny_bench, monkeypatch):
    summary, config, work, tmp = tiny_bench

    def fail(*args, **kwargs):
        raise AssertionError("recomputed a cached step")

    monkeypatch.setattr("omnideep.commands.eval.evaluate", fail)
    monkeypatch.setattr("omnideep.commands.baseline.evaluate_baseline", fail)
    monkeypatch.setattr("omnideep.commands.baseline.fit_baseline", fail)
    again = run_perception_bench(load_bench_config(_write(tmp, config)), work, log=lambda _: None)
    assert again["tasks"] == summary["tasks"]


def test_report_quotes_the_json(tiny_bench, tmp_path):
    summary, *_ = tiny_bench
    summary = summary | {"benchmark": "perception"}
    results = tmp_path / "r.json"
    results.write_text(json.dumps(summary))
    out = write_report(results, tmp_path / "docs" / "benchmark.md")
    text = out.read_text()
    net = next(r for r in summary["tasks"]["freespace"]["rows"] if r["name"] == "net")["test"]
    assert f"{net['fpr']:.3f} / {net['tpr']:.3f}" in text
    for key in ("roc", "risk", "speed"):
        assert (tmp_path / "docs" / "figures" / f"benchmark_{key}.png").stat().st_size > 1000
        assert f"figures/benchmark_{key}.png" in text
    head = headline_rows(summary)
    assert head[0][:2] == ["task", "metric"] and [r[0] for r in head[1:]][:2] == ["freespace", "semantic"]
    with pytest.raises(ValueError, match="not a `bench perception` result"):
        (tmp_path / "bad.json").write_text("{}")
        write_report(tmp_path / "bad.json", tmp_path / "x.md")


def test_entry_digest_changes_with_its_settings():
    a = bench.BaselineEntry(task="door", method="m")
    b = bench.BaselineEntry(task="door", method="m", max_frames=10)
    assert bench._digest(a.__dict__) != bench._digest(b.__dict__)
