"""Fuzzy preference structures (thesis eqs. 3.3.2-3.3.15)."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from omnideep.baselines.uncertainty.preference import (
    decompose,
    ensemble_preference,
    pairwise_scores,
    region_quantile,
)

unit = st.floats(0.0, 1.0, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(unit, unit)
def test_structure_sums_as_the_formulas_say(r_ij, r_ji):
    ps = decompose(np.array([r_ij]), np.array([r_ji]))
    total = ps.p_ij + ps.p_ji + ps.conflict + ps.ignorance
    # P + P^t + I + J = r_ij + r_ji - 2 r_ij r_ji + r_ij r_ji + 1 - r_ij - r_ji = 1 - I.
    np.testing.assert_allclose(total, 1 - ps.conflict, atol=1e-6)
    assert (ps.p_ij >= 0).all() and (ps.conflict >= 0).all()


def test_extremes_preference_conflict_ignorance():
    # Matches floor only: strict preference; matches both: conflict; matches none: ignorance.
    ps = decompose(np.array([1.0, 1.0, 0.0, 0.5]), np.array([0.0, 1.0, 0.0, 0.5]))
    np.testing.assert_allclose(ps.p_ij, [1, 0, 0, 0.25])
    np.testing.assert_allclose(ps.conflict, [0, 1, 0, 0.25])
    np.testing.assert_allclose(ps.ignorance, [0, -1, 1, 0])
    assert ps.prefers_i().tolist() == [True, False, False, False]
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        decompose(np.array([1.5]), np.array([0.0]))


def test_pairwise_scores_eq_336():
    s_ij, s_ji = pairwise_scores(np.array([0.8]), np.array([0.3]))
    np.testing.assert_allclose(s_ij, [0.8 * 0.7])
    np.testing.assert_allclose(s_ji, [0.3 * 0.2])


def test_region_quantile_ignores_the_lowest_scores_of_a_region():
    regions = np.array([[0, 0, 0, 0, 0], [1, 1, 1, 1, 1]])
    values = np.array([[[0.0, 0.9, 0.9, 0.9, 0.9], [0.1, 0.2, 0.3, 0.4, 0.5]]], np.float32)
    q = region_quantile(values, regions, 0.2)
    # Region 0: one outlier of five is skipped by the 0.2 quantile; region 1: its second lowest.
    np.testing.assert_allclose(q[0], 0.9)
    np.testing.assert_allclose(q[1], 0.2)
    np.testing.assert_allclose(region_quantile(values, regions, 0.0)[0], 0.0)


def test_region_ensemble_is_constant_per_region_and_ignorant_where_classifiers_disagree():
    regions = np.array([[0, 0, 1, 1]])
    # Two classifiers: agree on floor in region 0, disagree in region 1.
    floor = np.array([[[1.0, 1.0, 1.0, 1.0]], [[1.0, 1.0, 0.0, 0.0]]])
    obstacle = np.array([[[0.0, 0.0, 0.0, 0.0]], [[0.0, 0.0, 1.0, 1.0]]])
    ps = ensemble_preference(floor, obstacle, alpha=0.2, regions=regions)
    assert ps.p_ij[0, 0] == ps.p_ij[0, 1] == 1.0
    assert ps.ignorance[0, 2] == ps.ignorance[0, 3] == 1.0 and ps.ignorance[0, 0] == 0.0
    pix = ensemble_preference(floor, obstacle, alpha=0.0)
    np.testing.assert_allclose(pix.ignorance, [[0, 0, 1, 1]])
