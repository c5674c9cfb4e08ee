"""Local self-similarity descriptor (SSIM; Shechtman and Irani 2007; thesis 6.4.4).

At a grid point ``q`` the small patch around ``q`` is compared with every patch of the
surrounding region: the sum of squared differences (SSD) of their CIE L*a*b* colours gives a
correlation surface ``S_q(d) = exp(-SSD_q(d) / max(var_noise, var_auto(q)))``, with
``var_auto(q)`` the largest SSD of the patches one pixel away (the patch's own sensitivity to
small shifts). The surface is binned in log-polar coordinates (4 radial x 20 angular bins, offsets from 0.15 to 1
region radius);
each bin keeps its maximum and the 80 values are stretched linearly to ``[0, 1]``.
The descriptors of an image are collected in a bag of words (:mod:`omnideep.baselines.features.bow`).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["log_polar_bins", "self_similarity"]


def log_polar_bins(radius: int, radial_bins: int = 4, angular_bins: int = 20, *, inner: float = 0.15) -> np.ndarray:
    """Bin index of every offset of the ``(2 radius + 1)^2`` window (row-major), or ``-1``
    for offsets nearer than ``inner * radius`` or beyond ``radius``.

    Radial bin edges are log-uniform (``geomspace(inner * radius, radius)``), angular bins
    uniform over ``[0, 2 pi)``; ``index = radial * angular_bins + angular``.

    Raises:
        ValueError: if some bin holds no offset (``radius`` too small for the grid).
    """
    if radius < 1 or radial_bins < 1 or angular_bins < 1 or not 0.0 < inner < 1.0:
        raise ValueError(f"need radius, radial_bins, angular_bins >= 1 and 0 < inner < 1, got {radius}, {radial_bins}, {angular_bins}, {inner}")
    dv, du = np.mgrid[-radius : radius + 1, -radius : radius + 1]
    r = np.hypot(du, dv)
    edges = np.geomspace(inner * radius, radius, radial_bins + 1)
    radial = np.clip(np.searchsorted(edges, r, side="left") - 1, 0, radial_bins - 1)
    angular = np.minimum((np.mod(np.arctan2(dv, du), 2 * math.pi) / (2 * math.pi) * angular_bins).astype(np.int64), angular_bins - 1)
    index = radial * angular_bins + angular
    index[(r <= edges[0]) | (r > radius)] = -1
    empty = np.setdiff1d(np.arange(radial_bins * angular_bins), index)
    if len(empty):
        raise ValueError(f"radius {radius} px leaves {len(empty)} of {radial_bins}x{angular_bins} log-polar bins without an offset; use a larger radius")
    return index.ravel()


def self_similarity(
    rgb: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    patch: int = 5,
    radius: int = 20,
    radial_bins: int = 4,
    angular_bins: int = 20,
    step: int = 8,
    noise_var: float = 1875.0,
) -> tuple[np.ndarray, np.ndarray]:
    """Self-similarity descriptors on a regular grid.

    Steps: (1) L*a*b* image (OpenCV's 8-bit scaling, float); (2) for every grid point whose
    region lies inside the image and whose centre is in ``mask``, the SSD surface of its
    ``patch x patch`` patch over the ``(2 radius + 1)^2`` offsets (``cv2.matchTemplate``);
    (3) ``S = exp(-SSD / max(noise_var, var_auto))``, offsets landing outside ``mask`` get 0;
    (4) the maximum per log-polar bin (:func:`log_polar_bins`); (5) linear stretch to
    ``[0, 1]``; descriptors with no contrast between bins (a uniform region, or nothing
    valid around) are dropped.

    Args:
        rgb: ``(H, W, 3)`` uint8 image.
        mask: optional ``(H, W)`` bool, where descriptors and compared patches may lie.
        patch: patch side, pixels (5 in the thesis).
        radius: region radius, pixels (the thesis uses 40 on larger images; 20 on our 256 px
            omni images covers a similar share of the mirror annulus).
        radial_bins, angular_bins: log-polar grid (4 x 20 = 80 values).
        step: grid spacing, pixels.
        noise_var: the SSD of acceptable photometric variation (``patch^2 * 3`` squared
            L*a*b* differences; the default allows 5 levels per value).

    Returns:
        ``descriptors (N, radial_bins * angular_bins)`` float32 in ``[0, 1]`` and
        ``positions (N, 2)`` float32 ``(u, v)`` centres.
    """
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"rgb must be (H, W, 3), got shape {rgb.shape}")
    if patch < 1 or patch % 2 == 0:
        raise ValueError(f"patch must be an odd number of pixels, got {patch}")
    h, w = rgb.shape[:2]
    valid = np.ones((h, w), bool) if mask is None else np.asarray(mask, bool)
    if valid.shape != (h, w):
        raise ValueError(f"mask must be {(h, w)}, got {valid.shape}")
    dim = radial_bins * angular_bins
    half = patch // 2
    reach = radius + half
    lab = cv2.cvtColor(np.ascontiguousarray(rgb, np.uint8), cv2.COLOR_RGB2LAB).astype(np.float32)
    vs, us = np.arange(reach, h - reach, step), np.arange(reach, w - reach, step)
    vv, uu = np.meshgrid(vs, us, indexing="ij")
    keep = valid[vv, uu] if vv.size else np.zeros(vv.shape, bool)
    centres = np.stack([uu[keep], vv[keep]], axis=1)
    if len(centres) == 0:
        return np.zeros((0, dim), np.float32), np.zeros((0, 2), np.float32)

    side = 2 * radius + 1
    bins = log_polar_bins(radius, radial_bins, angular_bins)
    order = np.argsort(bins, kind="stable")
    order = order[bins[order] >= 0]
    starts = np.searchsorted(bins[order], np.arange(dim))
    near = np.zeros((side, side), bool)
    near[radius - 1 : radius + 2, radius - 1 : radius + 2] = True
    near[radius, radius] = False
    surfaces = np.empty((len(centres), side * side), np.float32)
    for i, (u, v) in enumerate(centres):
        window = lab[v - reach : v + reach + 1, u - reach : u + reach + 1]
        template = lab[v - half : v + half + 1, u - half : u + half + 1]
        ssd = cv2.matchTemplate(window, template, cv2.TM_SQDIFF)
        var = max(noise_var, float(ssd[near].max()))
        s = np.exp(-np.maximum(ssd, 0.0) / var)
        s[~valid[v - radius : v + radius + 1, u - radius : u + radius + 1]] = 0.0
        surfaces[i] = s.ravel()
    desc = np.maximum.reduceat(surfaces[:, order], starts, axis=1)
    lo, hi = desc.min(axis=1, keepdims=True), desc.max(axis=1, keepdims=True)
    informative = (hi - lo)[:, 0] > 1e-3
    desc = (desc[informative] - lo[informative]) / (hi - lo)[informative]
    return desc.astype(np.float32), centres[informative].astype(np.float32)
