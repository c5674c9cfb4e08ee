"""Calibrated model vs the laser-fitted regression, measured (omnideep.runtime.metric_study)."""

from __future__ import annotations

import json

import pytest
from runtime_helpers import tiny_run_config

from omnideep.cli import main
from omnideep.runtime.metric_study import metric_study


def test_metric_study_scores_both_models_on_other_buildings():
    config = tiny_run_config(perception="onnx")
    result, regression = metric_study(config, fit_seeds=[1, 2], test_seeds=[3], fit_frames=6, test_frames=3)
    for name in ("calibrated", "regression_errors"):
        e = result[name]
        assert e["beams"] > 100 and 0.0 <= e["median_abs_m"] <= e["p75_abs_m"]
        assert 0.0 <= e["within_0.1m"] <= 1.0
    assert regression.samples >= result["fit"]["pairs"] > 0 and regression.inliers <= regression.samples
    with pytest.raises(ValueError, match="overlap"):
        metric_study(config, fit_seeds=[1, 2], test_seeds=[2], fit_frames=2, test_frames=2)


def test_bench_metric_cli_writes_the_regression_and_the_figures(tmp_path, capsys):
    code = main(["bench", "metric", "--fit-frames", "6", "--test-frames", "3", "--fit-seeds", "1", "2",
                 "--test-seeds", "3", "--save", str(tmp_path / "reg.json"), "--json", str(tmp_path / "m.json")])
    assert code == 0
    assert "regression" in capsys.readouterr().out
    assert json.loads((tmp_path / "m.json").read_text())["test"]["frames"] == 3
    assert len(json.loads((tmp_path / "reg.json").read_text())["coef"]) == 4
    assert main(["bench", "metric", "--fit-seeds", "1", "--test-seeds", "1"]) == 2
