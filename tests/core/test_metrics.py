"""Metrics on hand-made label arrays with known counts."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import IGNORE
from omnideep.metrics import (
    LabelQuality,
    confusion,
    freespace_rates,
    freespace_rates_from_confusion,
    label_quality,
)

NAMES = ("floor", "vertical", "clutter")
U = IGNORE

# gt:   0 0 0 0 1 1 1 2 U U     pred: 0 0 1 U 1 1 0 U 2 0
GT = np.array([0, 0, 0, 0, 1, 1, 1, 2, U, U], np.uint8)
PRED = np.array([0, 0, 1, U, 1, 1, 0, U, 2, 0], np.uint8)


def test_confusion_counts_rows_gt_cols_pred_and_unlabelled_apart():
    m = confusion(PRED, GT, 3)
    assert m.dtype == np.int64
    np.testing.assert_array_equal(m, [[2, 1, 0], [1, 2, 0], [0, 0, 0]])
    full = confusion(PRED, GT, 3, unlabelled=True)
    np.testing.assert_array_equal(full[:, 3], [1, 0, 1])
    np.testing.assert_array_equal(full[:, :3], m)


def test_confusion_respects_valid_and_rejects_bad_input():
    valid = np.ones(10, bool)
    valid[0] = False
    np.testing.assert_array_equal(confusion(PRED, GT, 3, valid=valid)[0], [1, 1, 0])
    with pytest.raises(ValueError, match="same shape"):
        confusion(PRED[:3], GT, 3)
    with pytest.raises(ValueError, match="gt holds id 3"):
        confusion(PRED, np.where(GT == 2, 3, GT).astype(np.uint8), 3)
    with pytest.raises(ValueError, match="pred holds id 7"):
        confusion(np.full(10, 7, np.uint8), GT, 3)


def test_label_quality_exact_values():
    q = label_quality(PRED.reshape(2, 5), GT.reshape(2, 5), NAMES)
    assert q["floor"] == {"precision": 2 / 3, "recall": 2 / 4, "coverage": 3 / 4, "support": 4}
    assert q["vertical"] == {"precision": 2 / 3, "recall": 2 / 3, "coverage": 1.0, "support": 3}
    # clutter: its one pixel is unlabelled, nobody labelled clutter where gt has a class
    assert q["clutter"] == {"precision": None, "recall": 0.0, "coverage": 0.0, "support": 1}
    assert q["overall"] == {"coverage": 6 / 8, "accuracy": 4 / 6, "support": 8}


def test_class_without_support_gets_null_not_nan():
    q = label_quality(np.array([0, 0], np.uint8), np.array([0, 0], np.uint8), NAMES)
    assert q["vertical"] == {"precision": None, "recall": None, "coverage": None, "support": 0}
    q = label_quality(np.array([1], np.uint8), np.array([0], np.uint8), NAMES)
    assert q["vertical"]["precision"] == 0.0 and q["vertical"]["recall"] is None


def test_accumulator_equals_one_shot_on_the_concatenation():
    rng = np.random.default_rng(0)
    frames = [
        (
            rng.choice([0, 1, 2, U], size=(7, 9)).astype(np.uint8),
            rng.choice([0, 1, 2, U], size=(7, 9)).astype(np.uint8),
            rng.random((7, 9)) > 0.2,
        )
        for _ in range(4)
    ]
    acc = LabelQuality(NAMES)
    for p, g, v in frames:
        acc.update(p, g, v)
    one = label_quality(
        np.concatenate([f[0] for f in frames]),
        np.concatenate([f[1] for f in frames]),
        NAMES,
        valid=np.concatenate([f[2] for f in frames]),
    )
    assert acc.result() == one


def test_freespace_rates_follow_the_thesis_definitions():
    # gt: 1 = floor (positive), 0 = obstacle; 4 floor, 5 obstacle pixels
    gt = np.array([1, 1, 1, 1, 0, 0, 0, 0, 0, U], np.uint8)
    pred = np.array([1, 1, 1, 0, 1, 0, 0, 0, U, 1], np.uint8)
    r = freespace_rates(pred, gt)
    # TP 3 of 4 floor; FP 1 obstacle labelled floor of 4 labelled obstacles (one unlabelled)
    assert r["tpr"] == 3 / 4 and r["fpr"] == 1 / 4
    assert r["positives"] == 4 and r["negatives"] == 4
    assert r["error"] == pytest.approx((2 * 0.25 + 0.25) / 3)
    none = freespace_rates_from_confusion(np.array([[3, 0], [0, 0]]))
    assert none["tpr"] is None and none["error"] is None and none["fpr"] == 0.0
