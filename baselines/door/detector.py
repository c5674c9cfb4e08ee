"""Door detection on the polar panorama (thesis 7.5).

Steps per frame: (1) the omni image unwarped into a polar panorama
(:mod:`omnideep.baselines.door.windows`); (2) a three-level spatial-pyramid HOG of the
fixed-width window centred on every panorama column; (3) a random forest's door probability
per window, i.e. per azimuth column; (4) a meta-classifier (a second forest) for open vs
closed on the door surface: intensity mean, variance and entropy, solidity of the dark
region, MR8 mean absolute responses and floor continuity (how far floor-coloured pixels
reach up the column, inside the window and against its flanks).

Door targets per column come from :func:`omnideep.labels.doors.door_azimuth_targets` (the
same as :class:`omnideep.evaluation.Scorer` scores against), doors hidden behind closer
surfaces excluded.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from omnideep.baselines.door.windows import (
    PanoramaConfig,
    omni_to_panorama,
    window_hog_pyramids,
    window_slices,
)
from omnideep.baselines.features.colour import hs_backprojection, hs_model, to_space
from omnideep.baselines.features.texture import mr8_bank, mr8_responses
from omnideep.baselines.interface import Baseline

from omnideep.classes import IGNORE
from omnideep.frame import Frame

__all__ = ["DoorDetector", "meta_features", "floor_run"]

_FLOOR_BP = 0.3  # backprojection above which a panorama cell looks like the floor near the robot
_CENTRE_BAND_PX = 12.0  # pixels next to the blind spot that sample the floor colour model
_ENTROPY_BINS = 32


def floor_run(backprojection: np.ndarray, threshold: float = _FLOOR_BP) -> np.ndarray:
    """``(W_p,)`` share of rows, from the panorama's bottom up, that look like floor without a
    break, per column."""
    floor = backprojection > threshold
    blocked = ~floor[::-1]  # bottom row first
    first_block = np.where(blocked.any(axis=0), blocked.argmax(axis=0), floor.shape[0])
    return first_block / floor.shape[0]


def _solidity(mask: np.ndarray) -> float:
    import cv2

    n, lab, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    if n <= 1:
        return 0.0
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    pts = np.column_stack(np.nonzero(lab == k)[::-1]).astype(np.float32)
    hull = cv2.convexHull(pts)
    return float(stats[k, cv2.CC_STAT_AREA] / max(cv2.contourArea(hull), 1.0))


def meta_features(pano_rgb: np.ndarray, omni_rgb: np.ndarray, omni_valid: np.ndarray, centre: tuple[float, float], r_min: float, *, window: int, bank=None) -> np.ndarray:
    """Open/closed features of every window ``(W_p, 20)``: mean, variance, entropy, solidity,
    14 MR8 mean absolute responses, floor continuity inside and minus the flanks."""
    import cv2

    gray = cv2.cvtColor(pano_rgb, cv2.COLOR_RGB2GRAY).astype(np.float64) / 255.0
    h, w = gray.shape
    cols = window_slices(w, window)
    win = gray[:, cols]  # (H, W_p, window)
    flat = win.transpose(1, 0, 2).reshape(w, -1)
    mean, var = flat.mean(axis=1), flat.var(axis=1)
    hist = np.stack([np.bincount(np.minimum((f * _ENTROPY_BINS).astype(int), _ENTROPY_BINS - 1), minlength=_ENTROPY_BINS) for f in flat]) / flat.shape[1]
    entropy = -(hist * np.log2(np.where(hist > 0, hist, 1))).sum(axis=1)
    solidity = np.array([_solidity(win[:, j] < mean[j]) for j in range(w)])
    pad = window
    wrapped = np.concatenate([gray[:, -pad:], gray, gray[:, :pad]], axis=1)
    resp = np.abs(mr8_responses(wrapped, bank))[:, :, pad:-pad]  # (14, H, W_p)
    col_resp = resp.mean(axis=1)  # (14, W_p)
    mr8 = col_resp[:, cols].mean(axis=2).T
    hsv_omni = to_space(omni_rgb, "hsv")
    v, u = np.mgrid[0 : omni_valid.shape[0], 0 : omni_valid.shape[1]]
    band = omni_valid & (np.hypot(u - centre[0], v - centre[1]) <= r_min + _CENTRE_BAND_PX)
    run = floor_run(hs_backprojection(to_space(pano_rgb, "hsv"), hs_model(hsv_omni, band))) if band.any() else np.zeros(w)
    inside = run[cols].mean(axis=1)
    flanks = 0.5 * (run[(cols - window) % w].mean(axis=1) + run[(cols + window) % w].mean(axis=1))
    return np.column_stack([mean, var, entropy, solidity, mr8, inside, inside - flanks])


class DoorDetector(Baseline):
    """Spatial-pyramid HOG + random forest on panorama windows, with an open/closed meta-classifier.

    Args:
        window: window width, panorama columns (fixed, as in the thesis).
        levels: spatial-pyramid levels.
        n_estimators: trees of each forest.
        negatives_per_positive: non-door windows sampled per door window in training (all
            door windows are used).
        panorama_height, panorama_width: panorama size (``width`` = the output's azimuth bins).
        elevation_min_deg, elevation_max_deg: the panorama's elevation band.
        max_range: doors farther than this (metres) are not training targets.
        n_jobs: forest workers.
        seed: sampling and forest seed.
    """

    task: ClassVar[str] = "door"
    method: ClassVar[str] = "hog_pyramid_rf"

    def __init__(
        self,
        *,
        window: int = 16,
        levels: int = 3,
        n_estimators: int = 100,
        negatives_per_positive: float = 3.0,
        panorama_height: int = 64,
        panorama_width: int = 256,
        elevation_min_deg: float = -40.0,
        elevation_max_deg: float = 25.0,
        max_range: float = 5.0,
        n_jobs: int = 1,
        seed: int = 0,
    ) -> None:
        self.panorama = PanoramaConfig(panorama_height, panorama_width, elevation_min_deg, elevation_max_deg)
        if window % 2 ** (levels - 1) or not (0 < window <= panorama_width):
            raise ValueError(f"window {window} must be a positive multiple of {2 ** (levels - 1)} up to the panorama width {panorama_width}")
        self.window, self.levels, self.n_estimators = int(window), int(levels), int(n_estimators)
        self.negatives_per_positive, self.max_range = float(negatives_per_positive), float(max_range)
        self.n_jobs, self.seed = int(n_jobs), int(seed)
        self.forest = None
        self.meta = None
        self.camera: dict[str, Any] | None = None
        self._warp = None
        self._bank = mr8_bank()

    def config(self) -> dict[str, Any]:
        p = self.panorama
        return {"window": self.window, "levels": self.levels, "n_estimators": self.n_estimators,
                "negatives_per_positive": self.negatives_per_positive, "panorama_height": p.height,
                "panorama_width": p.width, "elevation_min_deg": p.elevation_min_deg,
                "elevation_max_deg": p.elevation_max_deg, "max_range": self.max_range,
                "n_jobs": self.n_jobs, "seed": self.seed}

    def set_camera(self, camera: dict[str, Any]) -> None:
        self.camera = dict(camera)
        self._warp = self.panorama.warp(self.camera)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on images of another calibrated camera: the panorama is rebuilt for it (same
        size and elevation band, so the windows keep their meaning)."""
        self.set_camera(manifest["camera"])

    def window_features(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """HOG-pyramid ``(W_p, D)`` and meta ``(W_p, 20)`` features of every window of a frame."""
        import cv2

        if self._warp is None:
            raise RuntimeError("DoorDetector: fit (or set_camera) before predicting")
        rgb = np.asarray(frame.omni_rgb)
        if rgb.shape[:2] != (int(self.camera["height"]), int(self.camera["width"])):
            raise ValueError(f"frame image {rgb.shape[:2]} does not match the model's camera {(self.camera['height'], self.camera['width'])}")
        pano = omni_to_panorama(rgb, self._warp)
        hog = window_hog_pyramids(cv2.cvtColor(pano, cv2.COLOR_RGB2GRAY), window=self.window, levels=self.levels)
        centre = (float(self.camera["cx"]), float(self.camera["cy"]))
        meta = meta_features(pano, rgb, np.asarray(frame.omni_valid, bool), centre, float(self.camera.get("r_min", 0.0)), window=self.window, bank=self._bank)
        return hog, meta

    def fit(self, data: Any) -> None:
        from rich.progress import track
        from sklearn.ensemble import RandomForestClassifier

        from omnideep.labels.doors import door_azimuth_targets
        from omnideep.sim.simulator import RigConfig

        self.set_camera(data.manifest["camera"])
        rig = RigConfig.from_dict(data.manifest["config"]["rig"])
        rng = np.random.default_rng(self.seed)
        xs, ys, ms, ss = [], [], [], []
        for frame, _ in track(data, total=len(data), description="door windows"):
            hog, meta = self.window_features(frame)
            presence, state = door_azimuth_targets(frame, self.panorama.width, max_range=self.max_range, camera=rig.camera, camera_height=rig.camera_height)
            pos = np.flatnonzero(presence > 0)
            neg = np.flatnonzero(presence == 0)
            k = int(np.ceil(self.negatives_per_positive * max(len(pos), 1)))
            neg = rng.choice(neg, min(k, len(neg)), replace=False) if len(neg) else neg
            idx = np.concatenate([pos, neg])
            xs.append(hog[idx])
            ys.append((presence[idx] > 0).astype(np.int64))
            on = pos[state[pos] != IGNORE]
            ms.append(meta[on])
            ss.append(state[on].astype(np.int64))
        x, y = np.concatenate(xs), np.concatenate(ys)
        if len(np.unique(y)) < 2:
            raise ValueError(f"{getattr(data, 'root', 'data')}: training needs door and non-door windows (found classes {np.unique(y).tolist()})")
        self.forest = RandomForestClassifier(n_estimators=self.n_estimators, n_jobs=self.n_jobs, random_state=self.seed).fit(x, y)
        m, s = np.concatenate(ms), np.concatenate(ss)
        self.meta = RandomForestClassifier(n_estimators=self.n_estimators, n_jobs=self.n_jobs, random_state=self.seed).fit(m, s) if len(m) else None

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        if self.forest is None:
            raise RuntimeError("DoorDetector: predict before fit")
        hog, meta = self.window_features(frame)
        proba = self.forest.predict_proba(hog)
        door = proba[:, list(self.forest.classes_).index(1)] if 1 in self.forest.classes_ else np.zeros(len(hog))
        if self.meta is None:
            state = np.zeros(len(hog), np.uint8)
        else:
            state = self.meta.predict(meta).astype(np.uint8)
        return {"door": door.astype(np.float32), "door_state": state}

    def get_state(self) -> dict[str, Any]:
        return {"forest": self.forest, "meta": self.meta, "camera": self.camera}

    def set_state(self, state: dict[str, Any]) -> None:
        self.forest, self.meta = state["forest"], state["meta"]
        self.set_camera(state["camera"])
