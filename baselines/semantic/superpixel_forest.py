"""Semantic segmentation with superpixels and a random forest (thesis ch. 4).

Steps per frame: (1) Felzenszwalb superpixels (sigma 0.5, k 100; 4.4); (2) location, colour,
local intensity, shape and texture features per superpixel
(:mod:`omnideep.baselines.features.region`); (3) a random forest's posterior
``P(Y = c) = 1/T sum_t P_t(Y = c | leaf)`` (4.5.1) per superpixel, painted back on its pixels.

Training targets are each superpixel's majority class among its labelled pixels, so the same
code trains from ground truth or from the sparse self-supervised range-camera labels (4.7):
superpixels with too few labelled pixels are left out.

The thesis uses 300 (Dataset I) and 500 (Dataset II) trees with 4 predictors per split;
``n_estimators`` defaults to 100 here to keep fitting and the saved model small on a CPU
(docs/baselines-semantic.md gives the accuracy as a function of the number of trees).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from omnideep.baselines.features.region import (
    FEATURE_GROUPS,
    OmniGeometry,
    feature_names,
    superpixel_features,
)
from omnideep.baselines.features.superpixels import (
    broadcast_regions,
    felzenszwalb_superpixels,
    superpixel_majority,
)
from omnideep.baselines.features.texture import mr8_bank
from omnideep.baselines.interface import Baseline

from omnideep.classes import IGNORE
from omnideep.frame import Frame

__all__ = ["SuperpixelForest", "SemanticForest", "collect_superpixels"]


def collect_superpixels(model: SuperpixelForest, data: Any, *, description: str) -> tuple[np.ndarray, np.ndarray]:
    """Features and majority targets of every usable superpixel of a dataset, with a progress bar."""
    from rich.progress import track

    xs, ys = [], []
    for frame, targets in track(data, total=len(data), description=description):
        labels, num, x = model.frame_features(frame)
        y, _ = superpixel_majority(
            labels, num, model.frame_target(frame, targets), model.num_classes, min_fraction=model.min_label_fraction
        )
        keep = y != IGNORE
        xs.append(x[keep])
        ys.append(y[keep])
    if not xs or sum(len(v) for v in ys) == 0:
        raise ValueError(f"no labelled superpixels in {getattr(data, 'root', 'the data')} ({getattr(data, 'label_source', '?')} labels)")
    return np.concatenate(xs), np.concatenate(ys)


class SuperpixelForest(Baseline):
    """Superpixels, per-superpixel features and a random forest (shared by semantic and layout).

    Subclasses set ``task``, ``method``, ``num_classes``, ``output`` and implement
    :meth:`frame_target`; they may add feature groups through :meth:`extra_features`.

    Args:
        n_estimators: trees (thesis: 300-500).
        max_features: predictors sampled per split (thesis: 4).
        min_samples_leaf: smallest leaf (1 = fully grown trees as in the thesis).
        sigma, k, min_size: Felzenszwalb parameters (4.4).
        min_label_fraction: training uses superpixels with at least this share of labelled pixels.
        groups: feature groups (:data:`FEATURE_GROUPS`; a subset for ablations).
        importance: compute the out-of-bag feature-group importance after fitting.
        n_jobs: worker processes of the forest.
        seed: forest seed.
    """

    num_classes: ClassVar[int]
    output: ClassVar[str]

    def __init__(
        self,
        *,
        n_estimators: int = 100,
        max_features: int = 4,
        min_samples_leaf: int = 1,
        sigma: float = 0.5,
        k: float = 100.0,
        min_size: int = 20,
        min_label_fraction: float = 0.3,
        groups: list[str] | tuple[str, ...] = FEATURE_GROUPS,
        importance: bool = True,
        n_jobs: int = 1,
        seed: int = 0,
    ) -> None:
        unknown = [g for g in groups if g not in self.all_groups()]
        if unknown:
            raise ValueError(f"unknown feature groups {unknown} (known: {list(self.all_groups())})")
        if n_estimators < 1 or max_features < 1:
            raise ValueError(f"n_estimators and max_features must be >= 1, got {n_estimators}, {max_features}")
        self.n_estimators = int(n_estimators)
        self.max_features = int(max_features)
        self.min_samples_leaf = int(min_samples_leaf)
        self.sigma, self.k, self.min_size = float(sigma), float(k), int(min_size)
        self.min_label_fraction = float(min_label_fraction)
        self.groups = tuple(groups)
        self.importance = bool(importance)
        self.n_jobs = int(n_jobs)
        self.seed = int(seed)
        self.forest = None
        self.camera: dict[str, Any] | None = None
        self.group_importance: dict[str, float] = {}
        self.oob_accuracy: float | None = None
        self._geometry: OmniGeometry | None = None
        self._bank = mr8_bank()

    # -- configuration --------------------------------------------------------------------
    @classmethod
    def all_groups(cls) -> tuple[str, ...]:
        return FEATURE_GROUPS

    def config(self) -> dict[str, Any]:
        return {
            "n_estimators": self.n_estimators,
            "max_features": self.max_features,
            "min_samples_leaf": self.min_samples_leaf,
            "sigma": self.sigma,
            "k": self.k,
            "min_size": self.min_size,
            "min_label_fraction": self.min_label_fraction,
            "groups": list(self.groups),
            "importance": self.importance,
            "n_jobs": self.n_jobs,
            "seed": self.seed,
        }

    # -- features -------------------------------------------------------------------------
    def set_camera(self, camera: dict[str, Any]) -> None:
        """The omni camera (a ``camera_from_dict`` dict) whose images this model reads."""
        self.camera = dict(camera)
        self._geometry = OmniGeometry.from_camera(self.camera)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on images of another calibrated camera (e.g. the shift split's): the features
        are normalised by the image size and the annulus, so only the geometry changes."""
        self.set_camera(manifest["camera"])

    def column_groups(self) -> dict[str, list[int]]:
        """Group name -> column indices of the feature matrix."""
        names = self.group_names()
        out, start = {}, 0
        for g in self.groups:
            out[g] = list(range(start, start + len(names[g])))
            start += len(names[g])
        return out

    def group_names(self) -> dict[str, list[str]]:
        return feature_names()

    def extra_features(self, frame: Frame, labels: np.ndarray, num: int, group: str) -> np.ndarray:
        raise ValueError(f"{type(self).__name__} has no feature group {group!r}")

    def frame_features(self, frame: Frame) -> tuple[np.ndarray, int, np.ndarray]:
        """Superpixels ``(H, W)``, their number and their features ``(N, F)`` for one frame."""
        if self._geometry is None:
            raise RuntimeError(f"{type(self).__name__}: call fit (or set_camera) before predicting")
        rgb = np.asarray(frame.omni_rgb)
        valid = np.asarray(frame.omni_valid, bool)
        if rgb.shape[:2] != (int(self.camera["height"]), int(self.camera["width"])):
            raise ValueError(f"frame image {rgb.shape[:2]} does not match the model's camera {(self.camera['height'], self.camera['width'])}")
        labels, num = felzenszwalb_superpixels(rgb, valid, sigma=self.sigma, k=self.k, min_size=self.min_size)
        base = tuple(g for g in self.groups if g in FEATURE_GROUPS)
        parts = [superpixel_features(rgb, labels, num, self._geometry, groups=base, bank=self._bank)] if base else []
        parts += [self.extra_features(frame, labels, num, g) for g in self.groups if g not in FEATURE_GROUPS]
        return labels, num, np.concatenate(parts, axis=1).astype(np.float32)

    def frame_target(self, frame: Frame, targets: Any) -> np.ndarray:
        raise NotImplementedError

    # -- training and inference -----------------------------------------------------------
    def fit(self, data: Any) -> None:
        from omnideep.baselines.semantic.importance import oob_group_importance
        from sklearn.ensemble import RandomForestClassifier

        self.set_camera(data.manifest["camera"])
        x, y = collect_superpixels(self, data, description=f"{self.task} features")
        self.forest = RandomForestClassifier(
            n_estimators=self.n_estimators,
            max_features=min(self.max_features, x.shape[1]),
            min_samples_leaf=self.min_samples_leaf,
            bootstrap=True,
            oob_score=True,
            n_jobs=self.n_jobs,
            random_state=self.seed,
        ).fit(x, y)
        self.oob_accuracy = float(self.forest.oob_score_)
        if self.importance:
            self.group_importance = oob_group_importance(self.forest, x, y, self.column_groups(), seed=self.seed)

    def superpixel_posterior(self, x: np.ndarray) -> np.ndarray:
        """``(N, num_classes)`` forest posterior (classes never seen in training get 0)."""
        proba = np.zeros((len(x), self.num_classes), np.float32)
        if len(x):
            proba[:, self.forest.classes_.astype(np.int64)] = self.forest.predict_proba(x)
        return proba

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        if self.forest is None:
            raise RuntimeError(f"{type(self).__name__}: predict before fit")
        labels, _, x = self.frame_features(frame)
        proba = self.superpixel_posterior(x)
        prob = np.moveaxis(broadcast_regions(proba, labels, 0.0), -1, 0)
        ids = broadcast_regions(proba.argmax(axis=1).astype(np.uint8), labels, IGNORE)
        return {self.output: ids, f"{self.output}_prob": prob.astype(np.float32)}

    def get_state(self) -> dict[str, Any]:
        return {
            "forest": self.forest,
            "camera": self.camera,
            "group_importance": dict(self.group_importance),
            "oob_accuracy": self.oob_accuracy,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.forest = state["forest"]
        self.set_camera(state["camera"])
        self.group_importance = dict(state.get("group_importance") or {})
        self.oob_accuracy = state.get("oob_accuracy")


class SemanticForest(SuperpixelForest):
    """Floor / vertical / clutter per superpixel (thesis ch. 4); targets from any label source."""

    task = "semantic"
    method = "superpixel_rf"
    num_classes = 3
    output = "semantic"

    def frame_target(self, frame: Frame, targets: Any) -> np.ndarray:
        return targets.semantic


