"""Learned features for place categories (thesis 6.5, table 6.5): the rotation-invariant pooled
encoder features of a trained :class:`~omnideep.models.perception.PerceptionNet` fed to the
same classifiers as the engineered features (linear / RBF SVM one-vs-all, or a random forest).

The thesis took ImageNet CNNs (AlexNet ... ResNet-152) trained for object recognition on
monocular images. Ours is the project's own network, trained on the simulated ``train``
split (with its place head, on the same four categories): the features are therefore
task-specific, not general-purpose, which the comparison must keep in mind.

The feature of an image is what the network's place head sees: the mean and the maximum over
all panorama cells of the deepest encoder map (both unchanged by a roll of the panorama's
columns, i.e. a rotation of the robot), ``2 C`` values, L2-normalised per image (as for
off-the-shelf CNN features in SVMs, Razavian et al. 2014).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from omnideep.baselines.place.svm import (
    PlaceImageBaseline,
    expand,
    fit_kernel_svm,
    kernel_matrix,
    kernel_params,
    svm_scores,
)

__all__ = ["CLASSIFIERS", "CnnFeature", "PlaceCnnFeatures", "fit_place_classifier", "place_classifier_scores"]

#: Classifiers of table 6.5's comparison: kernel SVMs one-vs-all, or a random forest.
CLASSIFIERS = ("linear", "rbf", "random_forest")
_BATCH = 16


class CnnFeature:
    """Pooled encoder features ``(2 C,)`` (unit L2 norm) of a :class:`PerceptionNet` checkpoint.

    Args:
        checkpoint: a ``PerceptionModule`` checkpoint (read with ``torch.load(weights_only=True)``).
        camera: the camera (``camera_to_dict`` dict) of the images to read; the network's
            panorama warp is rebuilt for it (default: the checkpoint's camera).
    """

    def __init__(self, checkpoint: str | Path, *, camera: dict[str, Any] | None = None) -> None:
        from omnideep.models.perception_module import net_from_checkpoint

        self.checkpoint = Path(checkpoint)
        self.net = net_from_checkpoint(self.checkpoint, camera=camera)

    @property
    def dim(self) -> int:
        return 2 * int(self.net.encoder.channels[-1])

    def transform_batch(self, images: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
        """``(n, 2 C)`` float64 features of ``(rgb, valid)`` images (the network reads the whole
        image; its panorama warp only samples the mirror annulus)."""
        import torch
        import torch.nn.functional as F

        height, width = self.net.input_size
        out = []
        for start in range(0, len(images), _BATCH):
            chunk = [np.asarray(rgb) for rgb, _ in images[start : start + _BATCH]]
            for rgb in chunk:
                if rgb.shape != (height, width, 3):
                    raise ValueError(f"CNN features need ({height}, {width}, 3) images for {self.checkpoint}, got {rgb.shape}")
            x = torch.from_numpy(np.stack(chunk)).permute(0, 3, 1, 2).float() / 255.0
            with torch.no_grad():
                deepest = self.net.encoder(self.net.panorama(x))[-1]
                size = tuple(deepest.shape[2:])
                pooled = torch.cat([F.avg_pool2d(deepest, size), F.max_pool2d(deepest, size)], dim=1).flatten(1)
            pooled = pooled.double()
            out.append((pooled / pooled.norm(dim=1, keepdim=True).clamp_min(1e-12)).numpy())
        return np.concatenate(out) if out else np.zeros((0, self.dim))

    def transform(self, rgb: np.ndarray, valid: np.ndarray) -> np.ndarray:
        """``(2 C,)`` features of one image."""
        return self.transform_batch([(rgb, valid)])[0]


def fit_place_classifier(kind: str, x: np.ndarray, y: np.ndarray, *, c: float = 1.0, n_estimators: int = 100, seed: int = 0) -> dict[str, Any]:
    """A classifier of table 6.5 on vectors ``x (n, d)``: ``{"kind", "model", "params", "x_train"}``."""
    if kind not in CLASSIFIERS:
        raise ValueError(f"unknown place classifier {kind!r} (known: {list(CLASSIFIERS)})")
    if kind == "random_forest":
        from sklearn.ensemble import RandomForestClassifier

        forest = RandomForestClassifier(n_estimators=n_estimators, n_jobs=1, random_state=seed).fit(x, y)
        return {"kind": kind, "model": forest, "params": {}, "x_train": None}
    params = kernel_params(kind, x)
    return {"kind": kind, "model": fit_kernel_svm(kernel_matrix(kind, x, x, params), y, c=c), "params": params, "x_train": x}


def place_classifier_scores(fitted: dict[str, Any], x: np.ndarray) -> np.ndarray:
    """``(m, 4)`` scores per place id (SVM decision values or forest posteriors; ``-inf`` for
    classes absent in training)."""
    from omnideep.classes import PLACE

    x = np.atleast_2d(x)
    if fitted["kind"] == "random_forest":
        forest = fitted["model"]
        scores = np.full((len(x), len(PLACE)), -np.inf)
        scores[:, forest.classes_.astype(np.int64)] = forest.predict_proba(x)
        return scores
    return svm_scores(fitted["model"], kernel_matrix(fitted["kind"], x, fitted["x_train"], fitted["params"]))


class PlaceCnnFeatures(PlaceImageBaseline):
    """Place categories from learned CNN features (:class:`CnnFeature`) and a classifier.

    Args:
        checkpoint: the ``PerceptionModule`` checkpoint whose encoder gives the features.
        classifier: ``linear`` or ``rbf`` (SVM one-vs-all on a precomputed kernel, ``C = c``)
            or ``random_forest`` (``n_estimators`` trees).
        augment: add the rotated and flipped copies of 6.7 to the training images.
    """

    task: ClassVar[str] = "place"
    method: ClassVar[str] = "cnn_features_svm"

    def __init__(
        self,
        *,
        checkpoint: str = "",
        classifier: str = "rbf",
        c: float = 1.0,
        n_estimators: int = 100,
        augment: bool = True,
        seed: int = 0,
    ) -> None:
        if not checkpoint:
            raise ValueError("cnn_features_svm needs the setting checkpoint=PATH (a PerceptionModule checkpoint)")
        if classifier not in CLASSIFIERS:
            raise ValueError(f"unknown place classifier {classifier!r} (known: {list(CLASSIFIERS)})")
        self.checkpoint, self.classifier = str(checkpoint), classifier
        self.c, self.n_estimators, self.augment, self.seed = float(c), int(n_estimators), bool(augment), int(seed)
        self.camera: dict[str, Any] | None = None
        self.centre: tuple[float, float] = (0.0, 0.0)
        self.fitted: dict[str, Any] | None = None
        self._feature: CnnFeature | None = None

    def config(self) -> dict[str, Any]:
        return {"checkpoint": self.checkpoint, "classifier": self.classifier, "c": self.c,
                "n_estimators": self.n_estimators, "augment": self.augment, "seed": self.seed}

    @property
    def feature(self) -> CnnFeature:
        if self._feature is None:
            self._feature = CnnFeature(self.checkpoint, camera=self.camera)
        return self._feature

    def fit(self, data: Any) -> None:
        self.camera = dict(data.manifest["camera"])
        self._feature = None
        super().fit(data)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on images of another camera: the network's panorama warp is rebuilt for it."""
        super().use_camera(manifest)
        self.camera = dict(manifest["camera"])
        self._feature = None

    def fit_images(self, images, labels, centre: tuple[float, float]) -> PlaceCnnFeatures:
        """Fit on ``(rgb, valid)`` images and place ids."""
        self.centre = (float(centre[0]), float(centre[1]))
        train, y, _ = expand(images, labels, self.centre, self.augment)
        x = self.feature.transform_batch(train)
        self.fitted = fit_place_classifier(self.classifier, x, np.asarray(y), c=self.c, n_estimators=self.n_estimators, seed=self.seed)
        return self

    def scores_images(self, images) -> np.ndarray:
        """``(m, 4)`` scores of ``(rgb, valid)`` images."""
        if self.fitted is None:
            raise RuntimeError("PlaceCnnFeatures: predict before fit")
        return place_classifier_scores(self.fitted, self.feature.transform_batch(images))


    def get_state(self) -> dict[str, Any]:
        if self.fitted is None:
            raise RuntimeError("PlaceCnnFeatures: save before fit")
        return {"kind": self.fitted["kind"], "model": self.fitted["model"], "params": dict(self.fitted["params"]),
                "x_train": self.fitted["x_train"], "centre": list(self.centre), "camera": self.camera}

    def set_state(self, state: dict[str, Any]) -> None:
        self.fitted = {"kind": state["kind"], "model": state["model"],
                       "params": {k: float(v) for k, v in state["params"].items()}, "x_train": state["x_train"]}
        self.centre = tuple(float(v) for v in state["centre"])
        self.camera = dict(state["camera"]) if state.get("camera") is not None else None
        self._feature = None
