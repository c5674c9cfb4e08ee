"""Fuzzy preference structures for classification (thesis 3.3; Hüllermeier & Brinker 2008).

An ``m``-class problem is split into ``m (m - 1)`` binary learners, one per ordered pair
``(i, j)``; learner ``(i, j)`` is trained only on examples of class ``i`` (target 1) or ``j``
(target 0) and its output ``r_ij in [0, 1]`` is the weak preference of class ``i`` over ``j``.
Because ``r_ij`` and ``r_ji`` are learned independently, they need not sum to one: both high
is **conflict** (both classes are supported), both low is **ignorance** (neither is).

:func:`pairwise_matrix` assembles the weak preference relation ``R`` (thesis eq. 3.3.1, ones on
the diagonal); two decompositions into strict preference ``P``, indifference (conflict) ``I``
and incomparability (ignorance) ``J`` are offered (compared in docs/fuzzy.md):

* :func:`decompose_minmax` (the t-norm ``min``, as in the fuzzy-preference literature)::

      P_ij = r_ij - min(r_ij, r_ji),  I_ij = min(r_ij, r_ji),  J_ij = 1 - max(r_ij, r_ji)

  all in ``[0, 1]`` and ``P_ij + P_ji + I_ij + J_ij = 1``;
* :func:`decompose_product` (the thesis's eqs. 3.3.2-3.3.4)::

      P_ij = r_ij (1 - r_ji),  I_ij = r_ij r_ji,  J_ij = 1 - (r_ij + r_ji)

  for which ``P_ij + P_ji + I_ij + J_ij = 1 - r_ij r_ji`` (not one unless a learner says 0)
  and ``J_ij < 0`` whenever ``r_ij + r_ji > 1``.

The decision (:func:`decide`) is weighted voting on the strict preference,
``argmax_i sum_j P_ij``; :func:`conflict` and :func:`ignorance` give one score per query for
rejection (:mod:`omnideep.fuzzy.rejection`). Diagonal entries (a class against itself) carry no
information and are excluded from every score.

Every function takes numpy arrays or torch tensors and returns the same kind; the pair order
of the ``m (m - 1)`` inputs is ``itertools.permutations(range(m), 2)`` (for ``m = 3``:
``(0, 1), (0, 2), (1, 0), (1, 2), (2, 0), (2, 1)``), the channel order of the network's
``*_pref`` outputs.
"""

from __future__ import annotations

import itertools
import math
from typing import TypeVar

import numpy as np
import torch

__all__ = [
    "conflict",
    "decide",
    "decompose_minmax",
    "decompose_product",
    "ignorance",
    "num_classes_of_pairs",
    "pairwise_matrix",
]

Array = TypeVar("Array", np.ndarray, torch.Tensor)


def num_classes_of_pairs(num_pairs: int) -> int:
    """``m`` such that ``m (m - 1) == num_pairs``; raises ``ValueError`` when there is none."""
    m = int(round((1.0 + math.sqrt(1.0 + 4.0 * num_pairs)) / 2.0))
    if m < 2 or m * (m - 1) != num_pairs:
        raise ValueError(
            f"preference inputs must have m (m - 1) entries on the last axis (2, 6, 12, ...), got {num_pairs}"
        )
    return m


def _is_torch(x: object) -> bool:
    return isinstance(x, torch.Tensor)


def _check_square(R: Array, name: str) -> int:
    if not isinstance(R, (np.ndarray, torch.Tensor)):
        raise TypeError(f"{name} must be a numpy array or torch tensor, got {type(R).__name__}")
    if R.ndim < 2 or R.shape[-1] != R.shape[-2] or R.shape[-1] < 2:
        raise ValueError(f"{name} must have shape (..., m, m) with m >= 2, got {tuple(R.shape)}")
    return int(R.shape[-1])


def _transpose(R: Array) -> Array:
    return R.transpose(-1, -2) if _is_torch(R) else np.swapaxes(R, -1, -2)


def _minimum(a: Array, b: Array) -> Array:
    return torch.minimum(a, b) if _is_torch(a) else np.minimum(a, b)


def _maximum(a: Array, b: Array) -> Array:
    return torch.maximum(a, b) if _is_torch(a) else np.maximum(a, b)


def _off_diagonal(m: int, like: Array) -> Array:
    """``(m, m)`` bool mask, true off the diagonal."""
    mask = ~np.eye(m, dtype=bool)
    return torch.from_numpy(mask).to(like.device) if _is_torch(like) else mask


def pairwise_matrix(r: Array) -> Array:
    """Weak preference relation ``R (..., m, m)`` from the pairwise outputs ``r (..., m (m - 1))``.

    Thesis eq. 3.3.1: ``R[..., i, j] = r_ij`` for ``i != j`` (pairs in
    ``itertools.permutations(range(m), 2)`` order) and ``R[..., i, i] = 1``.

    Args:
        r: ``(..., m (m - 1))`` preference degrees in ``[0, 1]`` (sigmoids of the logits).

    Returns:
        ``(..., m, m)``, dtype of ``r``.
    """
    if not isinstance(r, (np.ndarray, torch.Tensor)):
        raise TypeError(f"r must be a numpy array or torch tensor, got {type(r).__name__}")
    if r.ndim < 1:
        raise ValueError(f"r must have shape (..., m (m - 1)), got {tuple(r.shape)}")
    m = num_classes_of_pairs(int(r.shape[-1]))
    # Flat index into the (m, m) matrix of each pair, plus the diagonal.
    flat = [i * m + j for i, j in itertools.permutations(range(m), 2)]
    diag = [i * m + i for i in range(m)]
    lead = tuple(r.shape[:-1])
    if _is_torch(r):
        R = r.new_ones(lead + (m * m,))
        R[..., flat] = r
    else:
        R = np.ones(
            lead + (m * m,), dtype=r.dtype if np.issubdtype(r.dtype, np.floating) else np.float64
        )
        R[..., flat] = r
    R[..., diag] = 1
    return R.reshape(lead + (m, m))


