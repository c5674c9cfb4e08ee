"""Combiners of the experts' floor posteriors (thesis 2.3.1, 2.3.3; Polikar 2006).

All take ``posteriors`` ``(N, T)``: P(floor) of ``T`` experts for ``N`` pixels, and return
P(floor) ``(N,)`` float32.

- :class:`StackedGeneralisation`: a second-level meta-classifier (logistic regression on
  the experts' log-odds) trained on the experts' outputs for data they did not see
  (:func:`t_block_outputs`, the T-block scheme of 2.3.3);
- :class:`BehaviourKnowledgeSpace`: a lookup table from the ``2^T`` combinations of
  binarised expert decisions to the floor frequency observed in training (cells never
  seen fall back to the majority vote);
- :func:`median_rule` and :func:`majority_vote`: untrained rules.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from sklearn.linear_model import LogisticRegression

__all__ = [
    "logit",
    "t_block_outputs",
    "StackedGeneralisation",
    "BehaviourKnowledgeSpace",
    "median_rule",
    "majority_vote",
]

_EPS = 1e-4


def _check(posteriors: np.ndarray) -> np.ndarray:
    p = np.asarray(posteriors, np.float64)
    if p.ndim != 2:
        raise ValueError(f"posteriors must be (N, T), got {p.shape}")
    return p


def logit(p: np.ndarray) -> np.ndarray:
    """Log-odds of clipped probabilities."""
    p = np.clip(p, _EPS, 1 - _EPS)
    return np.log(p / (1 - p))


def t_block_outputs(
    blocks: np.ndarray, fit_predict: Callable[[np.ndarray, np.ndarray], np.ndarray], num_blocks: int
) -> np.ndarray:
    """The T-block scheme of 2.3.3: the data are split into ``num_blocks`` blocks; the experts
    are trained on all blocks but one and predict the held-out block.

    Args:
        blocks: ``(N,)`` int block id of every training sample in ``[0, num_blocks)``.
        fit_predict: ``(train_mask, test_mask) -> (n_test, T)`` posteriors of every expert
            trained on the samples of ``train_mask``, for the samples of ``test_mask``.
        num_blocks: ``T``.

    Returns:
        ``(N, T)`` held-out posteriors (the meta-classifier's training inputs).
    """
    out: np.ndarray | None = None
    for b in range(num_blocks):
        test = blocks == b
        if not test.any():
            continue
        pred = fit_predict(~test, test)
        if out is None:
            out = np.full((len(blocks), pred.shape[1]), 0.5)
        out[test] = pred
    if out is None:
        raise ValueError("t_block_outputs: no samples in any block")
    return out


class StackedGeneralisation:
    """Meta-classifier on the experts' log-odds."""

    def __init__(self) -> None:
        self.meta: LogisticRegression | None = None

    def fit(self, posteriors: np.ndarray, y: np.ndarray) -> StackedGeneralisation:
        self.meta = LogisticRegression(C=1.0, max_iter=500).fit(logit(_check(posteriors)), np.asarray(y, np.int64))
        return self

    def __call__(self, posteriors: np.ndarray) -> np.ndarray:
        if self.meta is None:
            raise RuntimeError("StackedGeneralisation: call before fit")
        return self.meta.predict_proba(logit(_check(posteriors)))[:, 1].astype(np.float32)


class BehaviourKnowledgeSpace:
    """Lookup table of binarised decisions -> observed floor frequency."""

    def __init__(self) -> None:
        self.floor = np.zeros(0)
        self.total = np.zeros(0)

    @staticmethod
    def cells(posteriors: np.ndarray) -> np.ndarray:
        bits = (_check(posteriors) >= 0.5).astype(np.int64)
        return (bits << np.arange(bits.shape[1])).sum(axis=1)

    def fit(self, posteriors: np.ndarray, y: np.ndarray) -> BehaviourKnowledgeSpace:
        t = _check(posteriors).shape[1]
        cells = self.cells(posteriors)
        self.total = np.bincount(cells, minlength=2**t).astype(np.float64)
        self.floor = np.bincount(cells, weights=np.asarray(y, np.float64), minlength=2**t)
        return self

    def __call__(self, posteriors: np.ndarray) -> np.ndarray:
        if self.total.size == 0:
            raise RuntimeError("BehaviourKnowledgeSpace: call before fit")
        cells = self.cells(posteriors)
        seen = self.total[cells] > 0
        freq = self.floor[cells] / np.maximum(self.total[cells], 1)
        return np.where(seen, freq, majority_vote(posteriors)).astype(np.float32)

    def get_state(self) -> dict[str, Any]:
        return {"floor": self.floor, "total": self.total}

    def set_state(self, state: dict[str, Any]) -> None:
        self.floor = np.asarray(state["floor"], np.float64)
        self.total = np.asarray(state["total"], np.float64)


def median_rule(posteriors: np.ndarray) -> np.ndarray:
    """The median of the experts' posteriors."""
    return np.median(_check(posteriors), axis=1).astype(np.float32)


def majority_vote(posteriors: np.ndarray) -> np.ndarray:
    """The fraction of experts that vote floor (decision: more than half)."""
    return (_check(posteriors) >= 0.5).mean(axis=1).astype(np.float32)
