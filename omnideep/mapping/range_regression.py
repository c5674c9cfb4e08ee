"""The thesis's image-to-metric regression (8.3.2): free-space border radius -> range, fitted on the laser.

The thesis maps the floor segmentation to metres with "a trained robust regression model
[RL87]": for each laser beam it samples, in the beam's direction, the free-space border's
radius in image pixels, and fits pixels -> metres on 50 images x 180 beams. We keep it as an
alternative to the calibrated camera model (:mod:`omnideep.geometry.birdseye`), in named steps:

1. :func:`beam_directions`: the image centre (the nadir's pixel) and, per azimuth, the unit
   image direction of the floor's radial line (from the calibration: only its direction is
   used, the radial scale is what the regression replaces);
2. :func:`border_radii`: marching out from the robot's footprint along each direction, the
   first pixel whose floor probability is below ``threshold``, in pixels from the centre;
3. :func:`laser_targets`: each laser return as a robot-centred azimuth and floor distance
   (the scanner sits ``mount_x`` ahead of the camera's axis); no-returns are dropped;
4. :func:`fit_range_regression`: a cubic ``range = f(radius)`` fitted by RANSAC (sklearn's
   ``RANSACRegressor``; the thesis cites Rousseeuw & Leroy's robust regression, whose least
   median of squares RANSAC approximates): beams where the floor border is not what the laser
   hits (a table top over the floor, a chair's legs) are the outliers;
5. :func:`calibrated_ranges`: the same radii through the calibrated model (ray of the pixel
   intersected with the floor), for the comparison;
6. :func:`regression_birdseye_grid`: the bird's-eye sampling grid with the regression's
   radial scale (``RangeRegression.radius_of``), a drop-in for
   :func:`omnideep.geometry.birdseye.birdseye_grid`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch

from omnideep.geometry.frames import omni_camera_to_robot
from omnideep.io import atomic_write_text
from omnideep.labels.projection import project_to_omni

__all__ = [
    "RangeRegression",
    "floor_pixels",
    "beam_directions",
    "border_radii",
    "laser_targets",
    "fit_range_regression",
    "calibrated_ranges",
    "regression_birdseye_grid",
]


@dataclass(frozen=True)
class RangeRegression:
    """``range (m) = polyval(coef, radius (px))`` over the fitted radii ``[r_min, r_max]``.

    Attributes:
        coef: polynomial coefficients, highest power first.
        r_min, r_max: the radii it was fitted on, pixels; outside them it is extrapolated
            linearly from the ends (``range_of``) and clipped (``radius_of``).
        inliers: training pairs RANSAC kept; samples: all training pairs.
    """

    coef: tuple[float, ...]
    r_min: float
    r_max: float
    inliers: int = 0
    samples: int = 0

    def range_of(self, radius: np.ndarray) -> np.ndarray:
        """Floor distance (metres) of border radii (pixels)."""
        r = np.asarray(radius, dtype=np.float64)
        inside = np.clip(r, self.r_min, self.r_max)
        slope = np.polyval(np.polyder(self.coef), inside)
        return np.polyval(self.coef, inside) + slope * (r - inside)

    def radius_of(self, distance: np.ndarray) -> np.ndarray:
        """Image radius (pixels) of floor distances (metres): the inverse of :meth:`range_of`,
        tabulated over the fitted radii (NaN where the fit is not increasing there)."""
        r = np.linspace(self.r_min, self.r_max, 2048)
        d = self.range_of(r)
        if np.any(np.diff(d) <= 0):
            keep = np.concatenate([[True], np.diff(d) > 0])
            keep &= np.maximum.accumulate(d) == d
            r, d = r[keep], d[keep]
        q = np.asarray(distance, dtype=np.float64)
        out = np.interp(q, d, r)
        return np.where((q < d[0]) | (q > d[-1]), np.nan, out)

    def save(self, path: str | Path) -> None:
        atomic_write_text(Path(path), json.dumps(asdict(self), indent=2) + "\n")

    @classmethod
    def load(cls, path: str | Path) -> RangeRegression:
        path = Path(path)
        try:
            data = json.loads(path.read_text())
            return cls(
                coef=tuple(float(c) for c in data["coef"]), r_min=float(data["r_min"]),
                r_max=float(data["r_max"]), inliers=int(data.get("inliers", 0)),
                samples=int(data.get("samples", 0)),
            )
        except (OSError, ValueError, KeyError, TypeError) as e:
            raise ValueError(f"{path}: not a range regression JSON ({e})") from None


def floor_pixels(camera, camera_height: float, xy: np.ndarray) -> np.ndarray:
    """Omni pixels ``(N, 2)`` of robot-frame floor points ``xy (N, 2)`` (metres), calibrated model."""
    xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    pixels, _ = project_to_omni(np.concatenate([xy, np.zeros((len(xy), 1))], axis=1), camera, camera_height)
    return pixels


def beam_directions(
    camera, camera_height: float, azimuths: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Step 1: the image centre ``(2,)`` (pixel of the floor under the viewpoint) and the unit
    image directions ``(B, 2)`` of the floor's radial lines at robot ``azimuths`` (radians)."""
    az = np.asarray(azimuths, dtype=np.float64).ravel()
    centre = floor_pixels(camera, camera_height, np.zeros((1, 2)))[0]
    ahead = floor_pixels(camera, camera_height, np.stack([np.cos(az), np.sin(az)], axis=1))
    d = ahead - centre
    return centre, d / np.linalg.norm(d, axis=1, keepdims=True)