def decompose_minmax(R: Array) -> tuple[Array, Array, Array]:
    """Strict preference, indifference and incomparability with the ``min`` t-norm.

    ``P = R - min(R, R^T)``, ``I = min(R, R^T)``, ``J = 1 - max(R, R^T)``; every entry lies in
    ``[0, 1]`` when ``R`` does, and ``P + P^T + I + J = 1`` entry-wise.

    Args:
        R: ``(..., m, m)`` weak preference relation (:func:`pairwise_matrix`).

    Returns:
        ``(P, I, J)``, each ``(..., m, m)``.
    """
    _check_square(R, "R")
    Rt = _transpose(R)
    low = _minimum(R, Rt)
    return R - low, low, 1 - _maximum(R, Rt)


def decompose_product(R: Array) -> tuple[Array, Array, Array]:
    """The thesis's product decomposition (eqs. 3.3.2-3.3.4).

    ``P_ij = r_ij (1 - r_ji)``, ``I_ij = r_ij r_ji``, ``J_ij = 1 - (r_ij + r_ji)``. Unlike
    :func:`decompose_minmax`, ``P + P^T + I + J = 1 - R * R^T`` (below one) and ``J`` is
    negative where ``r_ij + r_ji > 1`` (docs/fuzzy.md).

    Args:
        R: ``(..., m, m)`` weak preference relation.

    Returns:
        ``(P, I, J)``, each ``(..., m, m)``.
    """
    _check_square(R, "R")
    Rt = _transpose(R)
    return R * (1 - Rt), R * Rt, 1 - (R + Rt)


def decide(P: Array) -> Array:
    """Class of each query by weighted voting on the strict preference: ``argmax_i sum_{j != i} P_ij``.

    Ties go to the lower class index.

    Args:
        P: ``(..., m, m)`` strict preference relation.

    Returns:
        ``(...)`` int64 class indices.
    """
    m = _check_square(P, "P")
    mask = _off_diagonal(m, P)
    if _is_torch(P):
        votes = (P * mask.to(P.dtype)).sum(dim=-1)
        return votes.argmax(dim=-1)
    votes = (P * mask).sum(axis=-1)
    return np.argmax(votes, axis=-1).astype(np.int64)


def _score(S: Array, decision: Array | None, name: str) -> Array:
    """Max of ``S`` over the off-diagonal pairs, or over the pairs ``(k, j)`` with ``k = decision``."""
    m = _check_square(S, name)
    mask = _off_diagonal(m, S)
    low = -torch.inf if _is_torch(S) else -np.inf
    if decision is None:
        masked = (
            torch.where(mask, S, torch.full_like(S, low))
            if _is_torch(S)
            else np.where(mask, S, low)
        )
        flat = masked.reshape(tuple(S.shape[:-2]) + (m * m,))
        return flat.amax(dim=-1) if _is_torch(S) else flat.max(axis=-1)
    if tuple(decision.shape) != tuple(S.shape[:-2]):
        raise ValueError(
            f"decision must have shape {tuple(S.shape[:-2])} (one class per query of {name}), "
            f"got {tuple(decision.shape)}"
        )
    if _is_torch(S):
        k = decision.long()
        rows = torch.gather(S, -2, k[..., None, None].expand(*k.shape, 1, m))[..., 0, :]
        own = torch.nn.functional.one_hot(k, m).bool()
        return torch.where(own, torch.full_like(rows, low), rows).amax(dim=-1)
    k = np.asarray(decision).astype(np.int64)
    rows = np.take_along_axis(S, k[..., None, None], axis=-2)[..., 0, :]
    own = np.arange(m) == k[..., None]
    return np.where(own, low, rows).max(axis=-1)


def conflict(indifference: Array, decision: Array | None = None) -> Array:
    """Conflict score per query: the largest indifference ``I_kj`` of the decided class ``k``.

    Args:
        indifference: ``(..., m, m)`` the relation ``I`` of a decomposition.
        decision: ``(...)`` decided classes (:func:`decide`); ``None`` takes the largest
            ``I_ij`` over all pairs (the same for ``m = 2``).

    Returns:
        ``(...)`` scores; higher means more conflict (reject first).
    """
    return _score(indifference, decision, "I")


def ignorance(incomparability: Array, decision: Array | None = None) -> Array:
    """Ignorance score per query: the largest incomparability ``J_kj`` of the decided class ``k``.

    Args:
        incomparability: ``(..., m, m)`` the relation ``J`` of a decomposition.
        decision: ``(...)`` decided classes; ``None`` takes the largest ``J_ij`` over all pairs.

    Returns:
        ``(...)`` scores; higher means more ignorance (reject first).
    """
    return _score(incomparability, decision, "J")
