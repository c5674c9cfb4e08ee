"""GIST scene descriptor (Oliva and Torralba 2001; thesis 6.4.1).

Gabor filters at 8 orientations and 4 scales applied in the frequency domain to the grey
image (resized to a square), response magnitudes averaged over a 4 x 4 grid:
8 x 4 x 16 = 512 values.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["gabor_bank", "gist"]


def gabor_bank(size: int, *, orientations: int = 8, scales: int = 4) -> np.ndarray:
    """Frequency-domain Gabor transfer functions ``(scales * orientations, size, size)``.

    Scale ``s`` is centred on ``0.3 / 2^s`` cycles per pixel with a radial width of half an
    octave; orientation ``o`` on angle ``pi o / orientations``, angular width
    ``pi / orientations``. Each filter is even (both half-planes), so the response of a
    real image is real up to the phase of the local structure (its magnitude is taken).
    """
    f = np.fft.fftfreq(size)
    fx, fy = np.meshgrid(f, f)
    radius = np.hypot(fx, fy)
    angle = np.arctan2(fy, fx)
    bank = []
    for s in range(scales):
        f0 = 0.3 / 2**s
        radial = np.exp(-0.5 * (np.log(np.maximum(radius, 1e-9) / f0) / (0.55 * math.log(2))) ** 2)
        radial[0, 0] = 0.0
        for o in range(orientations):
            theta = math.pi * o / orientations
            d = np.angle(np.exp(1j * 2 * (angle - theta))) / 2  # orientation difference mod pi
            angular = np.exp(-0.5 * (d / (math.pi / orientations / 1.2)) ** 2)
            bank.append(radial * angular)
    return np.stack(bank)


def gist(
    gray: np.ndarray,
    *,
    size: int = 128,
    orientations: int = 8,
    scales: int = 4,
    grid: int = 4,
    bank: np.ndarray | None = None,
) -> np.ndarray:
    """GIST of a grey image.

    Steps: (1) resize to ``size x size`` and scale to 0..1; (2) local contrast normalisation
    (divide by the local standard deviation, Gaussian of 4 px); (3) Gabor responses by FFT;
    (4) magnitude averaged over ``grid x grid`` blocks.

    Returns:
        ``(orientations * scales * grid * grid,)`` float64 (512 by default).
    """
    import cv2

    g = np.asarray(gray)
    if g.ndim != 2:
        raise ValueError(f"gray must be (H, W), got shape {g.shape}")
    if size % grid:
        raise ValueError(f"size {size} must be a multiple of grid {grid}")
    img = cv2.resize(g.astype(np.float32), (size, size), interpolation=cv2.INTER_AREA) / 255.0
    img = img - cv2.GaussianBlur(img, (0, 0), 4.0)
    img = img / (np.sqrt(cv2.GaussianBlur(img * img, (0, 0), 4.0)) + 0.05)
    bank = gabor_bank(size, orientations=orientations, scales=scales) if bank is None else bank
    response = np.abs(np.fft.ifft2(np.fft.fft2(img)[None] * bank))
    cell = size // grid
    pooled = response.reshape(len(bank), grid, cell, grid, cell).mean(axis=(2, 4))
    return pooled.reshape(-1).astype(np.float64)
