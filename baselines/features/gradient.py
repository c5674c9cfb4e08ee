"""Gradient features: HOG cells and blocks (Dalal and Triggs 2005; thesis 5.3.4, 6.4.1, 7.5),
spatial-pyramid HOG (Bosch et al. 2007) and dense SIFT / PHOW (6.4.1).

HOG here follows the thesis: gradients with the ``[-1, 0, 1]`` kernels without smoothing,
unsigned orientations (0..180 degrees) in 9 bins, each pixel voting with its gradient
magnitude, 8 x 8 pixel cells, blocks of 2 x 2 (or 3 x 3) cells L2-normalised.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "gradients",
    "hog_cells",
    "hog_blocks",
    "hog_pyramid",
    "dense_sift",
    "phow",
]


def gradients(gray: np.ndarray, *, signed: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Magnitude and orientation of ``(H, W)`` grey values, from the ``[-1, 0, 1]`` derivative
    kernels (borders replicated): unsigned in ``[0, pi)`` or signed in ``[0, 2 pi)``, radians."""
    g = np.asarray(gray, np.float64)
    if g.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {g.shape}")
    p = np.pad(g, 1, mode="edge")
    gx = p[1:-1, 2:] - p[1:-1, :-2]
    gy = p[2:, 1:-1] - p[:-2, 1:-1]
    return np.hypot(gx, gy), np.mod(np.arctan2(gy, gx), 2 * math.pi if signed else math.pi)


