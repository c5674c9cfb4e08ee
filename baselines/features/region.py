"""Per-superpixel features of an omni image (thesis 4.4): location, colour, local intensity,
shape and texture, in named groups (for the out-of-bag group importance of Fig. 4.11).

:func:`superpixel_features` computes all groups for every superpixel of a label image from
:func:`~omnideep.baselines.features.superpixels.felzenszwalb_superpixels`. Lengths are
normalised by the image size (``sqrt(H W)``) and areas by ``H W`` so features do not depend
on the image resolution; radial distances by the image half-size as in 4.4.1.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from omnideep.baselines.features.colour import hs_backprojection, hs_model, to_space
from omnideep.baselines.features.stats import (
    region_histogram,
    region_mean,
    region_minmax,
    region_quantiles,
    region_std,
)
from omnideep.baselines.features.texture import MR8_NAMES, local_entropy, mr8_responses

__all__ = ["OmniGeometry", "FEATURE_GROUPS", "superpixel_features", "shape_features", "feature_names"]

#: The feature groups, in column order.
FEATURE_GROUPS = ("location", "colour", "intensity", "shape", "texture")
_QS = (0.25, 0.75)
_CENTRE_BAND = 0.12  # share of the annulus width next to the blind spot sampled for the floor colour model


@dataclass(frozen=True)
class OmniGeometry:
    """Where the annulus, the horizon and the floor near the robot lie in the omni image.

    Attributes:
        cx, cy: mirror centre, pixels.
        r_min, r_max: the useful annulus, pixels.
        r_horizon: radius of the horizon (elevation 0), pixels; the colour model "above the
            horizon" samples ``r > r_horizon``.
    """

    cx: float
    cy: float
    r_min: float
    r_max: float
    r_horizon: float

    @classmethod
    def from_camera(cls, camera: dict[str, Any]) -> OmniGeometry:
        """From a camera dict (``omnideep.geometry.camera.camera_from_dict``): the horizon is
        where a horizontal robot ray projects."""
        import torch

        from omnideep.geometry.camera import camera_from_dict
        from omnideep.geometry.frames import robot_to_omni_camera

        cam = camera_from_dict(camera)
        ray = robot_to_omni_camera(torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64), camera_height=0.0)
        uv, _ = cam.project(ray)
        cx, cy = float(camera["cx"]), float(camera["cy"])
        r_h = math.hypot(float(uv[0, 0]) - cx, float(uv[0, 1]) - cy)
        r_min = float(camera.get("r_min", 0.0))
        r_max = float(camera.get("r_max", min(camera["width"], camera["height"]) / 2))
        return cls(cx, cy, r_min, r_max, min(r_h, r_max))

    def radius(self, shape: tuple[int, int]) -> np.ndarray:
        """``(H, W)`` distance of each pixel centre from the mirror centre, pixels."""
        v, u = np.mgrid[0 : shape[0], 0 : shape[1]]
        return np.hypot(u - self.cx, v - self.cy)


def _shape_names() -> list[str]:
    names = [
        "area", "perimeter", "circularity", "compactness", "area_perimeter", "rectangularity",
        "solidity", "irregularity", "major_axis", "minor_axis", "aspect", "orientation",
        "eccentricity", "major_perimeter", "hull_vertices", "mean_boundary_distance",
        "complexity", "euler",
    ]
    names += [f"hu{k + 1}" for k in range(7)]
    names += ["nu20", "nu11", "nu02", "nu30", "nu21", "nu12", "nu03"]
    names += ["d_mean", "d_std", "d_min", "d_max", "d_max_min", "d_max_mean", "d_min_mean", "d_skew", "d_kurtosis"]
    return names


_SHAPE_NAMES = _shape_names()


def shape_features(mask: np.ndarray, *, scale: float = 1.0) -> np.ndarray:
    """Shape descriptors of one binary region (4.4.4): moments, Hu invariants, regional and
    boundary descriptors (names in :func:`feature_names` ``shape`` group).

    Args:
        mask: ``(h, w)`` bool, the region (a crop with at least one pixel set).
        scale: image size ``sqrt(H W)``: lengths are divided by it, areas by its square.

    Returns:
        ``(len(_SHAPE_NAMES),)`` float64.
    """
    import cv2

    m8 = np.pad(np.asarray(mask, np.uint8), 1)
    area = float(m8.sum())
    if area == 0:
        raise ValueError("shape_features of an empty region")
    mom = cv2.moments(m8, binaryImage=True)
    hu = cv2.HuMoments(mom).ravel()
    hu = -np.sign(hu) * np.log10(np.abs(hu) + 1e-30)
    hu = np.where(np.isfinite(hu), np.clip(hu, -30, 30), 0.0)
    mu20, mu02, mu11 = mom["mu20"], mom["mu02"], mom["mu11"]
    root = math.sqrt((mu20 - mu02) ** 2 + 4 * mu11**2)
    a = math.sqrt(max(2 * (mu20 + mu02 + root) / area, 0.0))
    b = math.sqrt(max(2 * (mu20 + mu02 - root) / area, 0.0))
    phi = 0.5 * math.atan2(2 * mu11, mu20 - mu02)
    contours, hierarchy = cv2.findContours(m8, cv2.RETR_CCOMP, cv2.CHAIN_APPROX_NONE)
    outer = [c for c, h in zip(contours, hierarchy[0], strict=True) if h[3] < 0]
    holes = len(contours) - len(outer)
    perimeter = max(sum(cv2.arcLength(c, True) for c in outer), 1.0)
    boundary = np.concatenate([c.reshape(-1, 2) for c in outer]).astype(np.float64)
    hull = cv2.convexHull(boundary.astype(np.float32))
    hull_area = max(cv2.contourArea(hull), area)
    xs, ys = np.nonzero(m8.T)  # x = column, y = row
    bbox = (xs.max() - xs.min() + 1) * (ys.max() - ys.min() + 1)
    xc, yc = mom["m10"] / mom["m00"], mom["m01"] / mom["m00"]
    d = np.hypot(boundary[:, 0] - xc, boundary[:, 1] - yc)
    d_mean, d_std = float(d.mean()), float(d.std())
    d_min, d_max = float(d.min()), float(d.max())
    z = (d - d_mean) / (d_std + 1e-9)
    dist = cv2.distanceTransform(m8, cv2.DIST_L2, 3)
    db = float(dist[m8 > 0].mean())
    s, s2 = float(scale), float(scale) ** 2
    regional = [
        area / s2,
        perimeter / s,
        4 * math.pi * area / perimeter**2,
        perimeter**2 / area,
        area / perimeter / s,
        area / bbox,
        area / hull_area,
        math.pi * d_max**2 / area,
        a / s,
        b / s,
        a / max(b, 1e-6),
        phi,
        math.sqrt(max(1 - (b / max(a, 1e-9)) ** 2, 0.0)),
        a / perimeter,
        float(len(hull)),
        db / s,
        area / max(db, 1e-6) ** 2,
        float(len(outer) - holes),
    ]
    nu = [mom[k] for k in ("nu20", "nu11", "nu02", "nu30", "nu21", "nu12", "nu03")]
    bound = [
        d_mean / s, d_std / s, d_min / s, d_max / s,
        d_max / max(d_min, 0.5), d_max / max(d_mean, 1e-6), d_min / max(d_mean, 1e-6),
        float((z**3).mean()), float((z**4).mean()),
    ]
    return np.array(regional + list(hu) + nu + bound, np.float64)


def feature_names() -> dict[str, list[str]]:
    """Column names per group of :func:`superpixel_features`."""
    chans = ["r", "g", "b", "h", "s", "v"]
    colour = [f"{c}_bin{k}" for c in chans for k in range(3)]
    colour += [f"{c}_{s}" for c in chans for s in ("mean", "std", "q25", "q75")]
    colour += [f"bp_{m}_{s}" for m in ("horizon", "centre") for s in ("mean", "q25", "q75")]
    return {
        "location": ["r_mean", "r_max", "r_min", "r_q25", "r_q75", "r_std"],
        "colour": colour,
        "intensity": ["entropy9", "i_mean", "i_var", "i_range"],
        "shape": list(_SHAPE_NAMES),
        "texture": [f"mr8_max_{n}" for n in MR8_NAMES] + [f"mr8_abs_{n}" for n in MR8_NAMES],
    }


def superpixel_features(
    rgb: np.ndarray,
    labels: np.ndarray,
    num: int,
    geometry: OmniGeometry,
    *,
    groups: tuple[str, ...] = FEATURE_GROUPS,
    bank: list[np.ndarray] | None = None,
) -> np.ndarray:
    """Features of every superpixel of one omni image.

    Args:
        rgb: ``(H, W, 3)`` uint8 image.
        labels: ``(H, W)`` int superpixel ids ``0 .. num-1``, -1 outside the annulus.
        num: number of superpixels.
        geometry: the annulus and horizon (:class:`OmniGeometry`).
        groups: which of :data:`FEATURE_GROUPS` to compute, in that order.
        bank: MR8 filters (default :func:`~omnideep.baselines.features.texture.mr8_bank`).

    Returns:
        ``(num, F)`` float32, the groups' columns (:func:`feature_names`) side by side.
    """
    import cv2

    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.dtype} {rgb.shape}")
    if labels.shape != rgb.shape[:2]:
        raise ValueError(f"labels must be {rgb.shape[:2]}, got {labels.shape}")
    unknown = [g for g in groups if g not in FEATURE_GROUPS]
    if unknown:
        raise ValueError(f"unknown feature groups {unknown} (known: {list(FEATURE_GROUPS)})")
    h, w = labels.shape
    inside = labels >= 0
    lab = labels[inside].astype(np.int64)
    gray = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    cols: list[np.ndarray] = []
    radius = geometry.radius((h, w))
    for group in groups:
        if group == "location":
            r = radius[inside] / (0.5 * min(h, w))
            lo, hi = region_minmax(r, lab, num)
            q = region_quantiles(r, lab, num, _QS)[:, 0]
            cols.append(np.column_stack([region_mean(r, lab, num), hi, lo, q, region_std(r, lab, num)]))
        elif group == "colour":
            hsv = to_space(rgb, "hsv")
            chans = np.concatenate([rgb[inside] / 255.0, hsv[inside] / np.array([180.0, 255.0, 255.0])], axis=1)
            hist = [region_histogram(np.minimum((chans[:, c] * 3).astype(np.int64), 2), lab, num, 3) for c in range(6)]
            mean, std = region_mean(chans, lab, num), region_std(chans, lab, num)
            q = region_quantiles(chans, lab, num, _QS)
            stats = np.stack([mean, std, q[..., 0], q[..., 1]], axis=2).reshape(num, -1)
            band = geometry.r_min + _CENTRE_BAND * (geometry.r_max - geometry.r_min)
            valid = np.zeros((h, w), bool)
            valid[inside] = True
            bps = []
            for region in (valid & (radius > geometry.r_horizon), valid & (radius <= band)):
                bp = hs_backprojection(hsv, hs_model(hsv, region)) if region.any() else np.zeros((h, w), np.float32)
                v = bp[inside].astype(np.float64)
                qq = region_quantiles(v, lab, num, _QS)[:, 0]
                bps.append(np.column_stack([region_mean(v, lab, num), qq]))
            cols.append(np.column_stack(hist + [stats] + bps))
        elif group == "intensity":
            ent = local_entropy(gray, 9)[inside].astype(np.float64)
            g = gray[inside] / 255.0
            lo, hi = region_minmax(g, lab, num)
            std = region_std(g, lab, num)
            cols.append(np.column_stack([region_mean(ent, lab, num), region_mean(g, lab, num), std**2, hi - lo]))
        elif group == "shape":
            from scipy.ndimage import find_objects

            full = np.where(inside, labels, -1) + 1  # find_objects wants 1..N
            out = np.zeros((num, len(_SHAPE_NAMES)))
            scale = math.sqrt(h * w)
            for k, sl in enumerate(find_objects(full, max_label=num)):
                if sl is not None:
                    out[k] = shape_features(full[sl] == k + 1, scale=scale)
            cols.append(out)
        elif group == "texture":
            resp = np.abs(mr8_responses(gray / 255.0, bank))
            r = resp[:, inside].T.astype(np.float64)
            cols.append(np.column_stack([region_histogram(r.argmax(axis=1), lab, num, len(resp)), region_mean(r, lab, num)]))
    return np.concatenate(cols, axis=1).astype(np.float32)
