"""Place categories with one feature and a kernel SVM, one-vs-all (thesis 6.6.1).

The kernel matrix is computed here (precomputed kernels: linear, RBF, chi-square, exponential
chi-square, histogram intersection; :mod:`omnideep.baselines.features.kernels`) and fed to
``OneVsRestClassifier(SVC(kernel="precomputed"))``, so the model keeps its training vectors.
Kernel parameters are set from the training data: RBF ``gamma = 1 / (d var(X))``,
exponential chi-square ``mu = 1 / mean D_chi2``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from omnideep.baselines.features.kernels import (
    KERNELS,
    chi2_distance,
    chi2_kernel,
    exp_chi2_kernel,
    intersection_kernel,
    linear_kernel,
    rbf_kernel,
)
from omnideep.baselines.interface import Baseline
from omnideep.baselines.place.augment import augment_omni
from omnideep.baselines.place.features import PLACE_FEATURES, PlaceFeature

from omnideep.classes import PLACE
from omnideep.frame import Frame

__all__ = [
    "kernel_params",
    "kernel_matrix",
    "fit_kernel_svm",
    "svm_scores",
    "PlaceSVM",
    "place_images",
    "featurise",
]

_NUM_PLACES = len(PLACE)


def kernel_params(kind: str, x: np.ndarray) -> dict[str, float]:
    """Data-driven kernel parameters from the training vectors ``x (n, d)``."""
    if kind not in KERNELS:
        raise ValueError(f"unknown kernel {kind!r} (known: {list(KERNELS)})")
    if kind == "rbf":
        return {"gamma": 1.0 / max(x.shape[1] * float(x.var()), 1e-12)}
    if kind == "exp_chi2":
        sample = x[:: max(1, len(x) // 500)]
        return {"mu": 1.0 / max(float(chi2_distance(sample, sample).mean()), 1e-12)}
    return {}


def kernel_matrix(kind: str, x: np.ndarray, y: np.ndarray, params: dict[str, float]) -> np.ndarray:
    """``K (len(x), len(y))`` of the named kernel."""
    if kind == "linear":
        return linear_kernel(x, y)
    if kind == "rbf":
        return rbf_kernel(x, y, gamma=params["gamma"])
    if kind == "chi2":
        return chi2_kernel(x, y)
    if kind == "exp_chi2":
        return exp_chi2_kernel(x, y, mu=params["mu"])
    if kind == "intersection":
        return intersection_kernel(x, y)
    raise ValueError(f"unknown kernel {kind!r} (known: {list(KERNELS)})")


def fit_kernel_svm(k_train: np.ndarray, y: np.ndarray, *, c: float = 1.0):
    """One-vs-all SVMs on a precomputed ``(n, n)`` kernel matrix."""
    from sklearn.multiclass import OneVsRestClassifier
    from sklearn.svm import SVC

    if len(np.unique(y)) < 2:
        raise ValueError(f"place SVM needs at least two classes in training, got {np.unique(y).tolist()}")
    return OneVsRestClassifier(SVC(kernel="precomputed", C=c)).fit(k_train, y)


def svm_scores(svm, k_test: np.ndarray) -> np.ndarray:
    """``(m, 4)`` one-vs-all decision values per place id (``-inf`` for classes absent in training)."""
    scores = np.full((len(k_test), _NUM_PLACES), -np.inf)
    raw = svm.decision_function(k_test)
    classes = svm.classes_.astype(np.int64)
    if raw.ndim == 1:  # two classes: sklearn returns the positive class's score only
        raw = np.stack([-raw, raw], axis=1)
    scores[:, classes] = raw
    return scores


def place_images(data: Any, *, description: str = "place images") -> tuple[list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """``(rgb, valid)`` pairs and place ids of every frame of a dataset."""
    from rich.progress import track

    images, labels = [], []
    for frame, _ in track(data, total=len(data), description=description):
        images.append((np.asarray(frame.omni_rgb), np.asarray(frame.omni_valid, bool)))
        labels.append(int(frame.place))
    return images, np.asarray(labels, np.int64)


def featurise(feature: PlaceFeature, images: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """``(n, d)`` feature vectors of ``(rgb, valid)`` images."""
    return np.stack([feature.transform(rgb, valid) for rgb, valid in images])


def expand(images, labels, centre, augment: bool):
    """Training images with the 6.7 augmentation (each original followed by its copies) and
    the index of the original of every copy."""
    if not augment:
        return list(images), np.asarray(labels), np.arange(len(images))
    out, lab, src = [], [], []
    for i, ((rgb, valid), y) in enumerate(zip(images, labels, strict=True)):
        copies = augment_omni(rgb, valid, centre)
        out += copies
        lab += [y] * len(copies)
        src += [i] * len(copies)
    return out, np.asarray(lab), np.asarray(src)


class PlaceImageBaseline(Baseline):
    """A place classifier of whole omni images: subclasses implement ``fit_images(images,
    labels, centre)``; fitting on a dataset and moving to another camera are shared."""

    centre: tuple[float, float]

    def fit(self, data: Any) -> None:
        images, labels = place_images(data)
        cam = data.manifest["camera"]
        self.fit_images(images, labels, (float(cam["cx"]), float(cam["cy"])))

    def scores_images(self, images) -> np.ndarray:
        """``(m, 4)`` class scores of ``(rgb, valid)`` images (subclasses)."""
        raise NotImplementedError(f"{type(self).__name__} has no per-class scores")

    def predict_images(self, images) -> np.ndarray:
        """``(m,)`` place ids of ``(rgb, valid)`` images: the best-scoring class."""
        return self.scores_images(images).argmax(axis=1)

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        ids = self.predict_images([(np.asarray(frame.omni_rgb), np.asarray(frame.omni_valid, bool))])
        return {"place": np.asarray(int(ids[0]), np.int64)}

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on images of another camera: whole-image histograms, GIST (resized) and
        bag-of-words vectors are normalised per image, so only the mirror centre (used by the
        training augmentation) is updated."""
        cam = manifest["camera"]
        self.centre = (float(cam["cx"]), float(cam["cy"]))


