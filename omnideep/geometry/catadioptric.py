"""The unified central catadioptric camera model (Geyer & Daniilidis; Mei & Rives 2007).

A camera-frame point ``X`` is put on the unit sphere, ``Xs = X / |X|``, then projected from
the point ``(0, 0, -xi)`` onto the normalised plane::

    m = (xs / (zs + xi), ys / (zs + xi))                       # sphere -> plane
    m_d = m * (1 + k1 r^2 + k2 r^4),  r^2 = |m|^2               # optional radial distortion
    u = fx * m_d,x + cx,   v = fy * m_d,y + cy                  # pixels

``xi = 1`` is a paraboloid mirror with an orthographic camera, ``0 < xi < 1`` a hyperbolic
mirror with a perspective camera, ``xi = 0`` a pinhole. ``fx`` is the generalised focal
length ``gamma`` of the literature.

The thesis's one-parameter bird's-eye model (eqs. 5.3.3-5.3.6) is this model with
``xi = 1``, ``fx = fy = h`` and no distortion: a ray at angle ``theta`` from the optical axis
lands at radius ``rho * sin(theta) = h * sin(theta) / (1 + cos(theta)) = h * tan(theta / 2)``,
so ``h`` is the radius of the 90-degree incidence circle. :func:`paraboloid_camera` builds it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from omnideep.geometry.camera import ImageAnnulus, check_last_dim, dataclass_to_dict

__all__ = [
    "UnifiedCamera",
    "paraboloid_camera",
    "unified_project",
    "unified_unproject",
]

_EPS = 1e-9


def _distort(mx: torch.Tensor, my: torch.Tensor, k1: Any, k2: Any) -> tuple[torch.Tensor, torch.Tensor]:
    r2 = mx * mx + my * my
    f = 1.0 + k1 * r2 + k2 * r2 * r2
    return mx * f, my * f


def unified_project(
    points: torch.Tensor,
    xi: Any,
    fx: Any,
    fy: Any,
    cx: Any,
    cy: Any,
    k1: Any = 0.0,
    k2: Any = 0.0,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Project camera-frame points with the unified model.

    The parameters may be Python floats or (broadcastable) tensors, so that calibration can
    differentiate through them.

    Args:
        points: ``(..., 3)`` points in the camera frame (any length unit).
        xi: mirror parameter (0 pinhole, (0, 1) hyperbolic, 1 paraboloid).
        fx, fy: generalised focal lengths in pixels.
        cx, cy: principal point in pixels.
        k1, k2: radial distortion of the normalised plane.

    Returns:
        ``pixels (..., 2)`` as ``(u, v)`` and ``valid (...)``: the point projects through the
        sphere (``zs > -xi``, and ``zs > -1/xi`` where ``xi > 1``) and is not at the origin.
    """
    check_last_dim(points, 3, "points")
    norm = points.norm(dim=-1).clamp_min(_EPS)
    xs, ys, zs = (points / norm.unsqueeze(-1)).unbind(-1)
    denom = zs + xi
    valid = (denom > 1e-6) & (norm > _EPS)
    if not isinstance(xi, torch.Tensor) and xi > 1.0:
        valid = valid & (zs > -1.0 / xi)
    safe = torch.where(valid, denom, torch.ones_like(denom))
    mx, my = xs / safe, ys / safe
    mx, my = _distort(mx, my, k1, k2)
    u = fx * mx + cx
    v = fy * my + cy
    return torch.stack([u, v], dim=-1), valid


def unified_unproject(
    pixels: torch.Tensor,
    xi: Any,
    fx: Any,
    fy: Any,
    cx: Any,
    cy: Any,
    k1: Any = 0.0,
    k2: Any = 0.0,
    *,
    undistort_iters: int = 20,
) -> torch.Tensor:
    """Lift pixels to unit rays with the unified model (inverse of :func:`unified_project`).

    Radial distortion is inverted by fixed-point iteration (``undistort_iters`` steps; exact
    to float precision for the mild distortion of real mirrors).

    Args:
        pixels: ``(..., 2)`` pixel coordinates ``(u, v)``.

    Returns:
        ``(..., 3)`` unit rays in the camera frame.
    """
    check_last_dim(pixels, 2, "pixels")
    mdx = (pixels[..., 0] - cx) / fx
    mdy = (pixels[..., 1] - cy) / fy
    mx, my = mdx, mdy
    distorted = not (
        (not isinstance(k1, torch.Tensor) and k1 == 0.0) and (not isinstance(k2, torch.Tensor) and k2 == 0.0)
    )
    if distorted:
        for _ in range(undistort_iters):
            r2 = mx * mx + my * my
            f = 1.0 + k1 * r2 + k2 * r2 * r2
            mx, my = mdx / f, mdy / f
    r2 = mx * mx + my * my
    # Largest root of the sphere-line intersection; the radicand is clamped for xi > 1,
    # where pixels beyond the image of the sphere's rim have no ray.
    radicand = (1.0 + (1.0 - xi * xi) * r2).clamp_min(0.0)
    factor = (xi + torch.sqrt(radicand)) / (1.0 + r2)
    rays = torch.stack([factor * mx, factor * my, factor - xi], dim=-1)
    return rays / rays.norm(dim=-1, keepdim=True).clamp_min(_EPS)


