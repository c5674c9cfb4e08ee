import json

import numpy as np
import pytest
from omnideep.baselines.semantic.forest_sweep import (
    main,
    pixel_accuracy,
    pixel_counts,
    predictor_sweep,
    superpixel_confusion,
    tree_prefix_accuracy,
)

from omnideep.classes import IGNORE


def _blobs(n: int = 300, seed: int = 0):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 3, n)
    x = rng.normal(0, 1, (n, 6)) + y[:, None] * np.array([1.0, 0.5, 0, 0, 0, 0])
    counts = np.zeros((n, 3), np.int64)
    counts[np.arange(n), y] = rng.integers(1, 50, n)
    return x, y, counts


def test_pixel_counts_and_confusion_count_labelled_pixels_per_superpixel():
    labels = np.array([[0, 0, 1], [1, -1, 1]])
    target = np.array([[2, IGNORE, 0], [0, 1, 1]], np.uint8)
    valid = np.array([[True, True, True], [True, True, False]])
    counts = pixel_counts(labels, 2, target, valid, 3)
    assert counts.tolist() == [[0, 0, 1], [2, 0, 0]]
    m = superpixel_confusion(np.array([2, 1]), counts)
    assert m.tolist() == [[0, 2, 0], [0, 0, 0], [0, 0, 1]]
    assert pixel_accuracy(np.array([[0, 0, 1.0], [0, 1.0, 0]]), counts) == pytest.approx(1 / 3)


def test_tree_prefixes_score_as_forests_of_that_many_trees():
    from sklearn.ensemble import RandomForestClassifier

    x, y, counts = _blobs()
    xt, _, ct = _blobs(seed=1)
    big = RandomForestClassifier(n_estimators=12, max_features=2, random_state=3).fit(x, y)
    acc = tree_prefix_accuracy(big, xt, ct, [1, 4, 12])
    for t, a in zip([1, 4, 12], acc, strict=True):
        small = RandomForestClassifier(n_estimators=t, max_features=2, random_state=3).fit(x, y)
        assert a == pytest.approx(pixel_accuracy(small.predict_proba(xt), ct))
    assert acc[-1] > 0.5
    with pytest.raises(ValueError, match="tree counts"):
        tree_prefix_accuracy(big, xt, ct, [13])


def test_predictor_sweep_scores_every_setting_on_every_split():
    x, y, _ = _blobs()
    evals = {"a": _blobs(seed=1)[::2], "b": _blobs(seed=2)[::2]}
    out = predictor_sweep(x, y, evals, [1, 3, 6], n_estimators=10)
    assert set(out) == {"a", "b"} and all(len(v) == 3 and min(v) > 0.4 for v in out.values())


def test_sweep_command_writes_the_json_and_the_figure(tiny_labelled_dataset, tmp_path):
    out = tmp_path / "sweep.json"
    fig = tmp_path / "sweep.png"
    assert main(["--train", str(tiny_labelled_dataset), "--eval", str(tiny_labelled_dataset), "--train-frames", "4",
                 "--eval-frames", "2", "--trees", "1", "3", "--predictors", "2", "4", "--predictor-trees", "3",
                 "--json", str(out), "--figure", str(fig)]) == 0
    result = json.loads(out.read_text())
    name = tiny_labelled_dataset.name
    assert result["trees"]["n_estimators"] == [1, 3] and len(result["trees"]["accuracy"][name]) == 2
    assert len(result["predictors"]["accuracy"][name]) == 2
    assert all(0.0 <= a <= 1.0 for a in result["trees"]["accuracy"][name])
    assert fig.stat().st_size > 1000
