"""Scorer: one scoring path for networks and baselines."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.data.labelled import LabelledDataset, groundtruth_targets
from omnideep.evaluation import Scorer
from omnideep.labels.doors import door_azimuth_targets


@pytest.fixture(scope="module")
def data(tiny_labelled_dataset):
    return LabelledDataset(tiny_labelled_dataset)


def _perfect(frame, scorer, bins=64):
    gt = groundtruth_targets(frame)
    presence, state = door_azimuth_targets(frame, bins, camera=scorer.camera, camera_height=scorer.camera_height)
    return {
        "freespace": np.where(gt.freespace == 255, 0, gt.freespace).astype(np.uint8),
        "freespace_prob": (gt.freespace == 1).astype(np.float32),
        "semantic": gt.semantic,
        "layout": gt.layout,
        "place": np.asarray(frame.place),
        "door": presence,
        "door_state": np.where(state == 255, 0, state).astype(np.uint8),
    }


def test_ground_truth_scores_perfectly(data):
    scorer = Scorer.for_dataset(data)
    for frame, _ in data:
        scorer.update(frame, _perfect(frame, scorer))
    r = scorer.result()
    assert r["frames"] == 12
    assert r["freespace"]["fpr"] == 0.0 and r["freespace"]["tpr"] == 1.0
    assert r["freespace"]["auc"] == pytest.approx(1.0)
    assert r["semantic"]["pixel_accuracy"] == 1.0 and r["semantic"]["miou"] == 1.0
    assert r["layout"]["pixel_accuracy"] == 1.0
    assert r["place"]["accuracy"] == 1.0
    assert r["door"]["ap"] == pytest.approx(1.0) and r["door"]["state_accuracy"] == 1.0
    assert r["rejection"]["error_at_0"] == 0.0


def test_rejection_by_an_informative_score_lowers_the_error(data):
    rng = np.random.default_rng(0)
    scorer = Scorer(["freespace"])
    for frame, _ in data:
        gt = groundtruth_targets(frame)
        free = np.where(gt.freespace == 255, 0, gt.freespace).astype(np.uint8)
        flip = rng.random(free.shape) < 0.15
        noisy = np.where(flip, 1 - free, free).astype(np.uint8)
        # doubtful where wrong (plus noise): rejecting the top 20 % removes most errors
        score = flip.astype(np.float32) * 0.6 + rng.random(free.shape).astype(np.float32) * 0.5
        scorer.update(frame, {"freespace": noisy, "ignorance": score, "conflict": rng.random(free.shape)})
    rej = scorer.result()["rejection"]
    assert rej["score"] == "ignorance"
    assert 0.12 < rej["error_at_0"] < 0.18
    assert rej["error_at_0.2"] < 0.5 * rej["error_at_0"]
    assert rej["by"]["conflict"]["error_at_0.2"] == pytest.approx(rej["error_at_0"], abs=0.02)  # random score: no gain
    assert rej["by"]["ignorance"]["aurc"] < rej["by"]["conflict"]["aurc"]


def test_entropy_ranks_like_max_softmax_and_mc_dropout_is_carried(data):
    rng = np.random.default_rng(1)
    scorer = Scorer(["freespace"])
    for frame, _ in data:
        gt = groundtruth_targets(frame)
        free = np.where(gt.freespace == 255, 0, gt.freespace).astype(np.uint8)
        flip = rng.random(free.shape) < 0.2
        # P(floor) near 0.5 where wrong: both two-class scores should find the errors
        margin = np.where(flip, rng.uniform(0.0, 0.2, free.shape), rng.uniform(0.1, 0.5, free.shape))
        prob = np.where(free == 1, 0.5 + margin, 0.5 - margin)
        prob = np.where(flip, 1.0 - prob, prob).astype(np.float32)
        noisy = (prob >= 0.5).astype(np.uint8)
        scorer.update(frame, {"freespace": noisy, "freespace_prob": prob, "mc_dropout": rng.random(free.shape)})
    by = scorer.result()["rejection"]["by"]
    assert set(by) == {"confidence", "entropy", "mc_dropout"}
    for rate in ("0.1", "0.2", "0.3"):
        assert by["entropy"][f"error_at_{rate}"] == pytest.approx(by["confidence"][f"error_at_{rate}"], abs=1e-3)
    assert by["entropy"]["error_at_0.2"] < 0.5 * by["entropy"]["error_at_0"]
    assert by["mc_dropout"]["error_at_0.2"] == pytest.approx(by["mc_dropout"]["error_at_0"], abs=0.02)


def test_obstacle_called_floor_is_a_false_positive(data):
    frame, _ = next(iter(data))
    gt = groundtruth_targets(frame)
    scorer = Scorer(["freespace"])
    scorer.update(frame, {"freespace": np.ones_like(gt.freespace)})
    r = scorer.result()["freespace"]
    assert r["fpr"] == 1.0 and r["tpr"] == 1.0


def test_missing_and_misshapen_predictions_are_named(data):
    frame, _ = next(iter(data))
    scorer = Scorer(["semantic", "place"])
    with pytest.raises(ValueError, match="no 'semantic' entry"):
        scorer.update(frame, {"place": 0})
    with pytest.raises(ValueError, match=r"'semantic' has shape \(3, 3\)"):
        scorer.update(frame, {"semantic": np.zeros((3, 3), np.uint8), "place": 0})
    with pytest.raises(ValueError, match="unknown tasks"):
        Scorer(["depth"])