class PlaceSVM(PlaceImageBaseline):
    """One feature (:data:`PLACE_FEATURES`) and a kernel SVM, one-vs-all.

    Args:
        feature: feature name.
        kernel: one of ``linear``, ``rbf``, ``chi2``, ``exp_chi2``, ``intersection``.
        c: SVM soft-margin constant.
        num_words: vocabulary size of bag-of-words features.
        augment: add the rotated and flipped copies of 6.7 to the training images.
        seed: vocabulary seed.
    """

    task: ClassVar[str] = "place"
    method: ClassVar[str] = "svm"
    default_feature: ClassVar[str] = "gist"
    default_kernel: ClassVar[str] = "rbf"

    def __init__(
        self,
        *,
        feature: str | None = None,
        kernel: str | None = None,
        c: float = 1.0,
        num_words: int = 200,
        augment: bool = True,
        seed: int = 0,
    ) -> None:
        feature = feature or self.default_feature
        kernel = kernel or self.default_kernel
        if feature not in PLACE_FEATURES:
            raise ValueError(f"unknown place feature {feature!r} (known: {list(PLACE_FEATURES)})")
        if kernel not in KERNELS:
            raise ValueError(f"unknown kernel {kernel!r} (known: {list(KERNELS)})")
        self.feature_name, self.kernel, self.c = feature, kernel, float(c)
        self.num_words, self.augment, self.seed = int(num_words), bool(augment), int(seed)
        self.feature = PlaceFeature(feature, num_words=num_words, seed=seed)
        if kernel not in ("linear", "rbf") and not self.feature.is_histogram:
            raise ValueError(f"kernel {kernel!r} needs a histogram feature; {feature!r} is not one")
        self.x_train: np.ndarray | None = None
        self.params: dict[str, float] = {}
        self.svm = None
        self.centre: tuple[float, float] = (0.0, 0.0)

    def config(self) -> dict[str, Any]:
        return {"feature": self.feature_name, "kernel": self.kernel, "c": self.c,
                "num_words": self.num_words, "augment": self.augment, "seed": self.seed}

    def fit_images(self, images, labels, centre: tuple[float, float]) -> None:
        """Fit on ``(rgb, valid)`` images and place ids (the protocol of 6.7 calls this)."""
        self.centre = (float(centre[0]), float(centre[1]))
        train, y, _ = expand(images, labels, self.centre, self.augment)
        self.feature.fit(train)
        self.fit_vectors(featurise(self.feature, train), y)

    def fit_vectors(self, x: np.ndarray, y: np.ndarray) -> None:
        """Fit the SVM on feature vectors ``(n, d)`` already computed."""
        self.x_train = np.asarray(x, np.float64)
        self.params = kernel_params(self.kernel, self.x_train)
        self.svm = fit_kernel_svm(kernel_matrix(self.kernel, self.x_train, self.x_train, self.params), y, c=self.c)

    def scores_vectors(self, x: np.ndarray) -> np.ndarray:
        """``(m, 4)`` decision values of feature vectors."""
        if self.svm is None:
            raise RuntimeError("PlaceSVM: predict before fit")
        return svm_scores(self.svm, kernel_matrix(self.kernel, np.atleast_2d(x), self.x_train, self.params))

    def scores_images(self, images) -> np.ndarray:
        """``(m, 4)`` decision values of ``(rgb, valid)`` images."""
        return self.scores_vectors(featurise(self.feature, images))


    def get_state(self) -> dict[str, Any]:
        return {"feature": self.feature.get_state(), "x_train": self.x_train, "params": dict(self.params),
                "svm": self.svm, "centre": list(self.centre)}

    def set_state(self, state: dict[str, Any]) -> None:
        self.feature.set_state(state["feature"])
        self.x_train = state["x_train"]
        self.params = {k: float(v) for k, v in state["params"].items()}
        self.svm = state["svm"]
        self.centre = tuple(float(v) for v in state["centre"])
