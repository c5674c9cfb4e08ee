"""Seed-based and unsupervised segmentations of the omni view (thesis 2.3.2).

- :func:`confident_seeds`: pixels of the previous frame classified with high confidence,
  the seeds of the seed-based segmentations (the optical flow between frames is small);
- :func:`watershed_segmentation`: marker-based watershed (scikit-image) on the colour
  gradient, each random seed a marker; a region takes its seed's class;
- :func:`region_growing_membership`: ``N_i`` flood fills (OpenCV, fixed colour range) from
  random seeds of class ``i``; the membership of eq. 2.3.4,
  ``mu_i = min(N_i(u, v) / N_i * |union M_i| / mean |M_i|, 1)`` (the thesis prints ``max``,
  which would make every membership at least 1; a membership degree is capped at 1);
- :func:`graph_segmentation`: Felzenszwalb-Huttenlocher (scikit-image) regions, each scored
  by the mean floor probability the previous frame gave its pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from skimage.filters import sobel
from skimage.segmentation import felzenszwalb, watershed

__all__ = [
    "Seeds",
    "confident_seeds",
    "sample_seeds",
    "colour_gradient",
    "watershed_segmentation",
    "region_growing_membership",
    "graph_segmentation",
    "region_mean",
]


@dataclass
class Seeds:
    """Confident pixels of the previous frame.

    Attributes:
        floor, obstacle: ``(H, W)`` bool masks.
        prob: ``(H, W)`` float32 P(floor) of the previous frame (0.5 where unknown).
    """

    floor: np.ndarray
    obstacle: np.ndarray
    prob: np.ndarray


def confident_seeds(prob: np.ndarray, valid: np.ndarray, *, confidence: float = 0.85) -> Seeds:
    """Seeds from a floor probability map: floor where ``prob >= confidence``, obstacle where
    ``prob <= 1 - confidence``, inside ``valid``."""
    if prob.shape != valid.shape:
        raise ValueError(f"prob {prob.shape} and valid {valid.shape} differ in shape")
    prob = np.where(valid, prob, 0.5).astype(np.float32)
    return Seeds(floor=valid & (prob >= confidence), obstacle=valid & (prob <= 1.0 - confidence), prob=prob)


def sample_seeds(mask: np.ndarray, count: int, rng: np.random.Generator) -> np.ndarray:
    """Up to ``count`` distinct random pixels of ``mask`` as ``(N, 2)`` int rows ``(v, u)``."""
    idx = np.flatnonzero(mask)
    if idx.size == 0 or count <= 0:
        return np.zeros((0, 2), np.int64)
    pick = rng.choice(idx, size=min(count, idx.size), replace=False)
    return np.stack(np.unravel_index(pick, mask.shape), axis=1)


def colour_gradient(rgb: np.ndarray) -> np.ndarray:
    """``(H, W)`` float32 elevation image: the largest Sobel magnitude over the colour channels."""
    x = rgb.astype(np.float32) / 255.0
    return np.max(np.stack([sobel(x[..., c]) for c in range(3)]), axis=0).astype(np.float32)


def watershed_segmentation(
    gradient: np.ndarray, seeds: Seeds, valid: np.ndarray, rng: np.random.Generator, *, seeds_per_class: int = 60,
    obstacle_seeds: int | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Marker-based watershed seeded with random confident pixels.

    Args:
        gradient: ``(H, W)`` elevation image (:func:`colour_gradient`).
        seeds: confident pixels of the previous frame.
        valid: ``(H, W)`` bool, the pixels to segment.
        rng: draws the seeds.
        seeds_per_class: markers drawn from each class's confident pixels.
        obstacle_seeds: markers drawn from the obstacle pixels if not ``seeds_per_class``.

    Returns:
        ``regions`` ``(H, W)`` int32 (0 outside ``valid`` or with no marker, else the marker
        id) and ``floor`` ``(H, W)`` float32: 1 where the region's seed is floor, 0 obstacle,
        0.5 without any marker.
    """
    markers = np.zeros(valid.shape, np.int32)
    floor_px = sample_seeds(seeds.floor, seeds_per_class, rng)
    obst_px = sample_seeds(seeds.obstacle, seeds_per_class if obstacle_seeds is None else obstacle_seeds, rng)
    n_floor = len(floor_px)
    pts = np.concatenate([floor_px, obst_px])
    if len(pts) == 0:
        return markers, np.where(valid, 0.5, 0.5).astype(np.float32)
    markers[pts[:, 0], pts[:, 1]] = np.arange(1, len(pts) + 1, dtype=np.int32)
    regions = watershed(gradient, markers, mask=valid).astype(np.int32)
    is_floor = np.zeros(len(pts) + 1, np.float32)
    is_floor[1 : n_floor + 1] = 1.0
    floor = np.where(regions > 0, is_floor[regions], 0.5).astype(np.float32)
    return regions, floor


