"""Table 5.2 of the thesis by refitting: the layout cascade's stage-2 forest trained again
without each orientation feature group (HOG, floor/wall boundary, oriented lines, all three)
and scored on held-out frames.

Stage 1 and every feature are computed once with all groups (removing a stage-2 group does
not change stage 1 or the other groups' columns); each ablation refits the stage-2 random
forest on the remaining columns (:meth:`LayoutForest.column_groups`). Scores are pixel
accuracies from each superpixel's ground-truth pixel counts, as ``omnideep baseline eval``'s
``layout.pixel_accuracy`` counts them.

``python -m omnideep.baselines.layout.ablation --train /tmp/data/train --test /tmp/data/test
--json table52.json``
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Any

import numpy as np
from omnideep.baselines.layout.layout_forest import ORIENTATION_GROUPS, LayoutForest
from omnideep.baselines.semantic.forest_sweep import pixel_counts, superpixel_confusion

from omnideep.classes import LAYOUT

__all__ = ["ABLATIONS", "layout_test_set", "refit_ablation", "main"]

#: Table 5.2's rows: name -> stage-2 groups removed.
ABLATIONS: dict[str, tuple[str, ...]] = {
    "all features": (),
    "without HOG": ("hog",),
    "without wall/floor": ("boundary",),
    "without oriented lines": ("lines",),
    "without HOG, wall/floor, lines": ORIENTATION_GROUPS,
}


def layout_test_set(model: LayoutForest, data: Any, *, description: str = "layout test superpixels") -> tuple[np.ndarray, np.ndarray]:
    """Stage-2 features ``(N, F)`` of every superpixel of ``data`` and their ground-truth
    pixel counts ``(N, 3)`` (the model moved to ``data``'s camera first)."""
    from rich.progress import track

    model.use_camera(data.manifest)
    xs, counts = [], []
    for frame, targets in track(data, total=len(data), description=description):
        labels, num, x = model.stage2_features(frame)
        xs.append(x)
        counts.append(pixel_counts(labels, num, targets.layout, frame.omni_valid, 3))
    return np.concatenate(xs), np.concatenate(counts)


def refit_ablation(
    model: LayoutForest, x_train: np.ndarray, y_train: np.ndarray, x_test: np.ndarray, counts: np.ndarray,
    ablations: dict[str, tuple[str, ...]] = ABLATIONS, *, seeds: tuple[int, ...] | None = None, progress: Any = None,
) -> dict[str, dict[str, Any]]:
    """Per ablation: the stage-2 forest refitted without the named groups' columns (once per
    forest seed in ``seeds``, default the model's seed), its per-class recall and overall
    pixel accuracy on the test superpixels (means over the seeds; ``pixel_accuracy_std`` their
    spread, ``confusion`` summed over the seeds)."""
    from sklearn.ensemble import RandomForestClassifier

    say = progress or (lambda _msg: None)
    seeds = (model.seed,) if not seeds else tuple(int(v) for v in seeds)
    groups = model.column_groups()
    unknown = sorted({g for removed in ablations.values() for g in removed} - set(groups))
    if unknown:
        raise ValueError(f"ablation removes groups {unknown} the model does not have (has: {list(groups)})")
    out = {}
    for name, removed in ablations.items():
        cols = [c for g, cs in groups.items() if g not in removed for c in cs]
        total, accs, recalls = np.zeros((3, 3), np.int64), [], []
        for seed in seeds:
            args = {**model._forest_args(), "oob_score": False, "random_state": seed}
            forest = RandomForestClassifier(max_features=min(model.max_features, len(cols)), **args).fit(x_train[:, cols], y_train)
            proba = np.zeros((len(x_test), 3))
            proba[:, forest.classes_.astype(np.int64)] = forest.predict_proba(x_test[:, cols])
            m = superpixel_confusion(proba.argmax(axis=1), counts)
            total += m
            accs.append(float(np.trace(m) / max(m.sum(), 1)))
            recalls.append([m[c, c] / max(m[c].sum(), 1) for c in range(3)])
        recall = dict(zip(LAYOUT, (float(v) for v in np.mean(recalls, axis=0)), strict=True))
        out[name] = {"removed": list(removed), "columns": len(cols), "recall": recall, "seeds": list(seeds),
                     "pixel_accuracy": float(np.mean(accs)), "pixel_accuracy_std": float(np.std(accs)),
                     "pixel_accuracy_per_seed": accs, "confusion": total.tolist()}
        say(f"{name}: {out[name]['pixel_accuracy']:.3f} +- {out[name]['pixel_accuracy_std']:.3f} "
            f"({', '.join(f'{k} {v:.2f}' for k, v in recall.items())})")
    return out


def main(argv: list[str] | None = None) -> int:
    from omnideep.data.labelled import LabelledDataset
    from omnideep.io import atomic_write_text

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--train", type=Path, required=True)
    parser.add_argument("--test", type=Path, nargs="+", required=True)
    parser.add_argument("--train-frames", type=int, default=256)
    parser.add_argument("--test-frames", type=int, default=128)
    parser.add_argument("--n-estimators", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0, help="seed of stage 1 and the features")
    parser.add_argument("--forest-seeds", type=int, nargs="+", default=[0], help="stage-2 forest seeds (rows are means)")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args(argv)

    train = LabelledDataset(args.train, "groundtruth", max_frames=args.train_frames)
    model = LayoutForest(n_estimators=args.n_estimators, importance=False, seed=args.seed)
    x, y = model.stage2_training_set(train)
    print(f"{len(x)} training superpixels, {x.shape[1]} stage-2 columns")
    result: dict[str, Any] = {"train": str(args.train), "train_frames": len(train), "train_superpixels": int(len(x)),
                              "n_estimators": args.n_estimators, "forest_seeds": list(args.forest_seeds), "splits": {}}
    for root in args.test:
        data = LabelledDataset(root, "groundtruth", max_frames=args.test_frames)
        xt, counts = layout_test_set(model, data, description=f"{root.name} superpixels")
        print(f"{root.name}: {len(data)} frames")
        result["splits"][root.name] = {"frames": len(data), "rows": refit_ablation(model, x, y, xt, counts, seeds=tuple(args.forest_seeds), progress=print)}
        atomic_write_text(args.json, json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
