"""The evaluation protocol of thesis 6.7: balanced classes, a 50/50 hold-out repeated five
times, training images augmented with rotations and flips, accuracy per class and overall
(the mean of the per-class accuracies, which equals the plain accuracy on balanced sets)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from omnideep.classes import PLACE

__all__ = ["balanced_subset", "holdout_protocol"]


def balanced_subset(labels: np.ndarray, *, per_class: int | None = None, seed: int = 0) -> np.ndarray:
    """Indices with the same number of images of every class present (the smallest class's
    count, or ``per_class`` if smaller), drawn without replacement."""
    labels = np.asarray(labels)
    rng = np.random.default_rng(seed)
    classes = np.unique(labels)
    n = min(int((labels == c).sum()) for c in classes)
    if per_class is not None:
        n = min(n, int(per_class))
    return np.sort(np.concatenate([rng.choice(np.flatnonzero(labels == c), n, replace=False) for c in classes]))


def holdout_protocol(
    images: list[tuple[np.ndarray, np.ndarray]],
    labels: np.ndarray,
    make_model: Callable[[], Any],
    centre: tuple[float, float],
    *,
    repeats: int = 5,
    train_fraction: float = 0.5,
    per_class: int | None = None,
    seed: int = 0,
) -> dict[str, Any]:
    """Repeated stratified hold-out of a place model.

    Args:
        images: ``(rgb, valid)`` omni images.
        labels: ``(n,)`` place ids.
        make_model: builds a fresh model with ``fit_images(images, labels, centre)`` and
            ``predict_images(images)`` (:class:`~omnideep.baselines.place.svm.PlaceSVM`,
            :class:`~omnideep.baselines.place.ensemble.PlaceEnsemble`).
        centre: mirror centre ``(cx, cy)`` for the rotations.
        repeats: hold-out repetitions (5 in the thesis).
        train_fraction: share of each class used for training.
        per_class: cap on images per class of the balanced set.

    Returns:
        ``{"per_class": {name: mean accuracy}, "overall": mean, "overall_std": std over repeats,
        "repeats": [...], "num_images": n}``.
    """
    labels = np.asarray(labels, np.int64)
    subset = balanced_subset(labels, per_class=per_class, seed=seed)
    classes = np.unique(labels[subset])
    rng = np.random.default_rng(seed + 1)
    runs = []
    for _ in range(repeats):
        train, test = [], []
        for c in classes:
            idx = rng.permutation(subset[labels[subset] == c])
            cut = int(round(train_fraction * len(idx)))
            train += list(idx[:cut])
            test += list(idx[cut:])
        model = make_model()
        model.fit_images([images[i] for i in train], labels[train], centre)
        pred = model.predict_images([images[i] for i in test])
        truth = labels[test]
        runs.append({PLACE[c]: float((pred[truth == c] == c).mean()) for c in classes})
    per_class = {name: float(np.mean([r[name] for r in runs])) for name in runs[0]}
    overall = [float(np.mean(list(r.values()))) for r in runs]
    return {
        "per_class": per_class,
        "overall": float(np.mean(overall)),
        "overall_std": float(np.std(overall)),
        "repeats": runs,
        "num_images": int(len(subset)),
    }
