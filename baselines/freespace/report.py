"""The measurements of docs/baselines-freespace.md in one pass (tables 2.1, 2.2, 3.1, 3.2).

:func:`freespace_report` fits the ensemble of experts once, then runs it along the
evaluation sequences once and scores every output with its own
:class:`omnideep.evaluation.Scorer`: the five experts and four combiners (table 2.1), the
fuzzy classifiers with their conflict / ignorance rejection (table 3.1) and the joint
conflict x ignorance rejection of the pixel-wise and watershed-region ensembles (table 3.2).
The online self-supervised method (table 2.2) runs in a second pass, with the error of every
candidate it validated. Every method here is exactly what ``omnideep baseline fit/eval``
runs; this only shares the expensive per-frame work between the outputs.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from rich.progress import Progress

from omnideep.classes import IGNORE
from omnideep.data.labelled import LabelledDataset, groundtruth_targets
from omnideep.evaluation import Scorer
from omnideep.fuzzy.rejection import joint_error_at_rejection

from ..uncertainty.fuzzy import preference_of
from .ensemble import COMBINERS, EXPERTS, EnsembleConfig, ExpertEnsemble
from .methods import freespace_outputs
from .online import OnlineSelection

__all__ = ["FUZZY_VARIANTS", "joint_rejection_table", "freespace_report", "score_ensemble"]

#: Table 3.1 / 3.2 variants: name -> (classifier, ignorance taken from).
FUZZY_VARIANTS: dict[str, tuple[str, str | None]] = {
    "C_hs": ("hs", None),
    "C_hs,J_ws": ("hs", "watershed"),
    "C_rg": ("region_growing", None),
    "C_rg,J_ws": ("region_growing", "watershed"),
    "C_ws": ("watershed", None),
    "C_gc": ("graph", None),
    "pixel": ("pixel", None),
}
_RATES = (0.0, 0.1, 0.2)


def joint_rejection_table(errors: np.ndarray, conflict: np.ndarray, ignorance: np.ndarray,
                          rates: tuple[float, ...] = _RATES) -> dict[str, dict[str, float]]:
    """Table 3.2: the error on the samples left after rejecting the fraction ``c`` with the
    highest conflict and the fraction ``i`` with the highest ignorance (``"conflict c"`` ->
    ``"ignorance i"`` -> error). Ties at a threshold are rejected fractionally
    (:func:`omnideep.fuzzy.rejection.acceptance`), so a margin (``c`` or ``i`` = 0) is exactly
    the :class:`~omnideep.evaluation.Scorer` curve of the other score on the same samples."""
    joint = joint_error_at_rejection(errors, conflict, ignorance, rates, rates)
    return {f"conflict {c:g}": {f"ignorance {i:g}": joint[(float(c), float(i))] for i in rates} for c in rates}


def _summary(result: dict[str, Any]) -> dict[str, Any]:
    free = result["freespace"]
    rej = result["rejection"]
    out = {"fpr": free["fpr"], "tpr": free["tpr"], "error": free["error"], "auc": free.get("auc")}
    if "roc" in free:  # the operating point at the thesis's FPR scale (table 2.1: 0.02-0.09)
        fpr, tpr = np.asarray(free["roc"]["fpr"]), np.asarray(free["roc"]["tpr"])
        out["tpr_at_fpr"] = {f"{f:g}": float(tpr[fpr <= f].max()) for f in (0.01, 0.03, 0.05, 0.1)}
    if "by" in rej:
        out["rejection"] = {k: {r: v for r, v in curve.items() if r.startswith("error_at")} for k, curve in rej["by"].items()
                            if k in ("conflict", "ignorance")}
    return out


def freespace_report(
    train: Path,
    evaluations: dict[str, Path],
    *,
    label_source: str = "groundtruth",
    max_train: int | None = 256,
    max_frames: int | None = 256,
    config: dict[str, Any] | None = None,
    online: bool = True,
    ensemble_outputs: bool = True,
    samples_per_frame: int = 4096,
    save_model: Path | None = None,
) -> dict[str, Any]:
    """Fit once on ``train`` and score every free-space output on each evaluation split.

    Args:
        train: training dataset folder.
        evaluations: split name -> dataset folder.
        label_source: training targets (``groundtruth``, ``rangecam``, ``omnidepth``).
        max_train, max_frames: frames used for training / per evaluation split.
        config: :class:`EnsembleConfig` overrides.
        online: also run the online self-supervised method.
        ensemble_outputs: fit and score the ensemble (``False``: the online method only).
        samples_per_frame: pixels per frame kept for the joint rejection table.
        save_model: also save the fitted ensemble here as a ``stacked`` model (for
            ``omnideep baseline figure`` / ``eval``).

    Returns:
        A JSON-ready dict: ``fit`` and, per split, ``methods`` (FPR/TPR/error/ms per frame
        of every ensemble output and ``online``), ``fuzzy`` (error under rejection of every
        table 3.1 variant), ``joint`` (table 3.2) and ``online_candidates``.
    """
    data = LabelledDataset(train, label_source, max_frames=max_train)
    ensemble = ExpertEnsemble(EnsembleConfig.from_dict(config or {}))
    fit: dict[str, Any] = {"label_source": label_source, "train": str(train), "max_train": max_train}
    if ensemble_outputs:
        start = time.perf_counter()
        fit.update(ensemble.fit(data.sequences(), data.manifest, total=len(data)))
        fit["seconds"] = round(time.perf_counter() - start, 1)
        if save_model is not None:
            from ..interface import save_baseline
            from .methods import StackedBaseline

            model = StackedBaseline()
            model.ensemble = ensemble
            save_baseline(model, save_model, data={"path": str(train), "split": data.manifest.get("split"),
                                                   "label_source": label_source, "max_frames": max_train,
                                                   "camera": data.manifest.get("camera")})
    report: dict[str, Any] = {"fit": fit, "splits": {}}
    for split, root in evaluations.items():
        dataset = LabelledDataset(root, "groundtruth", max_frames=max_frames)
        if not ensemble_outputs:
            online_result, candidates = _online(data, dataset, split)
            report["splits"][split] = {"methods": {"online": online_result}, "online_candidates": candidates}
            continue
        entry = score_ensemble(ensemble, dataset, split, samples_per_frame=samples_per_frame)
        if online:
            entry["methods"]["online"], entry["online_candidates"] = _online(data, dataset, split)
        report["splits"][split] = entry
    return report


def _largest_tie(scores: np.ndarray) -> float:
    """The share of the samples holding the most frequent score value."""
    _, counts = np.unique(scores, return_counts=True)
    return float(counts.max() / scores.size)


def score_ensemble(ensemble: ExpertEnsemble, dataset: LabelledDataset, split: str = "eval", *,
                   samples_per_frame: int = 4096) -> dict[str, Any]:
    """Run a fitted ensemble along ``dataset``'s sequences and score every output.

    The joint table (3.2) is computed from the very pixels the rejection curves of the
    :class:`~omnideep.evaluation.Scorer` sample (same seed, same per-frame draw), so its
    margins are those curves.

    Returns:
        ``frames``, ``methods`` (table 2.1), ``fuzzy`` (table 3.1), ``joint`` (table 3.2),
        ``ties`` (per joint table, the share of samples in the largest tie group of conflict and
        of ignorance: beyond that rejection fraction a score no longer ranks, and the
        fractional tie rule of :func:`omnideep.fuzzy.rejection.acceptance` applies) and
        ``camera_changed``.
    """
    trained_camera = (ensemble.camera, ensemble.camera_height)
    ensemble.use_camera(dataset.manifest)  # a split may have another camera (shift: 320 x 320)
    outputs = (*EXPERTS, *COMBINERS)
    scorers = {name: Scorer.for_dataset(dataset, ["freespace"], rejection_samples=samples_per_frame, seed=0)
               for name in (*outputs, *FUZZY_VARIANTS)}
    rng = np.random.default_rng(0)  # the Scorer's draw (Scorer._update_rejection), pixel for pixel
    joint: dict[str, list[np.ndarray]] = {k: [] for k in ("pixel_err", "pixel_I", "pixel_J", "ws_err", "ws_I", "ws_J")}
    step_ms, fuzzy_ms = [], []
    with Progress(transient=True) as progress:
        bar = progress.add_task(f"ensemble on {split}", total=len(dataset))
        for sequence in dataset.sequences():
            ensemble.reset()
            for frame, _ in sequence:
                t0 = time.perf_counter()
                out = ensemble.step(frame)
                step_ms.append((time.perf_counter() - t0) * 1000)
                for name in outputs:
                    scorers[name].update(frame, freespace_outputs(out.prob[name], out.valid))
                t0 = time.perf_counter()
                structures = {c: preference_of(out, c) for c in ("hs", "region_growing", "watershed", "graph", "pixel")}
                fuzzy_ms.append((time.perf_counter() - t0) * 1000 / len(structures))
                decisions = {c: (ps.prefers_i() & out.valid).astype(np.uint8) for c, ps in structures.items()}
                for name, (cls, ign_from) in FUZZY_VARIANTS.items():
                    ps = structures[cls]
                    ignorance = structures[ign_from].ignorance if ign_from else ps.ignorance
                    scorers[name].update(frame, {"freespace": decisions[cls], "conflict": ps.conflict, "ignorance": ignorance})
                gt = groundtruth_targets(frame).freespace.ravel()
                idx = np.flatnonzero(np.asarray(frame.omni_valid, bool).ravel() & (gt != IGNORE))
                if idx.size == 0:
                    progress.advance(bar)
                    continue
                if idx.size > samples_per_frame:
                    idx = rng.choice(idx, samples_per_frame, replace=False)
                for key, cls in (("pixel", "pixel"), ("ws", "watershed")):
                    ps = structures[cls]
                    joint[f"{key}_err"].append(decisions[cls].ravel()[idx] != gt[idx])
                    joint[f"{key}_I"].append(ps.conflict.ravel()[idx])
                    joint[f"{key}_J"].append(ps.ignorance.ravel()[idx])
                progress.advance(bar)
    ms = float(np.median(step_ms))
    methods = {name: {**_summary(scorers[name].result()), "ms_per_frame": ms} for name in outputs}
    fuzzy = {name: {**_summary(scorers[name].result()), "ms_per_frame": ms + float(np.median(fuzzy_ms))}
             for name in FUZZY_VARIANTS}
    cat = {k: np.concatenate(v) for k, v in joint.items()}
    tables, ties = {}, {}
    for table, key in (("pixel-wise", "pixel"), ("region-wise", "ws")):
        tables[table] = joint_rejection_table(cat[f"{key}_err"], cat[f"{key}_I"], cat[f"{key}_J"])
        ties[table] = {"conflict": _largest_tie(cat[f"{key}_I"]), "ignorance": _largest_tie(cat[f"{key}_J"])}
    return {"frames": len(step_ms), "methods": methods, "fuzzy": fuzzy, "joint": tables, "ties": ties,
            "camera_changed": (ensemble.camera, ensemble.camera_height) != trained_camera}


def _online(train: LabelledDataset, dataset: LabelledDataset, split: str) -> tuple[dict[str, Any], dict[str, Any]]:
    """The online method on ``dataset``; and every candidate alone (trained on each frame's
    frontal labels, applied to the whole view: table 2.2's rows), with its mean validation
    error ``f`` and how often the selection chose it."""
    from .online import CANDIDATES

    model = OnlineSelection()
    model.fit(dataset)  # the rig of the evaluated data: its range camera labels the frames
    scorer = Scorer.for_dataset(dataset, ["freespace"])
    single = {name: Scorer.for_dataset(dataset, ["freespace"]) for name in CANDIDATES}
    times: list[float] = []
    errors: dict[str, list[float]] = {}
    chosen: dict[str, int] = {}
    with Progress(transient=True) as progress:
        bar = progress.add_task(f"online on {split}", total=len(dataset))
        for sequence in dataset.sequences():
            model.reset()
            for k, (frame, _) in enumerate(sequence):
                t0 = time.perf_counter()
                ctx = model.context(np.asarray(frame.omni_rgb))
                frontal = model.frontal_labels(frame)
                floor = model.select_and_segment(ctx, frontal)
                times.append((time.perf_counter() - t0) * 1000)
                scorer.update(frame, freespace_outputs(floor.astype(np.float32), ctx["valid"]))
                if k % model.settings["reselect_every"] == 0 and model.errors:
                    for name, e in model.errors.items():
                        errors.setdefault(name, []).append(e)
                    chosen[model.selected] = chosen.get(model.selected, 0) + 1
                labels = model.last_labels if model.last_labels is not None else np.where(ctx["valid"], frontal, IGNORE)
                for name in CANDIDATES:
                    alone = model.apply(name, ctx, labels)
                    single[name].update(frame, freespace_outputs(alone.astype(np.float32), ctx["valid"]))
                progress.advance(bar)
    result = {**_summary(scorer.result()), "ms_per_frame": float(np.median(times))}
    candidates = {
        name: {**_summary(single[name].result()), "mean_f": float(np.mean(errors.get(name, [np.nan]))),
               "selected": chosen.get(name, 0)}
        for name in CANDIDATES
    }
    return result, candidates
