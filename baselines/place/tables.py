"""Tables 6.1-6.4 of the thesis on a generated dataset: the protocol of 6.7 with every
feature's vectors computed once per image and augmentation.

``python -m omnideep.baselines.place.tables --data DIR [--stride 4] [--per-class 24]
[--repeats 5] [--checkpoint CKPT] [--forest] --json OUT``: a balanced subset of every ``stride``-th frame, five 50/50
hold-outs, training images augmented (6 x, :func:`~omnideep.baselines.place.augment.augment_omni`);
per feature the thesis's best kernel (table 6.1) and the linear kernel (6.2); for four
member sets the majority / weighted-majority / median votes (6.3) and the kernel combinations
with the weights of eqs. 6.6.15-6.6.17 (6.4); with ``--checkpoint`` the pooled features of a
trained network (table 6.5, :mod:`~omnideep.baselines.place.cnn_features`), and with
``--forest`` a random forest on every feature besides the SVMs. Bag-of-words vocabularies are learnt on each
repeat's training images only. The numbers equal those of
:func:`~omnideep.baselines.place.protocol.holdout_protocol` with the corresponding
:class:`PlaceSVM` / :class:`PlaceEnsemble` (same functions), without recomputing features.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from omnideep.baselines.features.bow import BagOfWords
from omnideep.baselines.place.augment import augment_omni
from omnideep.baselines.place.cnn_features import (
    CnnFeature,
    fit_place_classifier,
    place_classifier_scores,
)
from omnideep.baselines.place.ensemble import PlaceEnsemble, kernel_weights, vote
from omnideep.baselines.place.features import PlaceFeature
from omnideep.baselines.place.protocol import balanced_subset
from omnideep.baselines.place.svm import fit_kernel_svm, kernel_matrix, kernel_params, svm_scores

from omnideep.classes import PLACE

__all__ = ["BEST_KERNEL", "MEMBER_SETS", "protocol_tables", "main"]

#: Table 6.1's best kernel per feature.
BEST_KERNEL = {
    "phow_gray_bow": "exp_chi2", "phow_rgb_bow": "exp_chi2", "phow_hsv_bow": "exp_chi2",
    "dsift_bow": "exp_chi2", "hog3x3_bow": "rbf", "hog2x2_bow": "exp_chi2", "gist": "rbf",
    "lbp_riu": "rbf", "lbp_hf": "rbf", "ssim_bow": "rbf", "colour_rgb": "exp_chi2", "colour_hsv": "exp_chi2",
    "colour_lab": "exp_chi2",
}
#: Member sets of tables 6.3 / 6.4 (NL1/KC1, NL3/KC3, NL4/KC4, NL5/KC5 with SSIM).
MEMBER_SETS = {
    "NL1/KC1": ("phow_gray_bow", "dsift_bow"),
    "NL3/KC3": ("phow_gray_bow", "dsift_bow", "hog3x3_bow", "gist"),
    "NL4/KC4": ("phow_gray_bow", "dsift_bow", "hog3x3_bow", "gist", "lbp_riu"),
    "NL5/KC5": ("phow_gray_bow", "dsift_bow", "hog3x3_bow", "gist", "lbp_riu", "ssim_bow"),
}


def _per_class(pred: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    return {PLACE[c]: float((pred[truth == c] == c).mean()) for c in np.unique(truth)}


def protocol_tables(
    images: list[tuple[np.ndarray, np.ndarray]],
    labels: np.ndarray,
    centre: tuple[float, float],
    *,
    features: tuple[str, ...],
    repeats: int = 5,
    num_words: int = 200,
    seed: int = 0,
    progress: Any = None,
    learned: dict[str, Callable[[list[tuple[np.ndarray, np.ndarray]]], np.ndarray]] | None = None,
    forest: bool = False,
) -> dict[str, Any]:
    """Per-configuration mean per-class and overall accuracy over ``repeats`` hold-outs.

    Args:
        images: ``(rgb, valid)`` of a balanced set; ``labels`` their place ids.
        centre: mirror centre for the augmentation rotations.
        features: names of :data:`~omnideep.baselines.place.features.PLACE_FEATURES`.
        progress: optional ``callable(str)`` for status lines.
        learned: extra global features (table 6.5): name -> a function of a list of ``(rgb,
            valid)`` images giving their ``(n, d)`` vectors (e.g.
            :meth:`~omnideep.baselines.place.cnn_features.CnnFeature.transform_batch`); scored
            with the RBF and linear kernels.
        forest: also score every feature with a random forest (100 trees), key ``name:random_forest``.

    Returns:
        ``{"results": {config: {"per_class", "overall", "overall_std"}}, "feature_s_per_image": {...}}``.
    """
    say = progress or (lambda _msg: None)
    aug = [augment_omni(rgb, v, centre) for rgb, v in images]
    n_aug = len(aug[0])
    cache, timing = {}, {}
    for name in features:
        pf = PlaceFeature(name, num_words=num_words)
        start = time.perf_counter()
        fn = pf.local if pf.bow is not None else pf.transform
        cache[name] = [[fn(r, v) for r, v in a] for a in aug]
        timing[name] = (time.perf_counter() - start) / (len(aug) * n_aug)
        say(f"{name}: {timing[name] * 1000:.0f} ms per image")
    learned = dict(learned or {})
    for name, fn in learned.items():
        start = time.perf_counter()
        cache[name] = [list(fn(a)) for a in aug]
        timing[name] = (time.perf_counter() - start) / (len(aug) * n_aug)
        say(f"{name}: {timing[name] * 1000:.0f} ms per image")
    rng = np.random.default_rng(seed + 1)
    runs: dict[str, list[dict[str, float]]] = {}
    for rep in range(repeats):
        tr, te = [], []
        for c in np.unique(labels):
            idx = rng.permutation(np.flatnonzero(labels == c))
            tr += list(idx[: len(idx) // 2])
            te += list(idx[len(idx) // 2 :])
        y_tr, y_te = np.repeat(labels[tr], n_aug), labels[te]
        source = np.repeat(np.arange(len(tr)), n_aug)
        grams, tests, scores = {}, {}, {}
        for name in tuple(features) + tuple(learned):
            if name not in learned and PlaceFeature(name).bow is not None:
                bow = BagOfWords(num_words, seed=seed + rep).fit([d for i in tr for d, _ in cache[name][i]])
                shape = images[0][1].shape
                x_tr = np.stack([bow.encode(*cache[name][i][a], shape) for i in tr for a in range(n_aug)])
                x_te = np.stack([bow.encode(*cache[name][i][0], shape) for i in te])
            else:
                x_tr = np.stack([cache[name][i][a] for i in tr for a in range(n_aug)])
                x_te = np.stack([cache[name][i][0] for i in te])
            best = BEST_KERNEL.get(name, "rbf")
            if forest:
                fitted = fit_place_classifier("random_forest", x_tr, y_tr, seed=seed + rep)
                runs.setdefault(f"{name}:random_forest", []).append(_per_class(place_classifier_scores(fitted, x_te).argmax(1), y_te))
            for kind in dict.fromkeys((best, "linear")):
                p = kernel_params(kind, x_tr)
                g, k_te = kernel_matrix(kind, x_tr, x_tr, p), kernel_matrix(kind, x_te, x_tr, p)
                s = svm_scores(fit_kernel_svm(g, y_tr), k_te)
                runs.setdefault(f"{name}:{kind}", []).append(_per_class(s.argmax(1), y_te))
                if kind == best:
                    grams[name], tests[name], scores[name] = g, k_te, s
        cv = PlaceEnsemble(members=["gist:rbf", "lbp_riu:rbf"], folds=3, seed=seed + rep)
        for combo, members in MEMBER_SETS.items():
            if not all(m in features for m in members):
                continue
            acc = cv._cv_accuracy([grams[m] for m in members], y_tr, source)
            member_scores = [scores[m] for m in members]
            runs.setdefault(f"{combo} majority", []).append(_per_class(vote(member_scores, "majority"), y_te))
            runs.setdefault(f"{combo} weighted_majority", []).append(
                _per_class(vote(member_scores, "weighted_majority", kernel_weights(acc, "6.6.15")), y_te))
            runs.setdefault(f"{combo} median", []).append(_per_class(vote(member_scores, "median"), y_te))
            for rule in ("6.6.15", "6.6.16", "6.6.17"):
                w = kernel_weights(acc, rule)
                svm = fit_kernel_svm(sum(wi * grams[m] for wi, m in zip(w, members, strict=True)), y_tr)
                k = sum(wi * tests[m] for wi, m in zip(w, members, strict=True))
                runs.setdefault(f"{combo} kernel {rule}", []).append(_per_class(svm_scores(svm, k).argmax(1), y_te))
        say(f"repeat {rep + 1}/{repeats} done")
    results = {}
    for key, rs in runs.items():
        overall = [float(np.mean(list(r.values()))) for r in rs]
        results[key] = {"per_class": {n: float(np.mean([r[n] for r in rs])) for n in rs[0]},
                        "overall": float(np.mean(overall)), "overall_std": float(np.std(overall))}
    return {"results": results, "feature_s_per_image": timing}


def main(argv: list[str] | None = None) -> int:
    from omnideep.data.labelled import LabelledDataset
    from omnideep.io import atomic_write_text

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", type=Path, required=True)
    parser.add_argument("--stride", type=int, default=4, help="use every n-th frame")
    parser.add_argument("--per-class", type=int, default=24)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--features", nargs="+", default=[f for f in BEST_KERNEL if f not in ("phow_rgb_bow", "phow_hsv_bow")])
    parser.add_argument("--checkpoint", type=Path, help="add the pooled CNN features of this PerceptionModule checkpoint (table 6.5)")
    parser.add_argument("--forest", action="store_true", help="also score every feature with a random forest")
    parser.add_argument("--json", type=Path, required=True)
    args = parser.parse_args(argv)
    data = LabelledDataset(args.data, "groundtruth")
    images, labels = [], []
    for k, (frame, _) in enumerate(data):
        if k % args.stride == 0:
            images.append((frame.omni_rgb, np.asarray(frame.omni_valid, bool)))
            labels.append(int(frame.place))
    labels = np.asarray(labels)
    keep = balanced_subset(labels, per_class=args.per_class, seed=0)
    cam = data.manifest["camera"]
    learned = {"cnn": CnnFeature(args.checkpoint, camera=cam).transform_batch} if args.checkpoint else None
    out = protocol_tables([images[i] for i in keep], labels[keep], (float(cam["cx"]), float(cam["cy"])),
                          features=tuple(args.features), repeats=args.repeats, progress=print,
                          learned=learned, forest=args.forest)
    out.update({"data": str(args.data), "stride": args.stride, "images": int(len(keep)), "repeats": args.repeats,
                "checkpoint": None if args.checkpoint is None else str(args.checkpoint)})
    atomic_write_text(args.json, json.dumps(out, indent=1) + "\n")
    for key, r in sorted(out["results"].items(), key=lambda kv: -kv[1]["overall"]):
        print(f"{key:34s} {r['overall']:.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
