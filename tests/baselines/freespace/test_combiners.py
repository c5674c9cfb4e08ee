"""Naive Bayes experts (eq. 2.3.5) and the four combiners."""

import numpy as np
import pytest
from omnideep.baselines.freespace.bayes import NaiveBayes
from omnideep.baselines.freespace.combiners import (
    BehaviourKnowledgeSpace,
    StackedGeneralisation,
    majority_vote,
    median_rule,
    t_block_outputs,
)


def toy_experts(n=4000, seed=0):
    """Labels and three experts' posteriors: two informative, one weak and biased."""
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, n)
    good1 = np.clip(0.5 + (y - 0.5) * 0.6 + rng.normal(0, 0.25, n), 0, 1)
    good2 = np.clip(0.5 + (y - 0.5) * 0.5 + rng.normal(0, 0.25, n), 0, 1)
    weak = np.clip(0.7 + (y - 0.5) * 0.1 + rng.normal(0, 0.3, n), 0, 1)  # says floor too often
    return y, np.stack([good1, good2, weak], axis=1)


def error(p, y):
    return float(np.mean((p >= 0.5) != y))


def test_stacked_generalisation_beats_its_weakest_expert():
    y, post = toy_experts()
    stacked = StackedGeneralisation().fit(post[:2000], y[:2000])
    test_err = error(stacked(post[2000:]), y[2000:])
    worst = max(error(post[2000:, k], y[2000:]) for k in range(3))
    best = min(error(post[2000:, k], y[2000:]) for k in range(3))
    assert test_err < worst - 0.1
    assert test_err <= best + 0.01


def test_bks_looks_up_observed_frequencies_and_falls_back_to_majority():
    post = np.array([[0.9, 0.9], [0.9, 0.9], [0.9, 0.1], [0.1, 0.9]])
    y = np.array([1, 1, 0, 0])
    bks = BehaviourKnowledgeSpace().fit(post, y)
    np.testing.assert_allclose(bks(np.array([[0.8, 0.7], [0.6, 0.2]])), [1.0, 0.0])
    # (obstacle, obstacle) never seen in training: majority vote of the two experts.
    assert bks(np.array([[0.2, 0.3]]))[0] == 0.0
    state = bks.get_state()
    other = BehaviourKnowledgeSpace()
    other.set_state(state)
    np.testing.assert_allclose(other(post), bks(post))


def test_median_and_majority_rules():
    post = np.array([[0.9, 0.2, 0.6], [0.1, 0.4, 0.8]])
    np.testing.assert_allclose(median_rule(post), [0.6, 0.4])
    np.testing.assert_allclose(majority_vote(post), [2 / 3, 1 / 3])
    with pytest.raises(ValueError, match=r"\(N, T\)"):
        median_rule(np.zeros(3))


def test_t_block_outputs_never_predict_a_block_seen_in_training():
    blocks = np.repeat(np.arange(5), 10)
    seen = []

    def fit_predict(train, test):
        assert not (train & test).any()
        seen.append(int(test.sum()))
        return np.full((int(test.sum()), 2), float(np.flatnonzero(test)[0]))

    out = t_block_outputs(blocks, fit_predict, 5)
    assert seen == [10] * 5 and out.shape == (50, 2)
    np.testing.assert_allclose(out[:, 0], np.repeat([0, 10, 20, 30, 40], 10))


def test_naive_bayes_mixes_gaussian_and_categorical_features():
    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 3000)
    cont = rng.normal(y * 2.0, 1.0)
    disc = np.where(rng.random(3000) < 0.8, y, 1 - y)  # agrees with the label 80% of the time
    x = np.stack([cont, disc], axis=1)
    both = NaiveBayes(discrete=(1,), categories=(2,)).fit(x[:2000], y[:2000])
    cont_only = NaiveBayes().fit(x[:2000, :1], y[:2000])
    assert error(both.predict_proba(x[2000:]), y[2000:]) < error(cont_only.predict_proba(x[2000:, :1]), y[2000:]) - 0.03
    restored = NaiveBayes.from_state(both.get_state())
    np.testing.assert_allclose(restored.predict_proba(x[2000:]), both.predict_proba(x[2000:]))
    with pytest.raises(ValueError, match="both classes"):
        NaiveBayes().fit(x[:10, :1], np.ones(10))
