"""Rejection: error at rejection rates, risk-coverage, AURC and region quantiles."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from omnideep.fuzzy.rejection import aurc, error_at_rejection, region_quantile, risk_coverage


def test_rejecting_the_most_uncertain_removes_their_errors():
    errors = np.array([0, 0, 0, 0, 0, 0, 0, 0, 1, 1])
    scores = np.arange(10.0)  # the two errors are the most uncertain
    out = error_at_rejection(errors, scores)
    assert out == pytest.approx({0.0: 0.2, 0.1: 1 / 9, 0.2: 0.0, 0.3: 0.0, 0.4: 0.0})
    # A useless score (errors least uncertain) makes rejection hurt.
    worse = error_at_rejection(errors, -scores, rates=(0.0, 0.2))
    assert worse[0.2] == pytest.approx(2 / 8)
    with pytest.raises(ValueError, match="same number of queries"):
        error_at_rejection(errors, scores[:5])
    with pytest.raises(ValueError, match="rates"):
        error_at_rejection(errors, scores, rates=(1.0,))


def test_risk_coverage_groups_ties_and_aurc_orders_scores():
    errors = torch.tensor([0, 1, 0, 1])
    scores = torch.tensor([0.1, 0.5, 0.5, 0.9])
    coverage, risk = risk_coverage(errors, scores)
    assert coverage.tolist() == [0.25, 0.75, 1.0]
    assert risk.tolist() == pytest.approx([0.0, 1 / 3, 0.5])
    assert aurc(errors, scores) == pytest.approx(0.25 * 0 + 0.5 * (1 / 3) + 0.25 * 0.5)
    rng = np.random.default_rng(0)
    e = rng.random(2000) < 0.3
    oracle, random_ = aurc(e, e.astype(float)), aurc(e, rng.random(e.size))
    assert oracle < 0.1 < random_
    assert random_ == pytest.approx(e.mean(), abs=0.05)


def test_region_quantile_is_the_alpha_quantile_of_each_region():
    values = np.array([[1.0, 2.0, 3.0, 10.0], [4.0, 5.0, 20.0, 30.0]])
    regions = np.array([[0, 0, 0, 7], [0, 0, 7, -1]])
    out = region_quantile(values, regions, alpha=0.2)
    q0 = np.quantile([1, 2, 3, 4, 5], 0.2)
    q7 = np.quantile([10, 20], 0.2)
    assert out[0, :3].tolist() == pytest.approx([q0] * 3)
    assert out[1, :2].tolist() == pytest.approx([q0] * 2)
    assert (out[0, 3], out[1, 2]) == pytest.approx((q7, q7))
    assert out[1, 3] == 30.0  # no region: unchanged
    stacked = region_quantile(np.stack([values, -values]), torch.from_numpy(regions), alpha=0.5)
    assert stacked[1, 0, 0] == pytest.approx(-np.quantile([1, 2, 3, 4, 5], 0.5))
    with pytest.raises(ValueError, match="matching regions"):
        region_quantile(values, regions[:, :3])
