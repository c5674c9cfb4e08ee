"""Rejection: error at rejection rates, risk-coverage, AURC and region quantiles."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from omnideep.fuzzy.rejection import (
    REJECTION_RATES,
    acceptance,
    aurc,
    error_at_rejection,
    joint_error_at_rejection,
    region_quantile,
    risk_coverage,
)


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


def _heavy_ties(seed=0, n=400):
    """Errors concentrated at the end of the sample (late frames) and scores with few values."""
    rng = np.random.default_rng(seed)
    errors = (rng.random(n) < np.linspace(0.02, 0.4, n)).astype(np.uint8)
    conflict = np.where(rng.random(n) < 0.05, rng.random(n), 0.0)  # 95 % exactly 0
    ignorance = rng.integers(0, 3, n) / 2.0  # three values, like region-constant scores
    return errors, conflict, ignorance


def test_acceptance_rejects_the_tie_group_at_the_threshold_fractionally():
    scores = np.array([0.0, 0.0, 0.0, 0.0, 0.5, 0.5, 1.0, 1.0, 1.0, 2.0])
    w = acceptance(scores, 0.2)  # keep 8: the 3 at 1.0 share the last 2 places
    assert w.tolist() == pytest.approx([1, 1, 1, 1, 1, 1, 2 / 3, 2 / 3, 2 / 3, 0])
    assert acceptance(scores, 0.1).tolist() == pytest.approx([1] * 9 + [0])  # no tie at the threshold
    for rate in (0.0, 0.1, 0.3, 0.5, 0.9):
        assert acceptance(scores, rate).sum() == pytest.approx(max(1, 10 - round(rate * 10)))
    with pytest.raises(ValueError, match="rates"):
        acceptance(scores, 1.0)


def test_error_at_rejection_with_heavy_ties_is_the_expectation_of_random_tie_breaking():
    errors, conflict, _ = _heavy_ties()
    table = error_at_rejection(errors, conflict)
    n = errors.size
    # Exactly: strictly-above-threshold rejected, the zero-conflict group keeps its share.
    for rate in REJECTION_RATES:
        keep = n - round(rate * n)
        order = np.argsort(conflict)
        threshold = conflict[order][keep - 1]
        below, tied = conflict < threshold, conflict == threshold
        expected = (errors[below].sum() + errors[tied].mean() * (keep - below.sum())) / keep
        assert table[rate] == pytest.approx(expected)
    # The same for any order of the queries (the old stable sort depended on it).
    perm = np.random.default_rng(1).permutation(n)
    assert error_at_rejection(errors[perm], conflict[perm]) == pytest.approx(table)
    assert error_at_rejection(errors[::-1], conflict[::-1]) == pytest.approx(table)
    # And the mean over seeded random tie-breaks converges to it.
    rng = np.random.default_rng(2)
    draws = [error_at_rejection_by_random_order(errors, conflict, 0.2, rng) for _ in range(400)]
    assert np.mean(draws) == pytest.approx(table[0.2], abs=0.003)


def error_at_rejection_by_random_order(errors, scores, rate, rng):
    order = np.lexsort((rng.random(scores.size), scores))  # ties in random order
    keep = scores.size - round(rate * scores.size)
    return errors[order[:keep]].mean()


def test_joint_rejection_margins_are_the_single_score_curves_under_heavy_ties():
    errors, conflict, ignorance = _heavy_ties()
    joint = joint_error_at_rejection(errors, conflict, ignorance)
    by_conflict = error_at_rejection(errors, conflict)
    by_ignorance = error_at_rejection(errors, ignorance)
    for rate in REJECTION_RATES:
        assert joint[(rate, 0.0)] == pytest.approx(by_conflict[rate], abs=1e-12)
        assert joint[(0.0, rate)] == pytest.approx(by_ignorance[rate], abs=1e-12)
    # Rejecting by both removes at least as many errors as the worse of the two here.
    assert joint[(0.2, 0.2)] <= max(by_conflict[0.2], by_ignorance[0.2])
    perm = np.random.default_rng(3).permutation(errors.size)
    assert joint_error_at_rejection(errors[perm], conflict[perm], ignorance[perm]) == pytest.approx(joint)
    with pytest.raises(ValueError, match="same number of queries"):
        joint_error_at_rejection(errors, conflict, ignorance[:10])