def border_radii(
    p_floor: np.ndarray,
    centre: np.ndarray,
    directions: np.ndarray,
    r_min: float,
    r_max: float,
    threshold: float = 0.5,
    step: float = 0.5,
) -> np.ndarray:
    """Step 2: ``(B,)`` radius (pixels) of the first non-floor pixel beyond ``r_min`` along each
    direction (NaN if the floor reaches ``r_max``).

    Args:
        p_floor: ``(H, W)`` floor probability of the omni image.
        centre: ``(2,)`` image centre ``(u, v)``.
        directions: ``(B, 2)`` unit image directions.
        r_min, r_max: radii to search between, pixels (``r_min`` past the robot's own body).
        threshold: floor probability below which a pixel is not floor.
        step: marching step, pixels.
    """
    p_floor = np.asarray(p_floor, dtype=np.float32)
    if p_floor.ndim != 2:
        raise ValueError(f"p_floor must be (H, W), got shape {p_floor.shape}")
    directions = np.asarray(directions, dtype=np.float64)
    if directions.ndim != 2 or directions.shape[1] != 2:
        raise ValueError(f"directions must be (B, 2), got shape {directions.shape}")
    r = np.arange(r_min, r_max, step)
    u = np.rint(centre[0] + directions[:, :1] * r).astype(np.int64)
    v = np.rint(centre[1] + directions[:, 1:] * r).astype(np.int64)
    h, w = p_floor.shape
    inside = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    value = np.where(inside, p_floor[np.clip(v, 0, h - 1), np.clip(u, 0, w - 1)], 0.0)
    hit = value < threshold
    first = np.argmax(hit, axis=1)
    return np.where(hit.any(axis=1), r[first], np.nan)


def laser_targets(
    ranges: np.ndarray, azimuths: np.ndarray, *, mount_x: float, max_range: float
) -> tuple[np.ndarray, np.ndarray]:
    """Step 3: robot-centred azimuth (radians) and floor distance (metres) of every laser return."""
    ranges = np.asarray(ranges, dtype=np.float64)
    azimuths = np.asarray(azimuths, dtype=np.float64)
    if ranges.shape != azimuths.shape or ranges.ndim != 1:
        raise ValueError(f"ranges and azimuths must both be (B,), got {ranges.shape} and {azimuths.shape}")
    hit = ranges < max_range - 1e-6
    x = mount_x + ranges[hit] * np.cos(azimuths[hit])
    y = ranges[hit] * np.sin(azimuths[hit])
    return np.arctan2(y, x), np.hypot(x, y)