def hog_cells(
    gray: np.ndarray, *, cell: int = 8, bins: int = 9, weight: np.ndarray | None = None, signed: bool = False
) -> np.ndarray:
    """Orientation histograms of ``cell x cell`` pixel cells.

    Args:
        gray: ``(H, W)`` grey image.
        cell: cell side, pixels (the image is cropped to whole cells).
        bins: orientation bins over 0..180 degrees (0..360 if ``signed``), votes linearly
            interpolated between the two nearest bin centres.
        weight: optional ``(H, W)`` per-pixel factor on the votes (e.g. a validity mask).

    Returns:
        ``(H // cell, W // cell, bins)`` float64, unnormalised (sum of magnitudes).
    """
    mag, ang = gradients(gray, signed=signed)
    if weight is not None:
        mag = mag * np.asarray(weight, np.float64)
    rows, cols = mag.shape[0] // cell, mag.shape[1] // cell
    mag, ang = mag[: rows * cell, : cols * cell], ang[: rows * cell, : cols * cell]
    pos = ang / (2 * math.pi if signed else math.pi) * bins - 0.5
    lo = np.floor(pos).astype(np.int64)
    frac = pos - lo
    cell_index = (np.arange(rows * cell)[:, None] // cell) * cols + (np.arange(cols * cell)[None, :] // cell)
    out = np.zeros(rows * cols * bins)
    for b, w in ((lo % bins, 1.0 - frac), ((lo + 1) % bins, frac)):
        out += np.bincount((cell_index * bins + b).ravel(), (mag * w).ravel(), minlength=rows * cols * bins)
    return out.reshape(rows, cols, bins)


def hog_blocks(cells: np.ndarray, *, block: int = 2, eps: float = 1e-6) -> np.ndarray:
    """L2-normalised blocks of ``block x block`` cells (stride one cell).

    Args:
        cells: ``(R, C, bins)`` from :func:`hog_cells`.

    Returns:
        ``(R - block + 1, C - block + 1, block * block * bins)`` float64.
    """
    r, c, b = cells.shape
    if r < block or c < block:
        raise ValueError(f"need at least {block}x{block} cells for a block, got {r}x{c}")
    out = np.stack(
        [cells[i : r - block + 1 + i, j : c - block + 1 + j] for i in range(block) for j in range(block)],
        axis=2,
    ).reshape(r - block + 1, c - block + 1, block * block * b)
    return out / np.sqrt((out**2).sum(axis=2, keepdims=True) + eps**2)


def hog_pyramid(gray: np.ndarray, *, levels: int = 3, bins: int = 9) -> np.ndarray:
    """Spatial-pyramid HOG of a window: at level ``l`` the window is split into ``2^l x 2^l``
    cells whose orientation histograms are L2-normalised and stacked (Bosch et al. 2007).

    Args:
        gray: ``(H, W)`` window, ``H, W >= 2^(levels-1)``.

    Returns:
        ``(bins * sum(4^l),)`` float64 (189 for 3 levels and 9 bins).
    """
    g = np.asarray(gray, np.float64)
    mag, ang = gradients(g)
    h, w = g.shape
    b = np.minimum((ang / math.pi * bins).astype(np.int64), bins - 1)
    parts = []
    for level in range(levels):
        n = 2**level
        if h < n or w < n:
            raise ValueError(f"window {h}x{w} too small for pyramid level {level} ({n}x{n} cells)")
        ri = np.minimum(np.arange(h) * n // h, n - 1)
        ci = np.minimum(np.arange(w) * n // w, n - 1)
        idx = (ri[:, None] * n + ci[None, :]) * bins + b
        hist = np.bincount(idx.ravel(), mag.ravel(), minlength=n * n * bins).reshape(n * n, bins)
        parts.append((hist / np.sqrt((hist**2).sum(axis=1, keepdims=True) + 1e-12)).ravel())
    return np.concatenate(parts)


def dense_sift(
    gray: np.ndarray, mask: np.ndarray | None = None, *, step: int = 8, size: float = 16.0
) -> tuple[np.ndarray, np.ndarray]:
    """Dense SIFT descriptors (VLFeat ``dsift`` style): flat spatial window, fixed scale and
    orientation, on a regular grid.

    Steps: (1) signed gradient orientation histograms (8 bins) of ``size / 4`` pixel cells;
    (2) at every grid point, the 4 x 4 cells around it side by side (128 values); (3) SIFT
    normalisation: L2, clip at 0.2, L2 again.

    Args:
        gray: ``(H, W)`` grey image.
        mask: keep descriptors whose centre lies where ``mask`` is set.
        step: grid step, pixels (8 in the thesis).
        size: descriptor side, pixels (4 x 4 spatial bins of ``size / 4`` pixels).

    Returns:
        ``descriptors (N, 128)`` float32 and ``positions (N, 2)`` float32 ``(u, v)`` centres.
    """
    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {g.shape}")
    cell = max(int(round(size / 4)), 1)
    if step % cell:
        raise ValueError(f"step {step} must be a multiple of the spatial bin {cell} px")
    cells = hog_cells(g.astype(np.float64), cell=cell, bins=8, signed=True)
    rows, cols = cells.shape[:2]
    stride = step // cell
    r0 = np.arange(0, rows - 3, stride)
    c0 = np.arange(0, cols - 3, stride)
    if len(r0) == 0 or len(c0) == 0:
        return np.zeros((0, 128), np.float32), np.zeros((0, 2), np.float32)
    desc = np.stack(
        [cells[r0[:, None] + i, c0[None, :] + j] for i in range(4) for j in range(4)], axis=2
    ).reshape(len(r0), len(c0), 128)
    vv = (r0[:, None] + 2) * cell + np.zeros((1, len(c0)))
    uu = (c0[None, :] + 2) * cell + np.zeros((len(r0), 1))
    keep = np.ones(vv.shape, bool)
    if mask is not None:
        m = np.asarray(mask, bool)
        keep = m[np.minimum(vv.astype(int), m.shape[0] - 1), np.minimum(uu.astype(int), m.shape[1] - 1)]
    d = desc[keep]
    d = d / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-9)
    d = np.minimum(d, 0.2)
    d = d / (np.linalg.norm(d, axis=1, keepdims=True) + 1e-9)
    pos = np.stack([uu[keep], vv[keep]], axis=1)
    return d.astype(np.float32), pos.astype(np.float32)


def phow(
    rgb: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    colour: str = "gray",
    sizes: tuple[float, ...] = (8.0, 16.0),
    step: int = 8,
) -> tuple[np.ndarray, np.ndarray]:
    """PHOW (Bosch et al. 2007): dense SIFT at several scales, optionally per colour channel.

    Args:
        rgb: ``(H, W, 3)`` uint8.
        colour: ``gray`` (128-D), ``rgb`` or ``hsv`` (the three channels' descriptors side by
            side, 384-D).
        sizes: keypoint diameters (the thesis reports two scales).

    Returns:
        ``descriptors (N, D)`` float32 and ``positions (N, 2)``.
    """
    from omnideep.baselines.features.colour import to_space

    if colour == "gray":
        import cv2

        channels = [cv2.cvtColor(np.ascontiguousarray(rgb, np.uint8), cv2.COLOR_RGB2GRAY)]
    elif colour in ("rgb", "hsv"):
        img = to_space(rgb, colour)
        channels = [np.ascontiguousarray(img[..., c]) for c in range(3)]
    else:
        raise ValueError(f"unknown PHOW colour {colour!r} (gray, rgb, hsv)")
    descs, poss = [], []
    for size in sizes:
        per = [dense_sift(ch, mask, step=step, size=size) for ch in channels]
        descs.append(np.concatenate([d for d, _ in per], axis=1))
        poss.append(per[0][1])
    return np.concatenate(descs), np.concatenate(poss)
