"""Scaramuzza's polynomial omnidirectional camera model (OCamCalib; thesis eq. 5.3.1).

A pixel is first centred and un-skewed by the affine part, then lifted to the ray
``(x_m, y_m, f(rho))`` with ``f(rho) = a0 + a1 rho + ... + aN rho^N`` (``ss`` in OCamCalib)::

    [row - xc_row]   [c  d] [x_m]
    [col - yc_col] = [e  1] [y_m]

OCamCalib works in its own frame (``x`` along rows, ``y`` along columns, the scene at
negative ``z``). omnideep's camera frame has ``x`` along columns, ``y`` along rows and the
optical axis ``z`` towards the scene, so ``(x, y, z)_omnideep = (y, x, -z)_ocam``. The
projection uses OCamCalib's inverse polynomial ``invpol`` (``rho = invpol(theta)`` with
``theta = atan(z_ocam / sqrt(x^2 + y^2))``), which :meth:`ScaramuzzaCamera.fit_inverse`
can compute from ``ss``.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from omnideep.geometry.camera import ImageAnnulus, check_last_dim, dataclass_to_dict

__all__ = ["ScaramuzzaCamera", "load_ocamcalib", "polyval"]


def polyval(coeffs: Any, x: torch.Tensor) -> torch.Tensor:
    """Evaluate ``sum_i coeffs[i] * x**i`` (constant term first, OCamCalib's order) by Horner."""
    n = len(coeffs)
    out = torch.zeros_like(x) + coeffs[n - 1]
    for i in range(n - 2, -1, -1):
        out = out * x + coeffs[i]
    return out


@dataclass(frozen=True)
class ScaramuzzaCamera:
    """An OCamCalib polynomial camera.

    Attributes:
        ss: coefficients of ``f(rho)``, constant first (OCamCalib ``ss``), pixels.
        invpol: coefficients of ``rho(theta)``, constant first (OCamCalib ``invpol``).
        cx: column of the distortion centre, pixels (OCamCalib ``yc``).
        cy: row of the distortion centre, pixels (OCamCalib ``xc``).
        c, d, e: OCamCalib's affine parameters (acting on ``(row, col)``).
        width, height: image size, pixels.
        r_min, r_max: useful annulus radii around ``(cx, cy)``, pixels.
    """

    ss: tuple[float, ...]
    invpol: tuple[float, ...]
    cx: float
    cy: float
    width: int
    height: int
    c: float = 1.0
    d: float = 0.0
    e: float = 0.0
    r_min: float = 0.0
    r_max: float = float("inf")

    def __post_init__(self) -> None:
        if len(self.ss) < 2:
            raise ValueError(f"ScaramuzzaCamera: ss needs at least 2 coefficients, got {len(self.ss)}")
        if abs(self.c - self.d * self.e) < 1e-12:
            raise ValueError("ScaramuzzaCamera: affine matrix [[c, d], [e, 1]] is singular")

    @property
    def annulus(self) -> ImageAnnulus:
        return ImageAnnulus(self.width, self.height, self.cx, self.cy, self.r_min, self.r_max)

    def unproject(self, pixels: torch.Tensor) -> torch.Tensor:
        """Pixels ``(..., 2)`` -> unit rays ``(..., 3)`` in omnideep's camera frame."""
        check_last_dim(pixels, 2, "pixels")
        dr = pixels[..., 1] - self.cy  # rows
        dc = pixels[..., 0] - self.cx  # columns
        invdet = 1.0 / (self.c - self.d * self.e)
        xp = invdet * (dr - self.d * dc)
        yp = invdet * (-self.e * dr + self.c * dc)
        rho = torch.sqrt(xp * xp + yp * yp)
        zp = polyval(self.ss, rho)
        rays = torch.stack([yp, xp, -zp], dim=-1)
        return rays / rays.norm(dim=-1, keepdim=True).clamp_min(1e-12)

    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Points ``(..., 3)`` -> ``pixels (..., 2)`` and ``valid (...)``."""
        check_last_dim(points, 3, "points")
        if not self.invpol:
            raise ValueError("ScaramuzzaCamera.project needs invpol; call fit_inverse() first")
        xo, yo, zo = points[..., 1], points[..., 0], -points[..., 2]
        norm = torch.sqrt(xo * xo + yo * yo)
        safe = norm.clamp_min(1e-12)
        theta = torch.atan2(zo, norm)
        rho = polyval(self.invpol, theta)
        x = xo / safe * rho
        y = yo / safe * rho
        row = x * self.c + y * self.d + self.cy
        col = x * self.e + y + self.cx
        pixels = torch.stack([col, row], dim=-1)
        valid = (points.norm(dim=-1) > 1e-12) & self.annulus.contains(pixels)
        return pixels, valid

    def valid_pixels(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.annulus.contains(pixels)

    def fit_inverse(self, degree: int = 12, rho_max: float | None = None) -> ScaramuzzaCamera:
        """Return a copy whose ``invpol`` is fitted to invert ``ss`` over ``[0, rho_max]`` pixels.

        Args:
            degree: degree of the inverse polynomial (OCamCalib uses up to ~12).
            rho_max: largest radius ``rho`` (un-skewed pixels) to cover; defaults to that of
                the annulus rim or of the farthest image corner, whichever is nearer, times the
                largest stretch of the inverse affine matrix. (The image diagonal used before
                overshot the image and degraded the fit to ~9e-3 rad on the real file.)
        """
        if rho_max is None:
            corner = max(
                math.hypot(u - self.cx, v - self.cy)
                for u in (-0.5, self.width - 0.5)
                for v in (-0.5, self.height - 0.5)
            )
            stretch = float(np.linalg.norm(np.linalg.inv([[self.c, self.d], [self.e, 1.0]]), ord=2))
            rho_max = min(self.r_max, corner) * stretch
        rho = np.linspace(0.0, rho_max, 2000)
        z = np.polynomial.polynomial.polyval(rho, np.asarray(self.ss, dtype=np.float64))
        theta = np.arctan2(z, rho)
        coeffs = np.polynomial.polynomial.polyfit(theta, rho, degree)
        return replace(self, invpol=tuple(float(x) for x in coeffs))

    def to_dict(self) -> dict[str, Any]:
        return dataclass_to_dict(self, "scaramuzza")


def _numbers(line: str) -> list[float]:
    return [float(x) for x in re.split(r"\s+", line.strip()) if x]


def load_ocamcalib(path: str | Path) -> ScaramuzzaCamera:
    """Read OCamCalib's ``calib_results.txt``.

    The file has five blocks of numbers, each after a ``#`` comment: ``ss`` (count first),
    ``invpol`` (count first), centre ``row col`` (0-based), affine ``c d e``, image
    ``height width``.

    Raises:
        ValueError: naming the file and the block that is missing or malformed.
    """
    path = Path(path)
    lines = [ln for ln in path.read_text().splitlines() if ln.strip() and not ln.lstrip().startswith("#")]
    names = ["ss", "invpol", "centre", "affine", "image size"]
    if len(lines) < 5:
        raise ValueError(f"{path}: expected 5 blocks ({', '.join(names)}), found {len(lines)}")
    try:
        blocks = [_numbers(ln) for ln in lines[:5]]
    except ValueError as e:
        raise ValueError(f"{path}: non-numeric value ({e})") from e
    for name, block, expected in zip(names, blocks, [None, None, 2, 3, 2], strict=True):
        if expected is None:
            if not block or int(block[0]) != len(block) - 1:
                raise ValueError(f"{path}: block {name!r} must start with its coefficient count")
        elif len(block) != expected:
            raise ValueError(f"{path}: block {name!r} needs {expected} numbers, got {len(block)}")
    ss = tuple(blocks[0][1:])
    invpol = tuple(blocks[1][1:])
    row, col = blocks[2]
    c, d, e = blocks[3]
    height, width = (int(x) for x in blocks[4])
    return ScaramuzzaCamera(
        ss=ss, invpol=invpol, cx=col, cy=row, width=width, height=height, c=c, d=d, e=e
    )
