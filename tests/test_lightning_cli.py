"""``omnideep fit|validate|test|predict`` through LightningCLI on the real configs, made cheap.

The fixture composes the shipped ``configs/multitask.yaml`` (lightning-hydra-template style):
data paths point at the tiny labelled dataset, logs at ``tmp_path``, and only what makes the
run cheap is overridden (batch size, workers, frame counts; the network size for the full
fit -> validate -> test chain).
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml
from omnideep.models.perception_module import PerceptionModule, net_from_checkpoint

from omnideep.cli import main

pytestmark = pytest.mark.usefixtures("one_torch_thread")


def compose(repo_root: Path, data: Path, out: Path, name: str = "multitask.yaml", *, small_net: bool = False) -> Path:
    """The real config ``configs/<name>`` with data at ``data`` and logs under ``out``, written to ``out``."""
    config = yaml.safe_load((repo_root / "configs" / name).read_text())
    config["data"].update(
        train_dir=str(data), val_dir=str(data), test_dir=str(data), predict_dir=str(data),
        batch_size=2, num_workers=0, max_frames=4, eval_max_frames=2,
    )
    trainer = config["trainer"]
    trainer["default_root_dir"] = str(out)
    for logger in trainer["logger"]:
        logger["init_args"]["save_dir"] = str(out / logger["init_args"]["save_dir"])  # runs/...
    trainer["callbacks"] = [c for c in trainer["callbacks"] if not c["class_path"].endswith("RichProgressBar")]
    for callback in trainer["callbacks"]:
        if callback["class_path"].endswith("PredictionWriter"):
            callback["init_args"]["out_dir"] = str(out / "predictions")
    trainer["enable_progress_bar"] = False
    if small_net:
        config["model"]["net"]["init_args"].update(width=4, panorama_height=16, panorama_width=64)
    path = out / f"composed-{name}"
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(yaml.safe_dump(config))
    return path


def _metrics(run_dir: Path) -> dict[str, str]:
    rows = list(csv.DictReader((run_dir / "metrics.csv").open()))
    merged: dict[str, str] = {}
    for row in rows:
        merged.update({k: v for k, v in row.items() if v not in ("", None)})
    return merged


def test_fast_dev_run_of_the_multitask_config(repo_root, tiny_labelled_dataset, tmp_path):
    config = compose(repo_root, tiny_labelled_dataset, tmp_path)
    assert main(["fit", "--config", str(config), "--trainer.fast_dev_run=true"]) == 0


def test_fit_then_validate_and_test_the_checkpoint(repo_root, tiny_labelled_dataset, tmp_path):
    config = compose(repo_root, tiny_labelled_dataset, tmp_path, small_net=True)
    cheap = ["--trainer.max_epochs=1", "--trainer.limit_train_batches=2", "--trainer.limit_val_batches=1",
             "--trainer.log_every_n_steps=1"]
    assert main(["fit", "--config", str(config), *cheap]) == 0
    runs = tmp_path / "runs" / "multitask"
    ckpt = runs / "version_0" / "checkpoints" / "last.ckpt"
    assert ckpt.is_file()
    stored = torch.load(ckpt, map_location="cpu", weights_only=True)
    assert stored["net_config"]["panorama_width"] == 64
    module = PerceptionModule.load_from_checkpoint(ckpt, net=net_from_checkpoint(ckpt), weights_only=True)
    assert module.net.config == stored["net_config"]
    fitted = _metrics(runs / "version_0")
    assert "train/loss_epoch" in fitted and "val/semantic.pixel_accuracy" in fitted

    assert main(["validate", "--config", str(config), "--ckpt_path", str(ckpt)]) == 0
    assert main(["test", "--config", str(config), "--ckpt_path", str(ckpt)]) == 0
    validated, tested = _metrics(runs / "version_1"), _metrics(runs / "version_2")
    for key in ("freespace.fpr", "freespace.tpr", "semantic.miou", "layout.pixel_accuracy", "place.accuracy", "door.ap",
                "rejection.conflict.error_at_0.2", "rejection.ignorance.error_at_0"):
        assert 0.0 <= float(validated[f"val/{key}"]) <= 1.0, key
        assert 0.0 <= float(tested[f"test/{key}"]) <= 1.0, key
    # The same weights and frames give the same validation numbers in fit and validate.
    assert float(validated["val/loss"]) == pytest.approx(float(fitted["val/loss"]), rel=1e-4)

    assert main(["predict", "--config", str(config), "--ckpt_path", str(ckpt)]) == 0
    written = sorted((tmp_path / "predictions").glob("predictions-rank0-*.npz"))
    assert len(written) == 1  # eval_max_frames=2 frames, batch_size=2
    with np.load(written[0], allow_pickle=False) as pred:
        assert pred["semantic"].shape == (2, 256, 256) and pred["semantic"].max() <= 2
        assert pred["place_prob"].shape == (2, 4)
        assert pred["door_prob"].shape == (2, 64)


def test_print_config_shows_the_linked_door_bins_and_overrides(repo_root, capsys):
    with pytest.raises(SystemExit) as done:
        main(["fit", "--config", str(repo_root / "configs" / "multitask.yaml"), "--data.batch_size", "3", "--print_config"])
    assert done.value.code == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["data"]["batch_size"] == 3
    assert "door_bins" not in printed["data"]  # follows model.net.init_args.panorama_width
    assert printed["model"]["net"]["init_args"]["panorama_width"] == 256


@pytest.mark.parametrize("name", ["freespace.yaml", "semantic.yaml", "layout.yaml", "place.yaml", "door.yaml"])
def test_every_task_config_parses(repo_root, name, capsys):
    with pytest.raises(SystemExit) as done:
        main(["fit", "--config", str(repo_root / "configs" / name), "--print_config"])
    assert done.value.code == 0
    printed = yaml.safe_load(capsys.readouterr().out)
    assert printed["model"]["net"]["init_args"]["tasks"] == [name.removesuffix(".yaml")]


def test_a_camera_other_than_the_data_s_is_refused(repo_root, tiny_labelled_dataset, tmp_path):
    config = compose(repo_root, tiny_labelled_dataset, tmp_path, small_net=True)
    with pytest.raises(ValueError, match="differs from model.net.init_args.camera"):
        main(["fit", "--config", str(config), "--trainer.fast_dev_run=true", "--model.net.init_args.camera.xi=0.9"])


DDP_BUDGET_S = 60.0


@pytest.mark.skipif(os.environ.get("OMNIDEEP_TEST_DDP") != "1", reason=(
    "two-process CPU DDP took 62.8 s on the shared 2-core machine (load 17: two Lightning "
    "start-ups plus gloo), over the 60 s test budget; run with OMNIDEEP_TEST_DDP=1 (docs/training.md)"))
def test_ddp_with_two_cpu_processes(repo_root, tiny_labelled_dataset, tmp_path):
    config = compose(repo_root, tiny_labelled_dataset, tmp_path, small_net=True)
    cmd = [sys.executable, "-m", "omnideep", "fit", "--config", str(config), "--trainer.strategy=ddp",
           "--trainer.devices=2", "--trainer.accelerator=cpu", "--trainer.max_epochs=1",
           "--trainer.limit_train_batches=1", "--trainer.limit_val_batches=1"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    elapsed = time.perf_counter() - start
    assert done.returncode == 0, done.stderr[-3000:]
    assert (tmp_path / "runs" / "multitask" / "version_0" / "checkpoints" / "last.ckpt").is_file()
    print(f"DDP 2 x CPU fit: {elapsed:.1f} s")
