"""Naive Bayes experts (thesis eq. 2.3.5).

``p(C_j | x) = 1/Z prod_i p(x_i | C_j) p(C_j)`` with a Gaussian likelihood for continuous
features (``sklearn.naive_bayes.GaussianNB``) and a multinomial (categorical) one for
discrete features (``sklearn.naive_bayes.CategoricalNB``). The two scikit-learn models share
the class prior, which is counted once when their joint log-likelihoods are added.
Classes are :data:`omnideep.classes.FREESPACE` ids (0 obstacle, 1 floor).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from sklearn.naive_bayes import CategoricalNB, GaussianNB

__all__ = ["NaiveBayes"]


class NaiveBayes:
    """A naive Bayes floor/obstacle classifier over mixed features.

    Args:
        discrete: column indices of discrete features (non-negative integers); every other
            column is continuous.
        categories: number of values of each discrete column (same order).
    """

    def __init__(self, discrete: tuple[int, ...] = (), categories: tuple[int, ...] = ()) -> None:
        if len(discrete) != len(categories):
            raise ValueError(f"NaiveBayes: {len(discrete)} discrete columns but {len(categories)} category counts")
        self.discrete = tuple(int(d) for d in discrete)
        self.categories = tuple(int(c) for c in categories)
        self.gaussian: GaussianNB | None = None
        self.categorical: CategoricalNB | None = None
        self.columns = 0

    def _split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if x.ndim != 2 or (self.columns and x.shape[1] != self.columns):
            raise ValueError(f"features must be (N, {self.columns or 'F'}), got {x.shape}")
        cont = [c for c in range(x.shape[1]) if c not in self.discrete]
        disc = np.clip(np.rint(x[:, list(self.discrete)]), 0, np.asarray(self.categories) - 1).astype(np.int64)
        return x[:, cont].astype(np.float64), disc

    def fit(self, x: np.ndarray, y: np.ndarray) -> NaiveBayes:
        """Fit on ``x`` ``(N, F)`` and labels ``y`` ``(N,)`` in ``{0, 1}`` (both present)."""
        y = np.asarray(y).astype(np.int64)
        if set(np.unique(y)) != {0, 1}:
            raise ValueError(f"NaiveBayes.fit needs both classes 0 (obstacle) and 1 (floor), got {np.unique(y).tolist()}")
        self.columns = x.shape[1]
        cont, disc = self._split(x)
        self.gaussian = GaussianNB(var_smoothing=1e-6).fit(cont, y) if cont.shape[1] else None
        self.categorical = CategoricalNB(alpha=1.0, min_categories=list(self.categories)).fit(disc, y) if disc.shape[1] else None
        return self

    def predict_proba(self, x: np.ndarray) -> np.ndarray:
        """P(floor) ``(N,)`` float32 for features ``x`` ``(N, F)``."""
        if self.gaussian is None and self.categorical is None:
            raise RuntimeError("NaiveBayes: predict before fit")
        cont, disc = self._split(x)
        jll = np.zeros((len(x), 2))
        prior = None
        if self.gaussian is not None:
            jll += self.gaussian.predict_joint_log_proba(cont)
            prior = np.log(self.gaussian.class_prior_)
        if self.categorical is not None:
            jll += self.categorical.predict_joint_log_proba(disc)
            if prior is not None:
                jll -= prior  # the prior is in both terms: count it once
        jll -= jll.max(axis=1, keepdims=True)
        p = np.exp(jll)
        return (p[:, 1] / p.sum(axis=1)).astype(np.float32)

    def get_state(self) -> dict[str, Any]:
        return {
            "discrete": list(self.discrete),
            "categories": list(self.categories),
            "columns": self.columns,
            "gaussian": self.gaussian,
            "categorical": self.categorical,
        }

    @classmethod
    def from_state(cls, state: dict[str, Any]) -> NaiveBayes:
        nb = cls(tuple(state["discrete"]), tuple(state["categories"]))
        nb.columns = int(state["columns"])
        nb.gaussian = state["gaussian"]
        nb.categorical = state["categorical"]
        return nb
