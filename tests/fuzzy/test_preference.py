"""Fuzzy preference structures: assembly, both decompositions, decision, conflict and ignorance."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from omnideep.fuzzy.preference import (
    conflict,
    decide,
    decompose_minmax,
    decompose_product,
    ignorance,
    num_classes_of_pairs,
    pairwise_matrix,
)

OFF = ~np.eye(3, dtype=bool)


def test_pairwise_matrix_places_pairs_in_permutation_order():
    r = np.array([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    R = pairwise_matrix(r)
    for value, (i, j) in zip(r, itertools.permutations(range(3), 2), strict=True):
        assert R[i, j] == value
    assert np.all(np.diag(R) == 1)
    Rt = pairwise_matrix(torch.tensor(r)[None].repeat(4, 1))
    assert Rt.shape == (4, 3, 3) and torch.allclose(Rt[2], torch.tensor(R))
    with pytest.raises(ValueError, match="m \\(m - 1\\).*got 5"):
        pairwise_matrix(np.zeros(5))
    assert [num_classes_of_pairs(k) for k in (2, 6, 12)] == [2, 3, 4]


@settings(max_examples=60, deadline=None)
@given(arrays(np.float64, (6,), elements=st.floats(0.0, 1.0)))
def test_minmax_structure_sums_to_one_and_stays_in_range(r):
    P, Ind, J = decompose_minmax(pairwise_matrix(r))
    total = P + P.T + Ind + J
    assert np.allclose(total[OFF], 1.0)
    for part in (P, Ind, J):
        assert np.all(part[OFF] >= -1e-12) and np.all(part[OFF] <= 1 + 1e-12)
    # Strict preference is one-sided: never both P_ij > 0 and P_ji > 0.
    assert np.all(np.minimum(P, P.T)[OFF] <= 1e-12)


def test_product_structure_does_not_sum_to_one_and_its_ignorance_goes_negative():
    # Both learners fairly sure of their own class: conflict.
    r = np.array([0.9, 0.8])  # r_01, r_10
    P, Ind, J = decompose_product(pairwise_matrix(r))
    assert P[0, 1] == pytest.approx(0.9 * 0.2)
    assert Ind[0, 1] == pytest.approx(0.72)
    assert J[0, 1] == pytest.approx(-0.7)  # 1 - (0.9 + 0.8): negative "ignorance"
    assert (P[0, 1] + P[1, 0] + Ind[0, 1] + J[0, 1]) == pytest.approx(1 - 0.9 * 0.8)  # 0.28, not 1
    Pm, Indm, Jm = decompose_minmax(pairwise_matrix(r))
    assert (Pm[0, 1], Pm[1, 0], Indm[0, 1], Jm[0, 1]) == pytest.approx((0.1, 0.0, 0.8, 0.1))


def test_decompositions_agree_at_crisp_preferences():
    # r_ij = 1 - r_ji in {0, 1}: both give a strict strong preference and no conflict/ignorance.
    R = pairwise_matrix(np.array([1.0, 0.0]))
    for P, Ind, J in (decompose_minmax(R), decompose_product(R)):
        assert (P[0, 1], P[1, 0], Ind[0, 1], J[0, 1]) == (1.0, 0.0, 0.0, 0.0)


def test_decide_votes_on_strict_preference():
    # Class 2 beats 0 and 1; 0 beats 1.
    r = {(0, 1): 0.8, (0, 2): 0.1, (1, 0): 0.2, (1, 2): 0.2, (2, 0): 0.9, (2, 1): 0.7}
    R = pairwise_matrix(np.array([r[p] for p in itertools.permutations(range(3), 2)]))
    P, _, _ = decompose_minmax(R)
    assert decide(P) == 2
    Pt = torch.tensor(np.stack([P, P.T]))
    assert decide(Pt).tolist() == [2, int(np.argmax((P.T * OFF).sum(-1)))]


def test_conflict_and_ignorance_scores_point_at_the_decided_class():
    # Floor (0) clearly wins against both; vertical vs clutter: both learners say 0 (no data).
    r = {(0, 1): 0.95, (0, 2): 0.9, (1, 0): 0.05, (1, 2): 0.0, (2, 0): 0.1, (2, 1): 0.0}
    R = pairwise_matrix(np.array([r[p] for p in itertools.permutations(range(3), 2)]))
    P, Ind, J = decompose_minmax(R)
    k = decide(P)
    assert k == 0
    assert ignorance(J) == pytest.approx(1.0)  # the irrelevant pair (1, 2)
    assert ignorance(J, np.asarray(k)) == pytest.approx(0.1)  # 1 - max(0.9, 0.1)
    assert conflict(Ind, np.asarray(k)) == pytest.approx(0.1)
    # Torch, batched, equals numpy.
    Jt = torch.tensor(np.stack([J, J]))
    kt = torch.tensor([0, 1])
    assert ignorance(Jt, kt).tolist() == pytest.approx([0.1, float(max(J[1, 0], J[1, 2]))])
    with pytest.raises(ValueError, match="decision must have shape"):
        conflict(Ind, np.zeros(3, dtype=np.int64))


def test_pixel_maps_from_network_logits():
    logits = torch.randn(2, 6, 5, 7)  # (B, m(m-1), H, W), a semantic_pref output
    R = pairwise_matrix(torch.sigmoid(logits).movedim(1, -1))
    assert R.shape == (2, 5, 7, 3, 3)
    P, Ind, J = decompose_minmax(R)
    k = decide(P)
    assert (
        k.shape == (2, 5, 7)
        and conflict(Ind, k).shape == (2, 5, 7)
        and ignorance(J, k).shape == (2, 5, 7)
    )
