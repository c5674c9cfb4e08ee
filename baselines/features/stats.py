"""Per-region statistics of pixel values, vectorised over all regions of a label image.

Every function takes flat ``values (N,)`` or ``(N, C)`` and ``labels (N,)`` in ``0 .. R-1`` (pixels
of no region removed beforehand) and returns one row per region; empty regions get zeros.
"""

from __future__ import annotations

import numpy as np

__all__ = ["region_mean", "region_std", "region_quantiles", "region_minmax", "region_histogram"]


def _as_2d(values: np.ndarray) -> np.ndarray:
    values = np.asarray(values, np.float64)
    return values[:, None] if values.ndim == 1 else values


def region_mean(values: np.ndarray, labels: np.ndarray, num: int) -> np.ndarray:
    """``(R, C)`` mean of ``values (N, C)`` per region."""
    v = _as_2d(values)
    count = np.bincount(labels, minlength=num).astype(np.float64)
    sums = np.stack([np.bincount(labels, v[:, c], minlength=num) for c in range(v.shape[1])], axis=1)
    return sums / np.maximum(count, 1.0)[:, None]


def region_std(values: np.ndarray, labels: np.ndarray, num: int) -> np.ndarray:
    """``(R, C)`` population standard deviation per region."""
    v = _as_2d(values)
    mean = region_mean(v, labels, num)
    return np.sqrt(np.maximum(region_mean(v * v, labels, num) - mean * mean, 0.0))


def region_quantiles(values: np.ndarray, labels: np.ndarray, num: int, qs: tuple[float, ...]) -> np.ndarray:
    """``(R, C, len(qs))`` quantiles (nearest rank, lower) of each channel per region."""
    v = _as_2d(values)
    count = np.bincount(labels, minlength=num)
    start = np.concatenate([[0], np.cumsum(count)[:-1]])
    out = np.zeros((num, v.shape[1], len(qs)))
    has = count > 0
    for c in range(v.shape[1]):
        order = np.lexsort((v[:, c], labels))
        sorted_v = v[order, c]
        for k, q in enumerate(qs):
            idx = start + np.floor(q * np.maximum(count - 1, 0)).astype(np.int64)
            out[has, c, k] = sorted_v[idx[has]]
    return out


def region_minmax(values: np.ndarray, labels: np.ndarray, num: int) -> tuple[np.ndarray, np.ndarray]:
    """``(R, C)`` minimum and maximum per region."""
    v = _as_2d(values)
    lo = np.full((num, v.shape[1]), np.inf)
    hi = np.full((num, v.shape[1]), -np.inf)
    for c in range(v.shape[1]):
        np.minimum.at(lo[:, c], labels, v[:, c])
        np.maximum.at(hi[:, c], labels, v[:, c])
    lo[~np.isfinite(lo)] = 0.0
    hi[~np.isfinite(hi)] = 0.0
    return lo, hi


def region_histogram(bins: np.ndarray, labels: np.ndarray, num: int, num_bins: int) -> np.ndarray:
    """``(R, num_bins)`` normalised histogram of integer ``bins (N,)`` in ``0 .. num_bins-1``."""
    counts = np.bincount(labels * num_bins + np.asarray(bins, np.int64), minlength=num * num_bins)
    counts = counts.reshape(num, num_bins).astype(np.float64)
    return counts / np.maximum(counts.sum(axis=1, keepdims=True), 1.0)
