"""SVM kernels of the thesis (eqs. 6.6.7-6.6.12) as kernel-matrix functions.

Each takes ``X (n, d)`` and ``Y (m, d)`` and returns ``K (n, m)`` float64. The chi-square and
histogram-intersection kernels expect non-negative inputs (histograms).
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "linear_kernel",
    "rbf_kernel",
    "chi2_distance",
    "chi2_kernel",
    "exp_chi2_kernel",
    "intersection_kernel",
    "KERNELS",
]



def _check(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    x = np.atleast_2d(np.asarray(x, np.float64))
    y = np.atleast_2d(np.asarray(y, np.float64))
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"feature dimensions differ: X {x.shape} vs Y {y.shape}")
    return x, y


def _check_nonneg(x: np.ndarray, name: str) -> None:
    if np.any(x < 0):
        raise ValueError(f"{name} needs non-negative (histogram) features; min {x.min():.3g}")


def linear_kernel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``K = x . y`` (6.6.7)."""
    x, y = _check(x, y)
    return x @ y.T


def rbf_kernel(x: np.ndarray, y: np.ndarray, *, gamma: float) -> np.ndarray:
    """``K = exp(-gamma |x - y|^2)`` (6.6.8 with ``gamma = 1 / (2 sigma^2)``)."""
    x, y = _check(x, y)
    d2 = (x * x).sum(1)[:, None] + (y * y).sum(1)[None, :] - 2 * x @ y.T
    return np.exp(-gamma * np.maximum(d2, 0.0))


def _l1(x: np.ndarray) -> np.ndarray:
    return x.sum(axis=1)


def chi2_distance(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """``D = 1/2 sum (x - y)^2 / (x + y)`` (6.6.12), terms with ``x + y = 0`` count 0."""
    from sklearn.metrics.pairwise import additive_chi2_kernel

    x, y = _check(x, y)
    _check_nonneg(x, "chi2_distance")
    _check_nonneg(y, "chi2_distance")
    return np.maximum(-0.5 * additive_chi2_kernel(x, y), 0.0)


def chi2_kernel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Additive chi-square kernel ``K = sum 2 x y / (x + y)`` (6.6.9), positive semi-definite.

    Computed as ``(|x|_1 + |y|_1) / 2 - D_chi2(x, y)`` (the same sum, termwise
    ``2xy/(x+y) = (x+y)/2 - (x-y)^2 / (2(x+y))``).
    """
    x, y = _check(x, y)
    return 0.5 * (_l1(x)[:, None] + _l1(y)[None, :]) - chi2_distance(x, y)


def exp_chi2_kernel(x: np.ndarray, y: np.ndarray, *, mu: float) -> np.ndarray:
    """``K = exp(-mu D_chi2(x, y))`` (6.6.10); ``mu`` is usually 1 / mean training distance."""
    return np.exp(-mu * chi2_distance(x, y))


def intersection_kernel(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Histogram intersection ``K = sum min(x, y)`` (6.6.11), as
    ``(|x|_1 + |y|_1 - |x - y|_1) / 2``."""
    from sklearn.metrics.pairwise import manhattan_distances

    x, y = _check(x, y)
    _check_nonneg(x, "intersection_kernel")
    _check_nonneg(y, "intersection_kernel")
    return 0.5 * (_l1(x)[:, None] + _l1(y)[None, :] - manhattan_distances(x, y))


#: Kernel names used by the place baselines' ``kernel`` option.
KERNELS = ("linear", "rbf", "chi2", "exp_chi2", "intersection")