@dataclass(frozen=True)
class UnifiedCamera:
    """A unified-model catadioptric camera with its image annulus.

    Attributes:
        xi: mirror parameter.
        fx, fy: generalised focal lengths, pixels.
        cx, cy: principal point (mirror centre), pixels.
        width, height: image size, pixels.
        r_min, r_max: radii of the blind spot and of the mirror rim around ``(cx, cy)``, pixels.
        k1, k2: radial distortion.
    """

    xi: float
    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int
    r_min: float = 0.0
    r_max: float = float("inf")
    k1: float = 0.0
    k2: float = 0.0

    def __post_init__(self) -> None:
        if self.fx <= 0 or self.fy <= 0:
            raise ValueError(f"UnifiedCamera: fx and fy must be > 0, got fx={self.fx}, fy={self.fy}")
        if self.xi < 0:
            raise ValueError(f"UnifiedCamera: xi must be >= 0, got {self.xi}")
        if self.width <= 0 or self.height <= 0:
            raise ValueError(f"UnifiedCamera: image size must be positive, got {self.width}x{self.height}")
        if not 0 <= self.r_min < self.r_max:
            raise ValueError(f"UnifiedCamera: need 0 <= r_min < r_max, got {self.r_min}, {self.r_max}")

    @property
    def annulus(self) -> ImageAnnulus:
        return ImageAnnulus(self.width, self.height, self.cx, self.cy, self.r_min, self.r_max)

    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Points ``(..., 3)`` -> ``pixels (..., 2)``, ``valid (...)`` (also inside the annulus)."""
        pixels, valid = unified_project(
            points, self.xi, self.fx, self.fy, self.cx, self.cy, self.k1, self.k2
        )
        return pixels, valid & self.annulus.contains(pixels)

    def unproject(self, pixels: torch.Tensor) -> torch.Tensor:
        """Pixels ``(..., 2)`` -> unit rays ``(..., 3)``."""
        return unified_unproject(pixels, self.xi, self.fx, self.fy, self.cx, self.cy, self.k1, self.k2)

    def valid_pixels(self, pixels: torch.Tensor) -> torch.Tensor:
        """Whether pixels ``(..., 2)`` lie in the useful annulus. Returns ``(...)``."""
        return self.annulus.contains(pixels)

    def angle_from_axis(self, radius_px: float) -> float:
        """Angle in radians between the optical axis and the ray at ``radius_px`` from the centre
        (along the u axis)."""
        ray = self.unproject(torch.tensor([[self.cx + radius_px, self.cy]], dtype=torch.float64))
        return float(torch.acos(ray[0, 2].clamp(-1, 1)))

    def radius_at_angle(self, theta: float) -> float:
        """Image radius in pixels (along u) of a ray at ``theta`` radians from the optical axis."""
        import math

        p = torch.tensor([[math.sin(theta), 0.0, math.cos(theta)]], dtype=torch.float64)
        pix, _ = unified_project(p, self.xi, self.fx, self.fy, self.cx, self.cy, self.k1, self.k2)
        return float(pix[0, 0] - self.cx)

    def to_dict(self) -> dict[str, Any]:
        return dataclass_to_dict(self, "unified")


def paraboloid_camera(
    h: float,
    cx: float,
    cy: float,
    width: int,
    height: int,
    *,
    r_min: float = 0.0,
    r_max: float = float("inf"),
) -> UnifiedCamera:
    """The thesis's one-parameter orthographic paraboloid (eqs. 5.3.3-5.3.6).

    Args:
        h: radius in pixels of the circle where rays at 90 degrees to the axis land.
        cx, cy: image centre in pixels.
        width, height: image size.
        r_min, r_max: valid annulus radii in pixels.
    """
    return UnifiedCamera(
        xi=1.0, fx=h, fy=h, cx=cx, cy=cy, width=width, height=height, r_min=r_min, r_max=r_max
    )
