"""Texture features: the single-scale MR8 subset (thesis 4.4.5) and rotation-invariant LBPs (6.4.2).

* MR8 (Varma and Zisserman 2005) at the one scale the thesis keeps (``sigma_x = 1``,
  ``sigma_y = 3``): an edge (first derivative) and a bar (second derivative) filter at six
  orientations, plus an isotropic Gaussian and a Laplacian of Gaussian. The thesis keeps, per
  superpixel, the histogram of which filter responds most and the mean absolute response.
* LBP-riu (Ojala et al. 2002): uniform rotation-invariant patterns (``riu2``, P + 2 codes) at
  several radii, concatenated (multi-resolution).
* LBP-HF (Ahonen et al. 2009): histograms of the rotation-variant uniform patterns, made
  rotation invariant globally by the magnitude of their discrete Fourier transform over the
  rotation index.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

__all__ = [
    "mr8_bank",
    "mr8_responses",
    "MR8_NAMES",
    "lbp_riu_histogram",
    "lbp_hf_histogram",
    "local_entropy",
]

_MR8_ORIENTATIONS = 6


def _mr8_names() -> tuple[str, ...]:
    names = [f"edge{k * 30}" for k in range(_MR8_ORIENTATIONS)]
    names += [f"bar{k * 30}" for k in range(_MR8_ORIENTATIONS)]
    return tuple(names + ["gaussian", "log"])


#: Names of the 14 filters of :func:`mr8_bank`, in order.
MR8_NAMES = _mr8_names()


def mr8_bank(sigma_x: float = 1.0, sigma_y: float = 3.0, sigma_iso: float = 10.0) -> list[np.ndarray]:
    """The single-scale MR8 filters (see the module docstring), as float32 kernels.

    Anisotropic filters: a Gaussian with ``sigma_y`` along the filter's axis and ``sigma_x``
    across it, differentiated once (edge) or twice (bar) across the axis, at orientations
    0, 30, ..., 150 degrees; zero mean, unit L1 norm. Isotropic: Gaussian and Laplacian of
    Gaussian with ``sigma_iso`` (pixels).
    """
    half = int(math.ceil(3 * max(sigma_x, sigma_y)))
    y, x = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    bank: list[np.ndarray] = []
    for order in (1, 2):
        for k in range(_MR8_ORIENTATIONS):
            theta = math.pi * k / _MR8_ORIENTATIONS
            across = x * math.cos(theta) + y * math.sin(theta)
            along = -x * math.sin(theta) + y * math.cos(theta)
            g = np.exp(-0.5 * (across**2 / sigma_x**2 + along**2 / sigma_y**2))
            f = -across / sigma_x**2 * g if order == 1 else (across**2 / sigma_x**4 - 1 / sigma_x**2) * g
            f -= f.mean()
            bank.append((f / np.abs(f).sum()).astype(np.float32))
    half = int(math.ceil(3 * sigma_iso))
    y, x = np.mgrid[-half : half + 1, -half : half + 1].astype(np.float64)
    r2 = x**2 + y**2
    g = np.exp(-0.5 * r2 / sigma_iso**2)
    bank.append((g / g.sum()).astype(np.float32))
    log = (r2 / sigma_iso**4 - 2 / sigma_iso**2) * g
    log -= log.mean()
    bank.append((log / np.abs(log).sum()).astype(np.float32))
    return bank


def mr8_responses(gray: np.ndarray, bank: list[np.ndarray] | None = None) -> np.ndarray:
    """Filter responses ``(F, H, W)`` float32 of a grey image ``(H, W)`` (values 0..1).

    The isotropic Gaussian response is the smoothed intensity itself; edge, bar and LoG
    responses are signed (take ``abs`` for magnitudes).
    """
    import cv2

    gray = np.asarray(gray, np.float32)
    if gray.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {gray.shape}")
    bank = mr8_bank() if bank is None else bank
    return np.stack([cv2.filter2D(gray, cv2.CV_32F, f, borderType=cv2.BORDER_REFLECT) for f in bank])


def local_entropy(gray_u8: np.ndarray, size: int = 9) -> np.ndarray:
    """Shannon entropy (bits) of the intensities in a ``size x size`` window around each pixel.

    Args:
        gray_u8: ``(H, W)`` uint8.

    Returns:
        ``(H, W)`` float32.
    """
    from skimage.filters.rank import entropy

    if gray_u8.dtype != np.uint8 or gray_u8.ndim != 2:
        raise ValueError(f"gray_u8 must be (H, W) uint8, got {gray_u8.dtype} {gray_u8.shape}")
    return entropy(gray_u8, np.ones((size, size), bool)).astype(np.float32)


def _masked_hist(codes: np.ndarray, mask: np.ndarray | None, num: int) -> np.ndarray:
    c = codes if mask is None else codes[mask]
    h = np.bincount(c.ravel().astype(np.int64), minlength=num).astype(np.float64)
    return h / max(h.sum(), 1.0)


def lbp_riu_histogram(
    gray: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    scales: tuple[tuple[int, float], ...] = ((8, 1.0), (16, 2.0), (24, 3.0)),
) -> np.ndarray:
    """Multi-resolution rotation-invariant uniform LBP histogram.

    Args:
        gray: ``(H, W)`` grey image.
        mask: ``(H, W)`` bool pixels that count (e.g. the mirror annulus).
        scales: ``(P, R)`` neighbours and radius (pixels) per resolution.

    Returns:
        ``(sum(P + 2),)`` float64, each resolution's histogram normalised to sum 1.
    """
    from skimage.feature import local_binary_pattern

    gray = np.asarray(gray)
    if gray.dtype != np.uint8:
        gray = gray.astype(np.float64)
    if gray.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {gray.shape}")
    parts = [
        _masked_hist(local_binary_pattern(gray, p, r, method="uniform"), mask, p + 2) for p, r in scales
    ]
    return np.concatenate(parts)


@lru_cache(maxsize=8)
def _uniform_lookup(p: int) -> np.ndarray:
    """Bin of each raw P-bit LBP code in the LBP-HF layout.

    Bins ``(n - 1) * P + r`` for uniform codes with ``n`` ones (1..P-1) starting at rotation
    ``r``; then all-zeros, all-ones and non-uniform.
    """
    lookup = np.empty(2**p, np.int64)
    for code in range(2**p):
        bits = [(code >> i) & 1 for i in range(p)]
        n = sum(bits)
        transitions = sum(bits[i] != bits[(i + 1) % p] for i in range(p))
        if n == 0:
            lookup[code] = (p - 1) * p
        elif n == p:
            lookup[code] = (p - 1) * p + 1
        elif transitions > 2:
            lookup[code] = (p - 1) * p + 2
        else:
            r = next(i for i in range(p) if bits[i] == 1 and bits[i - 1] == 0)
            lookup[code] = (n - 1) * p + r
    lookup.setflags(write=False)
    return lookup


def lbp_hf_histogram(
    gray: np.ndarray,
    mask: np.ndarray | None = None,
    *,
    scales: tuple[tuple[int, float], ...] = ((8, 1.0), (16, 2.0)),
) -> np.ndarray:
    """LBP histogram Fourier features (Ahonen et al. 2009), multi-resolution.

    Per resolution: the histogram ``h[n, r]`` of uniform patterns with ``n`` ones at rotation
    ``r``, ``|DFT_r h[n, :]|`` for frequencies ``0 .. P/2``, and the three other bins (all
    zeros, all ones, non-uniform). A rotation of the image by ``360 / P`` degrees shifts ``r``
    cyclically and leaves the magnitudes unchanged.

    Returns:
        ``(sum((P - 1)(P // 2 + 1) + 3),)`` float64.
    """
    from skimage.feature import local_binary_pattern

    gray = np.asarray(gray)
    if gray.dtype != np.uint8:
        gray = gray.astype(np.float64)
    if gray.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {gray.shape}")
    parts = []
    for p, r in scales:
        codes = local_binary_pattern(gray, p, r, method="default").astype(np.int64)
        h = _masked_hist(_uniform_lookup(p)[codes], mask, (p - 1) * p + 3)
        spectrum = np.abs(np.fft.rfft(h[: (p - 1) * p].reshape(p - 1, p), axis=1))
        parts.append(np.concatenate([spectrum.ravel(), h[(p - 1) * p :]]))
    return np.concatenate(parts)
