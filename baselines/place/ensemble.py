"""Combinations of place classifiers (thesis 6.6): non-learning votes over base SVMs
(majority 6.6.18, weighted majority 6.6.19, median of the scores) and kernel combination
``K_all = sum_i w_i K_i`` (6.6.14) with the weightings of eqs. 6.6.15-6.6.17.

Weights come from each member's cross-validated accuracy on the training images (folds over
the original images, so augmented copies of a held-out image never train its fold; the
bag-of-words vocabularies are learnt once on all training images).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from omnideep.baselines.place.features import PlaceFeature
from omnideep.baselines.place.svm import (
    PlaceImageBaseline,
    expand,
    featurise,
    fit_kernel_svm,
    kernel_matrix,
    kernel_params,
    svm_scores,
)

__all__ = ["COMBINATIONS", "kernel_weights", "vote", "PlaceEnsemble"]

#: Combination rules: votes over members, or one SVM on a weighted sum of their kernels.
COMBINATIONS = ("majority", "weighted_majority", "median", "kernel_6.6.15", "kernel_6.6.16", "kernel_6.6.17")


def kernel_weights(accuracy: np.ndarray, rule: str) -> np.ndarray:
    """Member weights from their cross-validated accuracies.

    ``6.6.15``: ``acc_i / sum acc``; ``6.6.16``: ``(acc_i - delta) / sum (acc - delta)`` with
    ``delta`` the lowest accuracy (uniform if all are equal); ``6.6.17``:
    ``(acc_i / median acc)^4``.
    """
    acc = np.asarray(accuracy, np.float64)
    if rule == "6.6.15":
        return acc / acc.sum()
    if rule == "6.6.16":
        d = acc - acc.min()
        return d / d.sum() if d.sum() > 0 else np.full(len(acc), 1.0 / len(acc))
    if rule == "6.6.17":
        return (acc / np.median(acc)) ** 4
    raise ValueError(f"unknown kernel weighting {rule!r} (6.6.15, 6.6.16, 6.6.17)")


def vote(scores: list[np.ndarray], rule: str, weights: np.ndarray | None = None) -> np.ndarray:
    """Combined place ids ``(m,)`` from members' ``(m, 4)`` decision values.

    ``majority``: the most voted class (ties: the lowest id); ``weighted_majority``: votes
    weighted by ``weights``; ``median``: argmax of the per-class median score.
    """
    s = np.stack(scores)  # (members, m, classes)
    if rule == "median":
        return np.argmax(np.median(np.where(np.isfinite(s), s, -1e9), axis=0), axis=1)
    w = np.ones(len(scores)) if rule == "majority" else np.asarray(weights, np.float64)
    if rule not in ("majority", "weighted_majority"):
        raise ValueError(f"unknown vote {rule!r}")
    votes = np.zeros(s.shape[1:])
    winners = s.argmax(axis=2)
    for j in range(len(scores)):
        votes[np.arange(s.shape[1]), winners[j]] += w[j]
    return votes.argmax(axis=1)


def _split_member(spec: str) -> tuple[str, str]:
    if spec.count(":") != 1:
        raise ValueError(f"ensemble member {spec!r} must be 'feature:kernel'")
    feature, kernel = spec.split(":")
    return feature, kernel


class PlaceEnsemble(PlaceImageBaseline):
    """Several (feature, kernel) SVMs combined by a vote or a kernel combination.

    Args:
        members: ``"feature:kernel"`` strings (features of
            :data:`~omnideep.baselines.place.features.PLACE_FEATURES`).
        combination: one of :data:`COMBINATIONS`.
        c: SVM soft-margin constant.
        num_words: bag-of-words vocabulary size.
        augment: the 6.7 training augmentation.
        folds: cross-validation folds for the member accuracies.
        seed: vocabulary and fold seed.
    """

    task: ClassVar[str] = "place"
    method: ClassVar[str] = "ensemble"
    default_members: ClassVar[tuple[str, ...]] = ("phow_gray_bow:exp_chi2", "dsift_bow:exp_chi2", "hog3x3_bow:rbf", "gist:rbf")
    default_combination: ClassVar[str] = "kernel_6.6.15"

    def __init__(
        self,
        *,
        members: list[str] | None = None,
        combination: str | None = None,
        c: float = 1.0,
        num_words: int = 200,
        augment: bool = True,
        folds: int = 3,
        seed: int = 0,
    ) -> None:
        self.members = list(members or self.default_members)
        self.combination = combination or self.default_combination
        if self.combination not in COMBINATIONS:
            raise ValueError(f"unknown combination {self.combination!r} (known: {list(COMBINATIONS)})")
        if len(self.members) < 2:
            raise ValueError(f"an ensemble needs at least two members, got {self.members}")
        self.specs = [_split_member(m) for m in self.members]
        self.c, self.num_words, self.augment = float(c), int(num_words), bool(augment)
        self.folds, self.seed = int(folds), int(seed)
        self.features = [PlaceFeature(f, num_words=num_words, seed=seed) for f, _ in self.specs]
        self.x_train: list[np.ndarray] = []
        self.params: list[dict[str, float]] = []
        self.accuracy = np.zeros(len(self.members))
        self.weights = np.ones(len(self.members))
        self.svms: list[Any] = []
        self.centre: tuple[float, float] = (0.0, 0.0)

    @property
    def is_kernel_combination(self) -> bool:
        return self.combination.startswith("kernel_")

    def config(self) -> dict[str, Any]:
        return {"members": list(self.members), "combination": self.combination, "c": self.c,
                "num_words": self.num_words, "augment": self.augment, "folds": self.folds, "seed": self.seed}

    def _kernels(self, xs: list[np.ndarray], ys: list[np.ndarray]) -> list[np.ndarray]:
        return [kernel_matrix(k, x, y, p) for (_, k), x, y, p in zip(self.specs, xs, ys, self.params, strict=True)]

    def _cv_accuracy(self, grams: list[np.ndarray], y: np.ndarray, source: np.ndarray) -> np.ndarray:
        rng = np.random.default_rng(self.seed)
        originals = np.unique(source)
        fold_of = dict(zip(rng.permutation(originals), np.arange(len(originals)) % self.folds, strict=True))
        fold = np.array([fold_of[s] for s in source])
        is_original = np.r_[True, source[1:] != source[:-1]]
        acc = np.zeros(len(grams))
        for j, g in enumerate(grams):
            correct = total = 0
            for f in range(self.folds):
                tr, te = fold != f, (fold == f) & is_original
                if len(np.unique(y[tr])) < 2 or not te.any():
                    continue
                svm = fit_kernel_svm(g[np.ix_(tr, tr)], y[tr], c=self.c)
                correct += int((svm_scores(svm, g[np.ix_(te, tr)]).argmax(axis=1) == y[te]).sum())
                total += int(te.sum())
            acc[j] = correct / total if total else 1.0
        return acc

    def fit_images(self, images, labels, centre: tuple[float, float]) -> None:
        """Fit on ``(rgb, valid)`` images and place ids (see the module docstring)."""
        self.centre = (float(centre[0]), float(centre[1]))
        train, y, source = expand(images, labels, self.centre, self.augment)
        self.x_train = [featurise(f.fit(train), train) for f in self.features]
        self.params = [kernel_params(k, x) for (_, k), x in zip(self.specs, self.x_train, strict=True)]
        grams = self._kernels(self.x_train, self.x_train)
        self.accuracy = self._cv_accuracy(grams, y, source)
        if self.is_kernel_combination:
            self.weights = kernel_weights(self.accuracy, self.combination.split("_", 1)[1])
            self.svms = [fit_kernel_svm(sum(w * g for w, g in zip(self.weights, grams, strict=True)), y, c=self.c)]
        else:
            self.weights = kernel_weights(self.accuracy, "6.6.15")
            self.svms = [fit_kernel_svm(g, y, c=self.c) for g in grams]


    def predict_images(self, images) -> np.ndarray:
        """``(m,)`` place ids of ``(rgb, valid)`` images."""
        if not self.svms:
            raise RuntimeError("PlaceEnsemble: predict before fit")
        xs = [featurise(f, images) for f in self.features]
        grams = self._kernels(xs, self.x_train)
        if self.is_kernel_combination:
            k = sum(w * g for w, g in zip(self.weights, grams, strict=True))
            return svm_scores(self.svms[0], k).argmax(axis=1)
        return vote([svm_scores(s, g) for s, g in zip(self.svms, grams, strict=True)], self.combination, self.weights)

    def get_state(self) -> dict[str, Any]:
        return {
            "features": [f.get_state() for f in self.features],
            "x_train": list(self.x_train),
            "params": [dict(p) for p in self.params],
            "accuracy": self.accuracy,
            "weights": self.weights,
            "svms": list(self.svms),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        for f, s in zip(self.features, state["features"], strict=True):
            f.set_state(s)
        self.x_train = list(state["x_train"])
        self.params = [{k: float(v) for k, v in p.items()} for p in state["params"]]
        self.accuracy = np.asarray(state["accuracy"])
        self.weights = np.asarray(state["weights"])
        self.svms = list(state["svms"])


