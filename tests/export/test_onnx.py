"""ONNX export, runtime and the export / eval / bench onnx commands, on a small untrained net."""

from __future__ import annotations

import json

import numpy as np
import onnx
import pytest
import torch
from omnideep.export.onnx import METADATA_KEY, VERSION_KEY, export_onnx, read_metadata
from omnideep.export.runtime import PerceptionRuntime, decisions
from omnideep.models.small_cnn import small_perception_net

from omnideep.cli import main
from omnideep.sim.omnicam import default_omni_camera
from omnideep.sim.simulator import RigConfig

#: The default rig's camera (configs/data/tiny.yaml), so the eval test can use the tiny dataset.
CAMERA = RigConfig().camera


@pytest.fixture(scope="module")
def net():
    torch.manual_seed(0)
    n = small_perception_net(camera=CAMERA, width=8, panorama_size=(32, 128)).eval()
    # Non-trivial BatchNorm statistics, so parity covers them.
    for m in n.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.2, 0.2)
            m.running_var.uniform_(0.5, 2.0)
    return n


@pytest.fixture(scope="module")
def exported(net, tmp_path_factory):
    return export_onnx(net, tmp_path_factory.mktemp("onnx") / "model.onnx")


def test_onnx_matches_torch_within_1e4(net, exported):
    rt = PerceptionRuntime(exported, camera=CAMERA)
    rng = np.random.default_rng(1)
    for batch in (1, 3):  # the batch axis is dynamic
        x = rng.random((batch, 3, CAMERA.height, CAMERA.width), dtype=np.float32)
        got = rt.logits(x)
        with torch.no_grad():
            ref = net(torch.from_numpy(x))
        assert tuple(got) == net.output_names
        for k in ref:
            assert got[k].shape == tuple(ref[k].shape)
            assert np.abs(got[k] - ref[k].numpy()).max() <= 1e-4, k


def test_model_is_opset_17_checked_and_carries_metadata(net, exported):
    model = onnx.load(str(exported))
    assert {o.domain: o.version for o in model.opset_import}[""] == 17
    onnx.checker.check_model(model, full_check=True)
    assert "GridSample" in {n.op_type for n in model.graph.node}
    props = {p.key for p in model.metadata_props}
    assert {METADATA_KEY, VERSION_KEY} <= props
    meta = read_metadata(exported)
    assert meta["camera"] == CAMERA.to_dict()
    assert meta["outputs"]["semantic"] == ["floor", "vertical", "clutter"]
    assert meta["input"]["shape"] == ["B", 3, CAMERA.height, CAMERA.width]
    assert meta["config"] == json.loads(json.dumps(net.config))
    assert meta["omnideep_version"] != ""


def test_runtime_rejects_another_camera_and_bad_images(exported):
    other = default_omni_camera(CAMERA.width, xi=0.7)
    with pytest.raises(ValueError, match=r"another camera.*xi: model 0\.85, given 0\.7"):
        PerceptionRuntime(exported, camera=other)
    with pytest.raises(ValueError, match="another camera"):
        PerceptionRuntime(exported, camera=default_omni_camera(128))
    rt = PerceptionRuntime(exported, camera=CAMERA.to_dict())
    with pytest.raises(ValueError, match=r"\(256, 256, 3\).*\(64, 64, 3\)"):
        rt(np.zeros((64, 64, 3), np.uint8))
    with pytest.raises(FileNotFoundError):
        PerceptionRuntime(exported.parent / "missing.onnx")