def region_growing_membership(
    image: np.ndarray,
    seed_mask: np.ndarray,
    valid: np.ndarray,
    rng: np.random.Generator,
    *,
    repetitions: int = 12,
    tolerance: int = 10,
) -> np.ndarray:
    """Membership (eq. 2.3.4) of every pixel to the class of ``seed_mask``.

    Args:
        image: ``(H, W, 3)`` uint8 (smoothed) image to grow regions in.
        seed_mask: ``(H, W)`` bool, confident pixels of the class.
        valid: ``(H, W)`` bool, where regions may grow.
        rng: draws the ``repetitions`` seeds.
        repetitions: ``N_i``, the number of region growings.
        tolerance: largest colour difference per channel to the seed (fixed range), 0..255.

    Returns:
        ``(H, W)`` float32 membership in ``[0, 1]`` (0 everywhere if there are no seeds).
    """
    if image.shape[:2] != seed_mask.shape or seed_mask.shape != valid.shape:
        raise ValueError(f"image {image.shape}, seed_mask {seed_mask.shape} and valid {valid.shape} must share (H, W)")
    h, w = valid.shape
    pts = sample_seeds(seed_mask & valid, repetitions, rng)
    counts = np.zeros((h, w), np.float32)
    if len(pts) == 0:
        return counts
    # floodFill's mask is 2 px larger; non-zero mask pixels block the fill.
    block = np.pad((~valid).astype(np.uint8), 1, constant_values=1)
    flags = 4 | cv2.FLOODFILL_MASK_ONLY | cv2.FLOODFILL_FIXED_RANGE | (2 << 8)
    diff = (tolerance,) * 3
    sizes = []
    img = np.ascontiguousarray(image)
    for v, u in pts:
        mask = block.copy()
        cv2.floodFill(img, mask, (int(u), int(v)), 0, diff, diff, flags)
        region = mask[1:-1, 1:-1] == 2
        counts += region
        sizes.append(int(region.sum()))
    union = float((counts > 0).sum())
    mean_size = max(float(np.mean(sizes)), 1.0)
    return np.minimum(counts / len(pts) * (union / mean_size), 1.0).astype(np.float32)


def region_mean(regions: np.ndarray, values: np.ndarray, valid: np.ndarray, fallback: float = 0.5) -> np.ndarray:
    """``(H, W)`` float32: each pixel gets the mean of ``values`` over the ``valid`` pixels of
    its region (``regions`` int ids >= 0); ``fallback`` for regions without one."""
    ids = regions[valid]
    n = int(regions.max()) + 1
    total = np.bincount(ids, weights=values[valid], minlength=n)
    count = np.bincount(ids, minlength=n)
    mean = np.where(count > 0, total / np.maximum(count, 1), fallback)
    return mean[regions].astype(np.float32)


def graph_segmentation(
    rgb: np.ndarray, seeds: Seeds, valid: np.ndarray, *, scale: float = 120.0, sigma: float = 0.8, min_size: int = 40
) -> tuple[np.ndarray, np.ndarray]:
    """Felzenszwalb-Huttenlocher regions and their floor score from the previous frame.

    Returns:
        ``regions`` ``(H, W)`` int32 ids and ``floor`` ``(H, W)`` float32: the mean previous
        P(floor) over the region's confident pixels (seeds), else over all its valid pixels.
    """
    regions = felzenszwalb(rgb, scale=scale, sigma=sigma, min_size=min_size).astype(np.int32)
    confident = valid & (seeds.floor | seeds.obstacle)
    all_mean = region_mean(regions, seeds.prob, valid)
    conf_mean = region_mean(regions, seeds.prob, confident, fallback=np.nan)
    return regions, np.where(np.isnan(conf_mean), all_mean, conf_mean).astype(np.float32)
