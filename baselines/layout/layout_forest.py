"""Surface layout of the omni image with a two-stage random-forest cascade (thesis ch. 5).

Stage 1 (5.3.1): the chapter 4 superpixel features give ``P(plane-z)``: horizontal surfaces
(the floor) against vertical structures. Stage 2 (5.3.2-5.3.4) classifies every superpixel
into plane-x / plane-y / plane-z from the chapter 4 features, ``P(plane-z)`` and three groups
of orientation features:

* ``lines``: oriented lines of the bird's-eye view of the image, snapped to the two dominant
  orthogonal directions and extended radially (:mod:`omnideep.baselines.layout.orientation`),
  as the share of each superpixel's pixels whose azimuth looks at a plane-x / plane-y wall,
  and the share seen directly (not filled in);
* ``boundary``: the same from the floor-wall boundary: stage 1's floor mask in the bird's-eye
  view, closed morphologically (dilation then erosion), its Canny contour, segments;
* ``hog``: HOG per superpixel (8 x 8 cells, 2 x 2 blocks L2-normalised, 9 unsigned bins),
  the mean normalised cell histogram over the superpixel's pixels (area-normalised).

Stage 2 trains on stage 1's out-of-bag ``P(plane-z)`` so the cascade sees at training the
kind of errors it makes at test time. Removing groups (``groups``) gives the ablation of
table 5.2 (:mod:`omnideep.baselines.layout.ablation` refits stage 2 on the columns left).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from omnideep.baselines.features.gradient import hog_blocks, hog_cells
from omnideep.baselines.features.region import FEATURE_GROUPS, feature_names
from omnideep.baselines.features.stats import region_mean
from omnideep.baselines.features.superpixels import broadcast_regions, superpixel_majority
from omnideep.baselines.layout.orientation import (
    BirdsEye,
    dominant_directions,
    fill_circular,
    pixel_azimuth_bins,
    radial_extension,
    segment_classes,
    segments,
)
from omnideep.baselines.semantic.superpixel_forest import SuperpixelForest

from omnideep.classes import IGNORE
from omnideep.frame import Frame

__all__ = ["LayoutForest", "ORIENTATION_GROUPS", "orientation_features", "superpixel_hog"]

#: Orientation feature groups of stage 2 (table 5.2's ablation removes them).
ORIENTATION_GROUPS = ("lines", "boundary", "hog")
_AZIMUTH_BINS = 360
_PLANE_Z = 2


def orientation_features(azimuth_class: np.ndarray, pixel_bins: np.ndarray, labels: np.ndarray, num: int) -> np.ndarray:
    """``(num, 3)`` per superpixel: share of pixels looking at plane-x / plane-y walls after
    filling, and share whose azimuth bin had a segment of its own."""
    filled = fill_circular(azimuth_class)
    inside = labels >= 0
    lab = labels[inside].astype(np.int64)
    b = pixel_bins[inside]
    cls = filled[b]
    return np.column_stack([
        region_mean((cls == 0).astype(float), lab, num),
        region_mean((cls == 1).astype(float), lab, num),
        region_mean((azimuth_class[b] >= 0).astype(float), lab, num),
    ])


def superpixel_hog(gray: np.ndarray, labels: np.ndarray, num: int, *, cell: int = 8) -> np.ndarray:
    """``(num, 9)`` mean block-normalised HOG cell histogram over each superpixel's pixels.

    Each cell's histogram is taken from the 2 x 2 block whose top-left cell it is (L2
    normalised over the block), painted on the cell's pixels and averaged per superpixel.
    """
    cells = hog_cells(gray.astype(np.float64), cell=cell, bins=9)
    blocks = hog_blocks(cells, block=2)  # (R-1, C-1, 36): the first 9 values are the top-left cell
    per_cell = np.zeros_like(cells)
    per_cell[: blocks.shape[0], : blocks.shape[1]] = blocks[..., :9]
    h, w = labels.shape
    img = np.zeros((h, w, 9))
    up = np.repeat(np.repeat(per_cell, cell, axis=0), cell, axis=1)
    img[: up.shape[0], : up.shape[1]] = up
    inside = labels >= 0
    return region_mean(img[inside], labels[inside].astype(np.int64), num)


class LayoutForest(SuperpixelForest):
    """plane-x / plane-y / plane-z per superpixel by the cascade of the module docstring.

    Args (besides :class:`~omnideep.baselines.semantic.superpixel_forest.SuperpixelForest`'s):
        groups: chapter 4 groups and orientation groups (:data:`ORIENTATION_GROUPS`) of stage 2.
        birdseye_size: bird's-eye view ``rows = cols`` cells.
        birdseye_resolution: metres per bird's-eye cell.
    """

    task = "layout"
    method = "cascade_rf"
    num_classes = 3
    output = "layout"

    def __init__(self, *, groups: list[str] | tuple[str, ...] = FEATURE_GROUPS + ORIENTATION_GROUPS,
                 birdseye_size: int = 128, birdseye_resolution: float = 0.05, **kwargs: Any) -> None:
        super().__init__(groups=groups, **kwargs)
        self.birdseye_size, self.birdseye_resolution = int(birdseye_size), float(birdseye_resolution)
        self.camera_height: float | None = None
        self.stage1 = None
        self._birdseye: BirdsEye | None = None
        self._bins: np.ndarray | None = None

    @classmethod
    def all_groups(cls) -> tuple[str, ...]:
        return FEATURE_GROUPS + ORIENTATION_GROUPS

    def config(self) -> dict[str, Any]:
        return {**super().config(), "birdseye_size": self.birdseye_size, "birdseye_resolution": self.birdseye_resolution}

    def group_names(self) -> dict[str, list[str]]:
        return {**feature_names(), "lines": ["line_x", "line_y", "line_seen"],
                "boundary": ["boundary_x", "boundary_y", "boundary_seen"],
                "hog": [f"hog_bin{k}" for k in range(9)], "floor": ["p_plane_z"]}

    def column_groups(self) -> dict[str, list[int]]:
        names = self.group_names()
        out, start = {}, 0
        for g in self._stage2_groups():
            out[g] = list(range(start, start + len(names[g])))
            start += len(names[g])
        return out

    def _stage2_groups(self) -> list[str]:
        base = [g for g in FEATURE_GROUPS if g in self.groups]
        extra = [g for g in ("lines", "hog") if g in self.groups]
        return base + extra + (["boundary"] if "boundary" in self.groups else []) + ["floor"]

    def set_geometry(self, camera: dict[str, Any], camera_height: float) -> None:
        """The omni camera and its height above the floor (metres)."""
        self.set_camera(camera)
        self.camera_height = float(camera_height)
        self._birdseye = BirdsEye(camera, camera_height, size=(self.birdseye_size,) * 2, resolution=self.birdseye_resolution)
        self._bins = pixel_azimuth_bins((int(camera["height"]), int(camera["width"])), float(camera["cx"]), float(camera["cy"]), _AZIMUTH_BINS)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on images of another calibrated camera at another height (metres)."""
        from omnideep.sim.simulator import RigConfig

        self.set_geometry(manifest["camera"], RigConfig.from_dict(manifest["config"]["rig"]).camera_height)

    def _azimuth_classes(self, edges: np.ndarray) -> np.ndarray:
        segs = segments(edges)
        alpha, inliers = dominant_directions(segs, seed=self.seed)
        if alpha is None or not inliers.any():
            return np.full(_AZIMUTH_BINS, -1, np.int64)
        segs = segs[inliers]
        return radial_extension(segs, segment_classes(segs, alpha), self._birdseye, bins=_AZIMUTH_BINS)

    def _frame_stage1(self, frame: Frame) -> dict[str, Any]:
        """Superpixels, chapter 4 features, and the orientation groups that need no stage 1."""
        import cv2

        saved = self.groups
        self.groups = tuple(g for g in FEATURE_GROUPS if g in saved) or FEATURE_GROUPS
        try:
            labels, num, base = self.frame_features(frame)
        finally:
            self.groups = saved
        gray = cv2.cvtColor(np.asarray(frame.omni_rgb), cv2.COLOR_RGB2GRAY)
        out: dict[str, Any] = {"labels": labels, "num": num, "base": base, "x": [base] if any(g in saved for g in FEATURE_GROUPS) else []}
        if "lines" in saved:
            edges = cv2.Canny(self._birdseye.warp(gray), 50, 150)
            out["x"].append(orientation_features(self._azimuth_classes(edges), self._bins, labels, num))
        if "hog" in saved:
            out["x"].append(superpixel_hog(gray, labels, num))
        return out

    def _boundary(self, labels: np.ndarray, num: int, p_z: np.ndarray) -> np.ndarray:
        import cv2

        floor = broadcast_regions((p_z > 0.5).astype(np.uint8), labels, 0)
        top = self._birdseye.warp(floor * 255, nearest=True)
        kernel = np.ones((5, 5), np.uint8)
        closed = cv2.morphologyEx(top, cv2.MORPH_CLOSE, kernel)
        edges = cv2.Canny(closed, 50, 150)
        edges[~cv2.erode(self._birdseye.valid.astype(np.uint8), kernel).astype(bool)] = 0  # not the view's rim
        return orientation_features(self._azimuth_classes(edges), self._bins, labels, num)

    def _stage2(self, item: dict[str, Any], p_z: np.ndarray) -> np.ndarray:
        parts = list(item["x"])
        if "boundary" in self.groups:
            parts.append(self._boundary(item["labels"], item["num"], p_z))
        parts.append(p_z[:, None])
        return np.concatenate(parts, axis=1).astype(np.float32)

    def frame_target(self, frame: Frame, targets: Any) -> np.ndarray:
        return targets.layout

    def stage2_training_set(self, data: Any) -> tuple[np.ndarray, np.ndarray]:
        """Set the geometry from ``data``'s manifest, fit stage 1 and return stage 2's training
        features ``(N, F)`` (columns :meth:`column_groups`) and targets ``(N,)``: the labelled
        superpixels, with stage 1's out-of-bag ``P(plane-z)``."""
        from rich.progress import track
        from sklearn.ensemble import RandomForestClassifier

        from omnideep.sim.simulator import RigConfig

        rig = RigConfig.from_dict(data.manifest["config"]["rig"])
        self.set_geometry(data.manifest["camera"], rig.camera_height)
        items, ys = [], []
        for frame, targets in track(data, total=len(data), description="layout features"):
            item = self._frame_stage1(frame)
            y, _ = superpixel_majority(item["labels"], item["num"], targets.layout, 3, min_fraction=self.min_label_fraction)
            item["labels"] = item["labels"].astype(np.int16)
            items.append(item)
            ys.append(y)
        y_all = np.concatenate(ys)
        keep = y_all != IGNORE
        if not keep.any():
            raise ValueError(f"no labelled superpixels in {getattr(data, 'root', 'the data')}")
        base = np.concatenate([it["base"] for it in items])
        is_z = (y_all[keep] == _PLANE_Z).astype(np.int64)
        self.stage1 = RandomForestClassifier(max_features=min(self.max_features, base.shape[1]), **self._forest_args()).fit(base[keep], is_z)
        p_z = self._p_z(base)
        oob = self.stage1.oob_decision_function_[:, list(self.stage1.classes_).index(1)] if 1 in self.stage1.classes_ else np.zeros(keep.sum())
        p_z[keep] = np.where(np.isfinite(oob), oob, p_z[keep])
        xs, start = [], 0
        for it in items:
            n = it["num"]
            xs.append(self._stage2(it, p_z[start : start + n]))
            start += n
        return np.concatenate(xs)[keep], y_all[keep]

    def _forest_args(self) -> dict[str, Any]:
        return dict(n_estimators=self.n_estimators, min_samples_leaf=self.min_samples_leaf,
                    bootstrap=True, oob_score=True, n_jobs=self.n_jobs, random_state=self.seed)

    def stage2_features(self, frame: Frame) -> tuple[np.ndarray, int, np.ndarray]:
        """Superpixels ``(H, W)``, their number and stage 2's features ``(N, F)`` of one frame
        (after :meth:`fit` or :meth:`stage2_training_set`)."""
        item = self._frame_stage1(frame)
        return item["labels"], item["num"], self._stage2(item, self._p_z(item["base"]))

    def fit(self, data: Any) -> None:
        from omnideep.baselines.semantic.importance import oob_group_importance
        from sklearn.ensemble import RandomForestClassifier

        x, y = self.stage2_training_set(data)
        self.forest = RandomForestClassifier(max_features=min(self.max_features, x.shape[1]), **self._forest_args()).fit(x, y)
        self.oob_accuracy = float(self.forest.oob_score_)
        if self.importance:
            self.group_importance = oob_group_importance(self.forest, x, y, self.column_groups(), seed=self.seed)

    def _p_z(self, base: np.ndarray) -> np.ndarray:
        if len(base) == 0:
            return np.zeros(0)
        proba = self.stage1.predict_proba(base)
        return proba[:, list(self.stage1.classes_).index(1)] if 1 in self.stage1.classes_ else np.zeros(len(base))

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        if self.forest is None or self.stage1 is None:
            raise RuntimeError("LayoutForest: predict before fit")
        labels, _, x = self.stage2_features(frame)
        proba = self.superpixel_posterior(x)
        prob = np.moveaxis(broadcast_regions(proba, labels, 0.0), -1, 0)
        ids = broadcast_regions(proba.argmax(axis=1).astype(np.uint8), labels, IGNORE)
        return {"layout": ids, "layout_prob": prob.astype(np.float32)}

    def get_state(self) -> dict[str, Any]:
        return {**super().get_state(), "stage1": self.stage1, "camera_height": self.camera_height}

    def set_state(self, state: dict[str, Any]) -> None:
        super().set_state(state)
        self.stage1 = state["stage1"]
        self.set_geometry(state["camera"], float(state["camera_height"]))
