"""Fuzzy preference structures of the free-space classifiers (thesis 3.3).

For two classes ``i, j`` (floor, obstacle) and a weak preference ``r_ij``, ``r_ji`` in
``[0, 1]``, the thesis's decomposition (eqs. 3.3.2-3.3.4,
:func:`omnideep.fuzzy.preference.decompose_product`):

- strict preference ``P(i, j) = r_ij (1 - r_ji)``;
- conflict (indifference) ``I(i, j) = r_ij r_ji``;
- ignorance (incomparability) ``J(i, j) = 1 - (r_ij + r_ji)``.

With these formulas ``P(i, j) + P(j, i) + I + J = 1 - I``; ``J`` is negative where both
preferences are strong (``r_ij + r_ji > 1``: conflict, not ignorance). The maps are returned
as the formulas give them (rankings for rejection need the raw values).

Classifier-specific weak preferences:

- backprojection (3.3.5-3.3.9) and region growing (3.3.10-3.3.13): the class memberships
  themselves, ``r_ij = B_i`` (best model of class ``i``) or ``mu_i`` (eq. 2.3.4);
- ensembles (3.3.14-3.3.15): each classifier ``k`` scores ``s^k_ij = a^k_i (1 - a^k_j)``
  (eq. 3.3.6); the weak preference is the ``alpha``-quantile (0.2, the robust minimum) of
  the scores over the classifiers (pixel-wise) or over the classifiers and every pixel of a
  watershed / graph region (region-wise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnideep.fuzzy.preference import decompose_product, pairwise_matrix

__all__ = [
    "PreferenceStructure",
    "decompose",
    "pairwise_scores",
    "ensemble_preference",
    "region_quantile",
]


@dataclass
class PreferenceStructure:
    """``(H, W)`` float32 maps of one pair of classes ``(i, j)``.

    Attributes:
        p_ij: strict preference of ``i`` over ``j``.
        p_ji: strict preference of ``j`` over ``i``.
        conflict: ``I``.
        ignorance: ``J``.
    """

    p_ij: np.ndarray
    p_ji: np.ndarray
    conflict: np.ndarray
    ignorance: np.ndarray

    def prefers_i(self) -> np.ndarray:
        """Where ``i`` is strictly preferred (the forced decision, ``P(i, j) > P(j, i)``)."""
        return self.p_ij > self.p_ji


def decompose(r_ij: np.ndarray, r_ji: np.ndarray) -> PreferenceStructure:
    """Eqs. 3.3.2-3.3.4 (and 3.3.7-3.3.9, 3.3.11-3.3.13 with memberships as ``r``).

    Args:
        r_ij, r_ji: weak preferences in ``[0, 1]``, same shape.
    """
    r_ij = np.asarray(r_ij, np.float32)
    r_ji = np.asarray(r_ji, np.float32)
    if r_ij.shape != r_ji.shape:
        raise ValueError(f"r_ij {r_ij.shape} and r_ji {r_ji.shape} differ in shape")
    if r_ij.size and (min(r_ij.min(), r_ji.min()) < 0 or max(r_ij.max(), r_ji.max()) > 1):
        raise ValueError("weak preferences must lie in [0, 1]")
    # The two-class relation R = [[1, r_ij], [r_ji, 1]] through the shared decomposition.
    pref, indiff, incomp = decompose_product(pairwise_matrix(np.stack([r_ij, r_ji], axis=-1)))
    return PreferenceStructure(
        p_ij=pref[..., 0, 1], p_ji=pref[..., 1, 0], conflict=indiff[..., 0, 1], ignorance=incomp[..., 0, 1]
    )


def pairwise_scores(a_i: np.ndarray, a_j: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 3.3.6: ``s_ij = a_i (1 - a_j)`` and ``s_ji = a_j (1 - a_i)`` of class memberships."""
    a_i = np.asarray(a_i, np.float32)
    a_j = np.asarray(a_j, np.float32)
    return a_i * (1 - a_j), a_j * (1 - a_i)


def region_quantile(values: np.ndarray, regions: np.ndarray, alpha: float) -> np.ndarray:
    """The ``alpha``-quantile of ``values`` over each region: the lowest ``floor(alpha n)`` of
    its ``n`` scores are skipped and the next one is taken.

    Args:
        values: ``(K, H, W)`` scores of ``K`` classifiers.
        regions: ``(H, W)`` int region ids >= 0.
        alpha: quantile in ``[0, 1]``.

    Returns:
        ``(H, W)`` float32, every pixel holding its region's quantile over ``K x |region|``
        scores.
    """
    if values.ndim != 3 or values.shape[1:] != regions.shape:
        raise ValueError(f"values must be (K, H, W) with (H, W) = regions {regions.shape}, got {values.shape}")
    if not 0 <= alpha <= 1:
        raise ValueError(f"alpha must be in [0, 1], got {alpha}")
    k = values.shape[0]
    ids = np.broadcast_to(regions, values.shape).ravel().astype(np.int64)
    flat = values.ravel()
    order = np.lexsort((flat, ids))
    n = int(regions.max()) + 1
    counts = np.bincount(ids, minlength=n)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pos = starts + np.minimum(np.floor(alpha * counts).astype(np.int64), np.maximum(counts - 1, 0))
    q = np.zeros(n, np.float32)
    has = counts > 0
    q[has] = flat[order][pos[has]]
    assert counts.sum() == k * regions.size
    return q[regions]


def ensemble_preference(
    memberships_i: np.ndarray, memberships_j: np.ndarray, *, alpha: float = 0.2, regions: np.ndarray | None = None
) -> PreferenceStructure:
    """Eqs. 3.3.14-3.3.15 with the ``alpha``-quantile for the minimum.

    Args:
        memberships_i, memberships_j: ``(K, H, W)`` memberships of the two classes by ``K``
            classifiers (backprojections, region-growing memberships).
        alpha: quantile (thesis 0.2: the lowest 20 % of the scores are ignored).
        regions: ``(H, W)`` region ids (watershed or graph) for the region-wise preference;
            ``None``: pixel-wise (quantile over the classifiers only).
    """
    if memberships_i.shape != memberships_j.shape or memberships_i.ndim != 3:
        raise ValueError(f"memberships must both be (K, H, W), got {memberships_i.shape} and {memberships_j.shape}")
    s_ij, s_ji = pairwise_scores(memberships_i, memberships_j)
    if regions is None:
        k = min(int(np.floor(alpha * s_ij.shape[0])), s_ij.shape[0] - 1)
        r_ij = np.sort(s_ij, axis=0)[k]
        r_ji = np.sort(s_ji, axis=0)[k]
    else:
        r_ij = region_quantile(s_ij, regions, alpha)
        r_ji = region_quantile(s_ji, regions, alpha)
    return decompose(r_ij, r_ji)
