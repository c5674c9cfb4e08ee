"""``omnideep baseline fit / eval`` end to end on the tiny labelled dataset."""

import json

import pytest

from omnideep.cli import main


@pytest.fixture(scope="module")
def stacked_model(tiny_labelled_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("baseline") / "stacked.skops"
    rc = main(["baseline", "fit", "--task", "freespace", "--data", str(tiny_labelled_dataset),
               "--set", "watershed_seeds=20", "--set", "region_repetitions=4", "--out", str(out)])
    assert rc == 0 and out.is_file()
    return out


def test_fit_then_eval_writes_scorer_json(stacked_model, tiny_labelled_dataset, tmp_path):
    out = tmp_path / "eval.json"
    assert main(["baseline", "eval", "--model", str(stacked_model), "--data", str(tiny_labelled_dataset),
                 "--json", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["method"] == "stacked" and result["frames"] == 12
    assert 0 <= result["freespace"]["fpr"] <= 1 and 0 <= result["freespace"]["tpr"] <= 1
    # Better than calling everything floor or everything obstacle.
    assert result["freespace"]["tpr"] - result["freespace"]["fpr"] > 0.3
    assert result["ms_per_frame"] > 0
    assert "error_at_0.2" in result["rejection"]


def test_fit_with_self_supervised_labels_and_unknown_setting(tiny_labelled_dataset, tmp_path, capsys):
    out = tmp_path / "bp.skops"
    assert main(["baseline", "fit", "--task", "freespace", "--method", "backprojection", "--label-source", "rangecam",
                 "--data", str(tiny_labelled_dataset), "--set", "region_repetitions=2", "--out", str(out)]) == 0
    assert json.loads(capsys.readouterr().out)["label_source"] == "rangecam"
    rc = main(["baseline", "fit", "--task", "freespace", "--data", str(tiny_labelled_dataset),
               "--set", "no_such_setting=1", "--out", str(tmp_path / "x.skops")])
    assert rc == 2 and "no_such_setting" in capsys.readouterr().err


def test_unknown_method_and_bad_model_file_are_clear_errors(tiny_labelled_dataset, tmp_path, capsys):
    rc = main(["baseline", "fit", "--task", "freespace", "--method", "nope", "--data", str(tiny_labelled_dataset),
               "--out", str(tmp_path / "m.skops")])
    assert rc == 2 and "unknown method 'nope'" in capsys.readouterr().err
    bad = tmp_path / "bad.skops"
    bad.write_bytes(b"not a zip")
    rc = main(["baseline", "eval", "--model", str(bad), "--data", str(tiny_labelled_dataset), "--json", str(tmp_path / "o.json")])
    assert rc == 2 and "not a skops baseline file" in capsys.readouterr().err
