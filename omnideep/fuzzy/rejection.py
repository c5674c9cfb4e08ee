"""Classification with rejection: error at rejection rates, risk-coverage, AURC, region quantiles.

A classifier may reject the queries it is least sure of. Given per-query ``errors`` (1 where
the decision is wrong) and an uncertainty ``scores`` (higher = less sure: conflict, ignorance,
``1 - max softmax``, entropy, ...), rejecting the fraction ``alpha`` with the highest scores
leaves an error rate on the rest (thesis tables 3.1 and 3.2: ``alpha`` in 0, 0.1, ..., 0.4).

* :func:`error_at_rejection`: those error rates;
* :func:`risk_coverage`: the whole curve, risk (error on the accepted) against coverage
  (fraction accepted), accepting queries by increasing score;
* :func:`aurc`: the area under it (lower is better; Geifman & El-Yaniv 2017);
* :func:`region_quantile`: the thesis's region-wise statistics (3.3.2): every pixel gets the
  ``alpha``-quantile (0.2: the 20 % lowest ignored) of a per-pixel value over its region
  (superpixel or watershed basin).

Ties. Uncertainty scores tie heavily (a region quantile gives one score to a whole region;
conflict is exactly 0 wherever one membership is 0), so which of several equal-score queries
a rejection takes must be defined, not left to the order the queries were collected in.
:func:`acceptance` defines it once for everything here: the queries scoring above the
rejection threshold are rejected, those below accepted, and the tie group *at* the threshold
is rejected fractionally, each of its queries accepted with weight ``kept / group size``.
That is the expectation of rejecting the tie group's share uniformly at random, computed
exactly (no generator), and it does not depend on the order of the queries.
:func:`error_at_rejection` and :func:`joint_error_at_rejection` (two scores, both fractions
rejected) weigh the errors by it; :func:`risk_coverage` and :func:`aurc` accept a tie group
together (their points are the group ends, where the weights are 0 or 1).

Inputs may be numpy arrays or torch tensors (any shape; they are flattened); results are
numpy / floats.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch

__all__ = [
    "REJECTION_RATES",
    "acceptance",
    "aurc",
    "error_at_rejection",
    "joint_error_at_rejection",
    "region_quantile",
    "risk_coverage",
]

#: The thesis's rejection rates (tables 3.1, 3.2).
REJECTION_RATES: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4)


def _flat(x: object, name: str) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    a = np.asarray(x)
    if a.dtype == object:
        raise TypeError(f"{name} must be numeric, got an object array")
    return a.reshape(-1)


def _pair(errors: object, scores: object) -> tuple[np.ndarray, np.ndarray]:
    e = _flat(errors, "errors").astype(np.float64)
    s = _flat(scores, "scores").astype(np.float64)
    if e.shape != s.shape:
        raise ValueError(
            f"errors and scores must have the same number of queries, got {e.size} and {s.size}"
        )
    if e.size == 0:
        raise ValueError("errors and scores are empty: no queries to reject from")
    if not np.isfinite(s).all():
        raise ValueError("scores must be finite (NaN or inf found)")
    return e, s


def _check_rate(rate: float) -> float:
    if not 0.0 <= rate < 1.0:
        raise ValueError(f"rejection rates must lie in [0, 1), got {rate}")
    return float(rate)


def _acceptance_sorted(s: np.ndarray, s_sorted: np.ndarray, rate: float) -> np.ndarray:
    """:func:`acceptance` of ``s`` given ``np.sort(s)``."""
    n = s.size
    keep = max(1, n - int(round(_check_rate(rate) * n)))
    threshold = s_sorted[keep - 1]
    below = int(np.searchsorted(s_sorted, threshold, side="left"))
    tied = int(np.searchsorted(s_sorted, threshold, side="right")) - below
    weight = (s < threshold).astype(np.float64)
    weight[s == threshold] = (keep - below) / tied
    return weight


def acceptance(scores: object, rate: float) -> np.ndarray:
    """How much each query is accepted after rejecting the fraction ``rate`` of highest scores.

    ``k = N - round(rate N)`` queries are kept (at least 1). Queries scoring below the ``k``-th
    lowest score get weight 1, above it 0; the ``g`` queries tied *at* it share the remaining
    ``k - below`` places: each gets ``(k - below) / g`` (fractional rejection of the tie group:
    the expectation of rejecting that many of them uniformly at random).

    Args:
        scores: ``(N,)`` (any shape) uncertainty, higher is rejected first.
        rate: rejection fraction in ``[0, 1)``.

    Returns:
        ``(N,)`` float64 weights in ``[0, 1]`` summing to ``k``; the same for any order of the
        queries.
    """
    s = _flat(scores, "scores").astype(np.float64)
    if s.size == 0:
        raise ValueError("scores are empty: no queries to reject from")
    if not np.isfinite(s).all():
        raise ValueError("scores must be finite (NaN or inf found)")
    return _acceptance_sorted(s, np.sort(s), rate)


def error_at_rejection(
    errors: object, scores: object, rates: Sequence[float] = REJECTION_RATES
) -> dict[float, float]:
    """Error rate on the accepted queries after rejecting each fraction of the most uncertain.

    Args:
        errors: ``(N,)`` (any shape) 0/1 or bool, 1 where the decision is wrong.
        scores: same size, uncertainty (higher is rejected first).
        rates: rejection fractions in ``[0, 1)``.

    Returns:
        ``{rate: error}``: the mean error of the ``N - round(rate N)`` lowest-score queries,
        a tie group at the threshold counted fractionally (:func:`acceptance`).
    """
    e, s = _pair(errors, scores)
    s_sorted = np.sort(s)
    out = {}
    for rate in rates:
        w = _acceptance_sorted(s, s_sorted, rate)
        out[float(rate)] = float(np.dot(w, e) / w.sum())
    return out


def joint_error_at_rejection(
    errors: object,
    scores_a: object,
    scores_b: object,
    rates_a: Sequence[float] = REJECTION_RATES,
    rates_b: Sequence[float] = REJECTION_RATES,
) -> dict[tuple[float, float], float]:
    """Error after rejecting the fraction ``a`` with the highest ``scores_a`` *and* the fraction
    ``b`` with the highest ``scores_b`` (the union of both; thesis table 3.2: conflict and
    ignorance).

    Each query is accepted with weight ``acceptance(scores_a, a) * acceptance(scores_b, b)``
    (ties at either threshold fractionally, independently). With ``b = 0`` (or ``a = 0``) this
    is exactly :func:`error_at_rejection` of the other score.

    Args:
        errors: ``(N,)`` 0/1, 1 where wrong.
        scores_a, scores_b: ``(N,)`` two uncertainties.
        rates_a, rates_b: rejection fractions in ``[0, 1)``.

    Returns:
        ``{(a, b): error}``; NaN where nothing is accepted.
    """
    e, sa = _pair(errors, scores_a)
    _, sb = _pair(errors, scores_b)
    sa_sorted, sb_sorted = np.sort(sa), np.sort(sb)
    wa = {float(a): _acceptance_sorted(sa, sa_sorted, a) for a in rates_a}
    wb = {float(b): _acceptance_sorted(sb, sb_sorted, b) for b in rates_b}
    out = {}
    for a, w_a in wa.items():
        for b, w_b in wb.items():
            w = w_a * w_b
            total = w.sum()
            out[(a, b)] = float(np.dot(w, e) / total) if total > 0 else float("nan")
    return out


def risk_coverage(errors: object, scores: object) -> tuple[np.ndarray, np.ndarray]:
    """Risk-coverage curve: accept queries by increasing score, one point per distinct score.

    Args:
        errors: ``(N,)`` 0/1, 1 where wrong.
        scores: ``(N,)`` uncertainty.

    Returns:
        ``coverage (K,)`` (fraction accepted, increasing to 1) and ``risk (K,)`` (error rate of
        the accepted), ``K`` = number of distinct scores.
    """
    e, s = _pair(errors, scores)
    order = np.argsort(s, kind="stable")
    s_sorted, cum = s[order], np.cumsum(e[order])
    # The last query of each group of equal scores.
    ends = np.flatnonzero(np.r_[s_sorted[1:] != s_sorted[:-1], True])
    accepted = ends + 1
    return accepted / e.size, cum[ends] / accepted


def aurc(errors: object, scores: object) -> float:
    """Area under the risk-coverage curve, ``(1/N) sum_k risk(k)`` over accepting ``k = 1..N``.

    A tie group of ``g`` equal scores contributes ``g`` times the risk after accepting all of
    it. An oracle ordering gives the smallest value, a random one about the mean error.
    """
    coverage, risk = risk_coverage(errors, scores)
    widths = np.diff(np.r_[0.0, coverage])
    return float(np.sum(widths * risk))


def region_quantile(values: object, regions: object, alpha: float = 0.2) -> np.ndarray:
    """Replace every pixel's value by the ``alpha``-quantile of the values in its region.

    Thesis 3.3.2: the weak preference of a region is the ``alpha = 0.2`` quantile of its pixels'
    scores (a robust minimum). Quantiles interpolate linearly (``numpy.quantile``'s default).

    Args:
        values: ``(..., H, W)`` per-pixel values (leading axes, e.g. channels, share the regions).
        regions: ``(H, W)`` integer region labels; pixels with a negative label belong to no
            region and keep their value.
        alpha: quantile in ``[0, 1]``.

    Returns:
        ``(..., H, W)`` float64.
    """
    v = values.detach().cpu().numpy() if isinstance(values, torch.Tensor) else np.asarray(values)
    r = regions.detach().cpu().numpy() if isinstance(regions, torch.Tensor) else np.asarray(regions)
    if not 0.0 <= alpha <= 1.0:
        raise ValueError(f"alpha must lie in [0, 1], got {alpha}")
    if r.ndim != 2 or v.ndim < 2 or tuple(v.shape[-2:]) != tuple(r.shape):
        raise ValueError(
            f"values must have shape (..., H, W) matching regions (H, W), got values {tuple(v.shape)} "
            f"and regions {tuple(r.shape)}"
        )
    if not np.issubdtype(r.dtype, np.integer):
        raise TypeError(f"regions must hold integer labels, got dtype {r.dtype}")
    v = v.astype(np.float64)
    lead = v.shape[:-2]
    flat_v = v.reshape(-1, r.size)
    labels = r.reshape(-1)
    inside = labels >= 0
    out = flat_v.copy()
    if not inside.any():
        return out.reshape(v.shape)
    _, ids = np.unique(labels[inside], return_inverse=True)
    counts = np.bincount(ids)
    starts = np.r_[0, np.cumsum(counts)[:-1]]
    pos = alpha * (counts - 1)
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, counts - 1)
    frac = pos - lo
    for c in range(flat_v.shape[0]):
        vals = flat_v[c, inside]
        order = np.lexsort((vals, ids))
        sorted_vals = vals[order]
        q = sorted_vals[starts + lo] + frac * (sorted_vals[starts + hi] - sorted_vals[starts + lo])
        out[c, inside] = q[ids]
    return out.reshape(lead + r.shape)