def fit_range_regression(
    radii: np.ndarray, ranges: np.ndarray, *, degree: int = 3, residual_threshold: float = 0.1, seed: int = 0
) -> RangeRegression:
    """Step 4: the robust fit ``range = f(radius)`` (RANSAC over a polynomial of ``degree``).

    Args:
        radii: ``(N,)`` border radii, pixels (NaN pairs are dropped).
        ranges: ``(N,)`` laser floor distances, metres.
        degree: polynomial degree.
        residual_threshold: a pair is an inlier within this many metres of the fit.
        seed: RANSAC's random state.
    """
    from sklearn.linear_model import LinearRegression, RANSACRegressor

    radii = np.asarray(radii, dtype=np.float64).ravel()
    ranges = np.asarray(ranges, dtype=np.float64).ravel()
    if radii.shape != ranges.shape:
        raise ValueError(f"radii {radii.shape} and ranges {ranges.shape} must pair up")
    ok = np.isfinite(radii) & np.isfinite(ranges)
    if ok.sum() < 4 * (degree + 1):
        raise ValueError(f"{int(ok.sum())} valid pairs are too few for a degree-{degree} fit")
    r, d = radii[ok], ranges[ok]
    scale = float(r.max())
    features = np.stack([(r / scale) ** k for k in range(1, degree + 1)], axis=1)
    ransac = RANSACRegressor(
        LinearRegression(), min_samples=2 * (degree + 1), residual_threshold=residual_threshold,
        max_trials=500, random_state=seed,
    ).fit(features, d)
    lin = ransac.estimator_
    # back to a plain polynomial in pixels, highest power first
    coef = [float(lin.coef_[k - 1]) / scale**k for k in range(degree, 0, -1)] + [float(lin.intercept_)]
    inl = ransac.inlier_mask_
    return RangeRegression(
        coef=tuple(coef), r_min=float(r[inl].min()), r_max=float(r[inl].max()),
        inliers=int(inl.sum()), samples=int(len(r)),
    )


def calibrated_ranges(
    camera, camera_height: float, centre: np.ndarray, directions: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """Step 5: floor distance (metres) of border radii through the calibrated model (the
    pixel's ray intersected with the floor; NaN for rays that miss it)."""
    radii = np.asarray(radii, dtype=np.float64)
    pixels = np.asarray(centre)[None, :] + directions * radii[:, None]
    rays = camera.unproject(torch.as_tensor(pixels, dtype=torch.float64))
    rays = omni_camera_to_robot(rays, 0.0).numpy()  # robot-frame directions
    down = -rays[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(down > 1e-9, camera_height / down, np.nan)
    return t * np.hypot(rays[:, 0], rays[:, 1])


def regression_birdseye_grid(
    regression: RangeRegression,
    camera,
    *,
    camera_height: float,
    size: tuple[int, int],
    resolution: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Step 6: ``map_uv (rows, cols, 2)`` and ``valid (rows, cols)`` of the bird's-eye view with
    the regression's radial scale and the calibration's directions (cells beyond the fitted
    radii are invalid)."""
    from omnideep.geometry.birdseye import birdseye_points

    pts = birdseye_points(size=size, resolution=resolution).numpy()
    az = np.arctan2(pts[..., 1], pts[..., 0]).ravel()
    dist = np.hypot(pts[..., 0], pts[..., 1]).ravel()
    centre, directions = beam_directions(camera, camera_height, az)
    radius = regression.radius_of(dist)
    uv = centre[None, :] + directions * np.nan_to_num(radius)[:, None]
    valid = np.isfinite(radius) & (uv[:, 0] >= 0) & (uv[:, 0] <= camera.width - 1)
    valid &= (uv[:, 1] >= 0) & (uv[:, 1] <= camera.height - 1)
    return uv.reshape(*size, 2), valid.reshape(size)