def test_runtime_outputs_and_probabilities_per_frame(exported):
    rt = PerceptionRuntime(exported)
    rgb = np.random.default_rng(0).integers(
        0, 256, (CAMERA.height, CAMERA.width, 3), dtype=np.uint8
    )
    logits = rt(rgb)
    assert logits["semantic"].shape == (3, 256, 256) and logits["place"].shape == (4,)
    assert logits["door"].shape == (128,) and logits["door_state"].shape == (2, 128)
    batched = rt(np.stack([rgb, rgb]))
    assert np.allclose(batched["semantic"][1], logits["semantic"], atol=1e-6)
    probs = rt.probabilities(rgb)
    assert np.allclose(probs["semantic"].sum(0), 1.0, atol=1e-5)
    assert np.allclose(probs["place"].sum(), 1.0, atol=1e-5)
    assert probs["semantic_pref"].min() >= 0 and probs["semantic_pref"].max() <= 1
    pred = decisions(probs)
    assert pred["freespace"].shape == (256, 256) and pred["freespace"].dtype == np.uint8
    assert pred["conflict"].shape == pred["ignorance"].shape == (256, 256)
    assert np.array_equal(pred["semantic"], probs["semantic"].argmax(0))
    assert pred["place"].shape == () and pred["door_state"].shape == (128,)


def test_export_command_from_a_checkpoint_with_parity_check(net, tmp_path, capsys):
    ckpt = tmp_path / "last.ckpt"
    torch.save(
        {
            "state_dict": {f"net.{k}": v for k, v in net.state_dict().items()},
            "net_config": net.config,
        },
        ckpt,
    )
    out = tmp_path / "m.onnx"
    # The TorchScript exporter keeps this test quick; the dynamo path is the fixture's.
    assert main(["export", "--ckpt", str(ckpt), "--out", str(out), "--check", "--no-dynamo"]) == 0
    text = capsys.readouterr().out
    assert "parity: max abs difference" in text and "ok" in text
    assert read_metadata(out)["config"]["width"] == 8
    assert main(["export", "--ckpt", str(tmp_path / "none.ckpt"), "--out", str(out)]) == 2
    assert "not found" in capsys.readouterr().err


def test_bench_onnx_reports_median_ms_at_1_and_2_threads(exported, tmp_path):
    out = tmp_path / "bench.json"
    assert (
        main(["bench", "onnx", str(exported), "--runs", "3", "--warmup", "1", "--json", str(out)])
        == 0
    )
    result = json.loads(out.read_text())
    assert set(result["by_threads"]) == {"1", "2"}
    assert result["median_ms"] == result["by_threads"]["1"]["median_ms"] > 0


def test_eval_writes_the_documented_keys(net, exported, tiny_labelled_dataset, tmp_path):
    out = tmp_path / "eval.json"
    ckpt = tmp_path / "same.ckpt"  # the weights the ONNX file was exported from, for MC-dropout
    torch.save({"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "net_config": net.config}, ckpt)
    assert (
        main(
            [
                "eval",
                "--model",
                str(exported),
                "--data",
                str(tiny_labelled_dataset),
                "--json",
                str(out),
                "--max-frames",
                "4",
                "--regions",
                "--mc-dropout",
                str(ckpt),
                "--mc-samples",
                "2",
            ]
        )
        == 0
    )
    result = json.loads(out.read_text())
    for path in (
        "freespace.fpr",
        "freespace.tpr",
        "semantic.pixel_accuracy",
        "semantic.miou",
        "layout.pixel_accuracy",
        "place.accuracy",
        "rejection.error_at_0",
        "rejection.error_at_0.2",
    ):
        head, _, tail = path.partition(".")
        assert isinstance(result[head][tail], float), path
    assert "ap" in result["door"]  # None when the 4 frames see no door
    assert result["rejection"]["score"] == "ignorance"
    assert {"ignorance", "conflict", "confidence", "entropy", "mc_dropout"} <= set(result["rejection"]["by"])
    sem = result["semantic_rejection"]
    assert sem["score"] == "ignorance" and set(sem["by"]) == {"ignorance", "conflict", "confidence"}
    assert isinstance(sem["error_at_0"], float) and isinstance(sem["error_at_0.2"], float)
    region = result["region_rejection"]
    assert set(region["by"]) == {"ignorance", "conflict"} and region["alpha"] == 0.2
    assert 0.0 <= region["error_at_0"] <= 1.0 and region["samples"] > 0
    assert result["latency_ms"] > 0 and result["data"]["frames"] == 4
