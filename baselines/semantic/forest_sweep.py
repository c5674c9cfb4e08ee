"""Figures 4.9 and 4.10 of the thesis: pixel accuracy of the semantic superpixel forest against
the number of trees and against the number of predictors sampled per split.

Superpixel features are computed once per frame; every superpixel of an evaluation frame keeps
the pixel counts of each ground-truth class it covers, so the pixel accuracy of any forest is
``sum_s counts[s, pred_s] / sum counts`` (the same figure as ``omnideep baseline eval``'s
``semantic.pixel_accuracy``: pixels outside every superpixel are unlabelled predictions and
not counted there either). The tree sweep grows one forest and scores the prefixes of its
trees (a forest of ``T`` trees is its first ``T`` trees: sklearn seeds every tree
independently of how many follow).

``python -m omnideep.baselines.semantic.forest_sweep --train /tmp/data/train --eval
/tmp/data/test /tmp/data/shift --json sweep.json --figure sweep.png``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from omnideep.baselines.semantic.superpixel_forest import SemanticForest, collect_superpixels

from omnideep.classes import IGNORE

__all__ = ["pixel_counts", "superpixel_pixel_counts", "superpixel_confusion", "pixel_accuracy", "tree_prefix_accuracy", "predictor_sweep", "main"]


def pixel_counts(labels: np.ndarray, num: int, target: np.ndarray, valid: np.ndarray, num_classes: int) -> np.ndarray:
    """``(num, num_classes)`` int64: pixels of each ground-truth class in each superpixel
    (labelled pixels inside ``valid``; superpixel ids ``labels (H, W)``, ``-1`` outside all)."""
    target = np.asarray(target)
    inside = (labels >= 0) & (target != IGNORE) & np.asarray(valid, bool)
    counts = np.zeros((num, num_classes), np.int64)
    np.add.at(counts, (labels[inside], target[inside].astype(np.int64)), 1)
    return counts


def superpixel_pixel_counts(
    model: SemanticForest, data: Any, *, description: str = "evaluation superpixels"
) -> tuple[np.ndarray, np.ndarray]:
    """Features ``(N, F)`` of every superpixel of a dataset and its ground-truth pixel counts
    ``(N, num_classes)`` (:func:`pixel_counts`)."""
    from rich.progress import track

    xs, counts = [], []
    for frame, targets in track(data, total=len(data), description=description):
        labels, num, x = model.frame_features(frame)
        xs.append(x)
        counts.append(pixel_counts(labels, num, model.frame_target(frame, targets), frame.omni_valid, model.num_classes))
    return np.concatenate(xs), np.concatenate(counts)


def superpixel_confusion(pred: np.ndarray, counts: np.ndarray) -> np.ndarray:
    """Pixel confusion ``(C, C)`` (rows ground truth, columns prediction) of one predicted class
    per superpixel ``pred (N,)`` against pixel counts ``(N, C)``."""
    pred = np.asarray(pred, np.int64)
    if pred.shape != counts.shape[:1]:
        raise ValueError(f"need one prediction per superpixel: {pred.shape} for counts {counts.shape}")
    m = np.zeros((counts.shape[1], counts.shape[1]), np.int64)
    np.add.at(m.T, pred, counts)
    return m


def pixel_accuracy(proba: np.ndarray, counts: np.ndarray) -> float:
    """Pixel accuracy of superpixel posteriors ``(N, C)`` against pixel counts ``(N, C)``."""
    if proba.shape != counts.shape:
        raise ValueError(f"posteriors {proba.shape} and pixel counts {counts.shape} differ in shape")
    m = superpixel_confusion(proba.argmax(axis=1), counts)
    return float(np.trace(m) / max(m.sum(), 1))


def tree_prefix_accuracy(forest, x: np.ndarray, counts: np.ndarray, trees: list[int]) -> list[float]:
    """Pixel accuracy of the forests made of the first ``t`` trees of ``forest``, for each ``t``
    in ``trees`` (ascending, at most ``len(forest.estimators_)``)."""
    trees = sorted(int(t) for t in trees)
    if not trees or trees[0] < 1 or trees[-1] > len(forest.estimators_):
        raise ValueError(f"tree counts must lie in 1..{len(forest.estimators_)}, got {trees}")
    x = np.asarray(x, np.float32)
    total = np.zeros((len(x), counts.shape[1]))
    cols = forest.classes_.astype(np.int64)
    out, done = [], 0
    for t in trees:
        for tree in forest.estimators_[done:t]:
            total[:, cols] += tree.predict_proba(x)
        done = t
        out.append(pixel_accuracy(total, counts))
    return out


def _forest(n_estimators: int, max_features: int, seed: int):
    from sklearn.ensemble import RandomForestClassifier

    return RandomForestClassifier(n_estimators=n_estimators, max_features=max_features, bootstrap=True, n_jobs=1, random_state=seed)


def predictor_sweep(
    x: np.ndarray, y: np.ndarray, evals: dict[str, tuple[np.ndarray, np.ndarray]], predictors: list[int], *,
    n_estimators: int = 100, seed: int = 0, progress: Any = None,
) -> dict[str, list[float]]:
    """Pixel accuracy per evaluation set of forests with ``predictors[i]`` features per split."""
    say = progress or (lambda _msg: None)
    out: dict[str, list[float]] = {name: [] for name in evals}
    for m in predictors:
        forest = _forest(n_estimators, min(int(m), x.shape[1]), seed).fit(x, y)
        for name, (xe, ce) in evals.items():
            proba = np.zeros((len(xe), ce.shape[1]))
            proba[:, forest.classes_.astype(np.int64)] = forest.predict_proba(xe)
            out[name].append(pixel_accuracy(proba, ce))
        say(f"{m} predictors per split: " + ", ".join(f"{n} {v[-1]:.3f}" for n, v in out.items()))
    return out


def _figure(result: dict[str, Any], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), dpi=100)
    for name, acc in result["trees"]["accuracy"].items():
        axes[0].plot(result["trees"]["n_estimators"], acc, marker="o", label=name)
    axes[0].set_xscale("log")
    axes[0].set(xlabel="number of trees", ylabel="pixel accuracy", title=f"Fig. 4.9: {result['trees']['max_features']} predictors per split")
    for name, acc in result["predictors"]["accuracy"].items():
        axes[1].plot(result["predictors"]["max_features"], acc, marker="o", label=name)
    axes[1].set_xscale("log", base=2)
    axes[1].set(xlabel="predictors sampled per split", ylabel="pixel accuracy", title=f"Fig. 4.10: {result['predictors']['n_estimators']} trees")
    for ax in axes:
        ax.grid(alpha=0.3)
        ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    from omnideep.data.labelled import LabelledDataset
    from omnideep.io import atomic_write_text

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, required=True)
    parser.add_argument("--eval", type=Path, nargs="+", required=True, help="evaluation datasets (test, shift)")
    parser.add_argument("--train-frames", type=int, default=256)
    parser.add_argument("--eval-frames", type=int, default=128)
    parser.add_argument("--trees", type=int, nargs="+", default=[1, 2, 5, 10, 25, 50, 100, 200, 300, 500])
    parser.add_argument("--tree-predictors", type=int, default=4, help="predictors per split of the tree sweep (thesis: 4)")
    parser.add_argument("--predictors", type=int, nargs="+", default=[1, 2, 4, 8, 16, 32, 64])
    parser.add_argument("--predictor-trees", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, required=True)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args(argv)

    train = LabelledDataset(args.train, "groundtruth", max_frames=args.train_frames)
    model = SemanticForest(seed=args.seed)
    model.set_camera(train.manifest["camera"])
    x, y = collect_superpixels(model, train, description="train superpixels")
    evals = {}
    for root in args.eval:
        data = LabelledDataset(root, "groundtruth", max_frames=args.eval_frames)
        model.use_camera(data.manifest)
        evals[root.name] = superpixel_pixel_counts(model, data, description=f"{root.name} superpixels")
    print(f"{len(x)} training superpixels; " + ", ".join(f"{n}: {len(v[0])} superpixels" for n, v in evals.items()))
    forest = _forest(max(args.trees), args.tree_predictors, args.seed).fit(x, y)
    trees = sorted(args.trees)
    tree_acc = {name: tree_prefix_accuracy(forest, xe, ce, trees) for name, (xe, ce) in evals.items()}
    for name, acc in tree_acc.items():
        print(f"trees {name}: " + ", ".join(f"{t}:{a:.3f}" for t, a in zip(trees, acc, strict=True)))
    pred_acc = predictor_sweep(x, y, evals, args.predictors, n_estimators=args.predictor_trees, seed=args.seed, progress=print)
    result = {
        "train": str(args.train), "train_frames": len(train), "train_superpixels": int(len(x)),
        "eval_frames": {name: args.eval_frames for name in evals},
        "trees": {"n_estimators": trees, "max_features": args.tree_predictors, "accuracy": tree_acc},
        "predictors": {"max_features": list(args.predictors), "n_estimators": args.predictor_trees, "accuracy": pred_acc},
    }
    atomic_write_text(args.json, json.dumps(result, indent=1) + "\n")
    if args.figure is not None:
        _figure(result, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
