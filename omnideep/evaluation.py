"""Scoring perception outputs against a dataset's ground truth, one frame at a time.

One scorer for every method: the exported networks (``omnideep eval``), the classical
baselines (``omnideep baseline eval``) and the benchmark feed :class:`Scorer` the same
per-frame prediction dict (documented on :class:`omnideep.baselines.interface.Baseline`)
and get the same nested result, whose keys are dotted paths such as ``freespace.fpr`` or
``rejection.error_at_0.2`` (that last one is the key ``"error_at_0.2"`` inside
``"rejection"``).

Ground truth is the renderer's (:func:`omnideep.data.labelled.groundtruth_targets`), never a
self-supervised label. Free-space rates follow the thesis (a false positive is an obstacle
pixel called floor, :mod:`omnideep.metrics`). Rejection (tables 3.1 / 3.2) is scored on the
free-space decision of each valid pixel: the pixels with the highest rejection score are
withheld, and the error is measured on the rest. To bound memory, each frame contributes a
seeded random sample of its pixels to the rejection curves (``rejection_samples``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from omnideep.classes import IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.data.labelled import groundtruth_targets
from omnideep.frame import Frame
from omnideep.metrics import confusion, freespace_rates_from_confusion

__all__ = ["Scorer", "TASKS", "REJECTION_RATES", "REJECTION_SCORES", "HEADLINE", "headline"]

#: Tasks a scorer can score.
TASKS: tuple[str, ...] = ("freespace", "semantic", "layout", "place", "door")
#: Rejection rates of the thesis's tables 3.1 and 3.2.
REJECTION_RATES: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4)
#: Per-pixel rejection scores a prediction may carry (higher = less trustworthy), in the
#: order the headline ``rejection.error_at_*`` figures prefer them. ``confidence`` is
#: ``1 - max(P(floor), 1 - P(floor))`` from ``freespace_prob`` (the max-softmax baseline) and
#: ``entropy`` the binary entropy of ``freespace_prob`` (nats; with two classes it ranks pixels
#: exactly as max-softmax does, and ties are rejected fractionally, so their tables agree);
#: ``mc_dropout`` is a score the prediction carries (:mod:`omnideep.models.mc_dropout`:
#: predictive entropy over dropout samples).
REJECTION_SCORES: tuple[str, ...] = ("reject_score", "ignorance", "conflict", "confidence", "entropy", "mc_dropout")
_ROC_BINS = 200
#: The figures a one-line summary quotes (dotted paths; ``rejection.error_at_0.2`` is the key
#: ``"error_at_0.2"`` of ``"rejection"``).
HEADLINE: tuple[str, ...] = (
    "freespace.fpr",
    "freespace.tpr",
    "semantic.pixel_accuracy",
    "semantic.miou",
    "layout.pixel_accuracy",
    "place.accuracy",
    "door.ap",
    "rejection.error_at_0",
    "rejection.error_at_0.2",
)


def headline(result: dict[str, Any], keys: Sequence[str] = HEADLINE) -> str:
    """``key value`` pairs of the :data:`HEADLINE` figures present in a :meth:`Scorer.result`."""
    parts = []
    for path in keys:
        head, _, tail = path.partition(".")
        group = result.get(head)
        if not isinstance(group, dict):
            continue
        value = group.get(tail)
        parts.append(f"{path} {'-' if value is None else f'{value:.3f}'}")
    return "  ".join(parts)


def _iou_table(m: np.ndarray, names: Sequence[str]) -> dict[str, Any]:
    tp = np.diag(m).astype(np.float64)
    union = m.sum(0) + m.sum(1) - tp
    total = m.sum()
    iou = {n: (None if union[i] == 0 else float(tp[i] / union[i])) for i, n in enumerate(names)}
    present = [v for v in iou.values() if v is not None]
    return {
        "pixel_accuracy": None if total == 0 else float(tp.sum() / total),
        "miou": float(np.mean(present)) if present else None,
        "iou": iou,
        "confusion": m.astype(int).tolist(),
        "pixels": int(total),
    }


def _rejection_curve(errors: np.ndarray, scores: np.ndarray, rates: Sequence[float]) -> dict[str, Any]:
    from omnideep.fuzzy.rejection import aurc, error_at_rejection

    table = error_at_rejection(errors, scores, rates)
    return {**{f"error_at_{r:g}": float(table[r]) for r in rates}, "aurc": aurc(errors, scores)}


class Scorer:
    """Accumulates the metrics of per-frame predictions against ground truth.

    Args:
        tasks: which of :data:`TASKS` to score (a prediction must carry their keys).
        door_bins: panorama columns of the door outputs (``None``: taken from the first
            prediction).
        camera, camera_height: the dataset's omni camera, for the door-visibility check of
            :func:`omnideep.labels.doors.door_azimuth_targets` (both or neither).
        rejection_samples: pixels per frame sampled for the rejection curves.
        seed: seed of that sampling.
    """

    def __init__(
        self,
        tasks: Sequence[str] = TASKS,
        *,
        camera: Any = None,
        camera_height: float | None = None,
        rejection_samples: int = 4096,
        seed: int = 0,
    ) -> None:
        unknown = [t for t in tasks if t not in TASKS]
        if unknown:
            raise ValueError(f"unknown tasks {unknown} (known: {list(TASKS)})")
        self.tasks = tuple(tasks)
        self.camera, self.camera_height = camera, camera_height
        self.rejection_samples = rejection_samples
        self._rng = np.random.default_rng(seed)
        self.frames = 0
        self._free = np.zeros((2, 2), np.int64)
        self._roc = np.zeros((2, _ROC_BINS), np.int64)  # [gt obstacle/floor, P(floor) bin]
        self._semantic = np.zeros((3, 3), np.int64)
        self._layout = np.zeros((3, 3), np.int64)
        self._place = np.zeros((len(PLACE), len(PLACE)), np.int64)
        self._door_scores: list[np.ndarray] = []
        self._door_truth: list[np.ndarray] = []
        self._door_state = np.zeros((2, 2), np.int64)
        self._rej_errors: list[np.ndarray] = []
        self._rej_scores: dict[str, list[np.ndarray]] = {}

    @classmethod
    def for_dataset(cls, data: Any, tasks: Sequence[str] = TASKS, **kwargs: Any) -> Scorer:
        """A scorer with the camera of a :class:`~omnideep.data.labelled.LabelledDataset`'s rig
        (so that door targets skip doors hidden from the camera)."""
        from omnideep.sim.simulator import RigConfig

        rig = RigConfig.from_dict(data.manifest["config"]["rig"])
        return cls(tasks, camera=rig.camera, camera_height=rig.camera_height, **kwargs)

    @staticmethod
    def _get(pred: dict[str, Any], key: str, shape: tuple[int, ...] | None = None) -> np.ndarray:
        if key not in pred:
            raise ValueError(f"prediction has no {key!r} entry (has {sorted(pred)})")
        value = np.asarray(pred[key])
        if shape is not None and value.shape != shape:
            raise ValueError(f"prediction {key!r} has shape {value.shape}, expected {shape}")
        return value

    def update(self, frame: Frame, pred: dict[str, Any]) -> None:
        """Score one frame's prediction (see the module docstring for the keys)."""
        gt = groundtruth_targets(frame)
        hw = gt.semantic.shape
        valid = np.asarray(frame.omni_valid, bool)
        if "freespace" in self.tasks:
            free = self._get(pred, "freespace", hw)
            self._free += confusion(free, gt.freespace, 2, valid=valid)
            known = valid & (gt.freespace != IGNORE)
            prob = pred.get("freespace_prob")
            if prob is not None:
                prob = self._get(pred, "freespace_prob", hw)
                bins = np.clip((prob[known] * _ROC_BINS).astype(int), 0, _ROC_BINS - 1)
                np.add.at(self._roc, (gt.freespace[known].astype(int), bins), 1)
            self._update_rejection(pred, free, gt.freespace, known)
        if "semantic" in self.tasks:
            self._semantic += confusion(self._get(pred, "semantic", hw), gt.semantic, 3, valid=valid)
        if "layout" in self.tasks:
            self._layout += confusion(self._get(pred, "layout", hw), gt.layout, 3, valid=valid)
        if "place" in self.tasks:
            p = int(self._get(pred, "place"))
            self._place[int(frame.place), p] += 1
        if "door" in self.tasks:
            from omnideep.labels.doors import DOOR_CLOSED, DOOR_OPEN, door_azimuth_targets

            scores = self._get(pred, "door").astype(np.float64).ravel()
            presence, state = door_azimuth_targets(
                frame, len(scores), camera=self.camera, camera_height=self.camera_height
            )
            self._door_scores.append(scores)
            self._door_truth.append(presence)
            if "door_state" in pred:
                pred_state = self._get(pred, "door_state", scores.shape)
                on = state != IGNORE
                for t in (DOOR_CLOSED, DOOR_OPEN):
                    for q in (DOOR_CLOSED, DOOR_OPEN):
                        self._door_state[t, q] += int(np.sum(on & (state == t) & (pred_state == q)))
        self.frames += 1

    def _update_rejection(self, pred: dict[str, Any], free: np.ndarray, gt: np.ndarray, known: np.ndarray) -> None:
        idx = np.flatnonzero(known)
        if len(idx) == 0:
            return
        if len(idx) > self.rejection_samples:
            idx = self._rng.choice(idx, self.rejection_samples, replace=False)
        self._rej_errors.append(free.ravel()[idx] != gt.ravel()[idx])
        for key in REJECTION_SCORES:
            if key in ("confidence", "entropy"):
                if "freespace_prob" not in pred:
                    continue
                p = np.asarray(pred["freespace_prob"], np.float64).ravel()[idx]
                if key == "confidence":
                    score = 1.0 - np.maximum(p, 1.0 - p)
                else:
                    q = np.clip(p, 1e-12, 1.0 - 1e-12)
                    score = -(q * np.log(q) + (1.0 - q) * np.log1p(-q))
            elif key in pred:
                score = np.asarray(pred[key], np.float64).ravel()[idx]
            else:
                continue
            self._rej_scores.setdefault(key, []).append(score)

    def result(self) -> dict[str, Any]:
        """The nested metrics of everything scored so far."""
        out: dict[str, Any] = {"frames": self.frames}
        if "freespace" in self.tasks:
            free = freespace_rates_from_confusion(self._free)
            free["confusion"] = self._free.tolist()
            if self._roc.sum():
                # Threshold t: call floor where P(floor) >= t; sweep t over the bin edges.
                neg, pos = self._roc[0][::-1].cumsum(), self._roc[1][::-1].cumsum()
                fpr = np.concatenate([[0.0], neg / max(neg[-1], 1)])
                tpr = np.concatenate([[0.0], pos / max(pos[-1], 1)])
                free["roc"] = {"fpr": fpr.tolist(), "tpr": tpr.tolist()}
                free["auc"] = float(np.trapezoid(tpr, fpr))
            out["freespace"] = free
            out["rejection"] = self._rejection_result()
        if "semantic" in self.tasks:
            out["semantic"] = _iou_table(self._semantic, SEMANTIC[:3])
        if "layout" in self.tasks:
            out["layout"] = _iou_table(self._layout, LAYOUT)
        if "place" in self.tasks:
            m = self._place
            total = m.sum()
            per_class = {n: (None if m[i].sum() == 0 else float(m[i, i] / m[i].sum())) for i, n in enumerate(PLACE)}
            out["place"] = {
                "accuracy": None if total == 0 else float(np.trace(m) / total),
                "per_class": per_class,
                "confusion": m.tolist(),
            }
        if "door" in self.tasks:
            out["door"] = self._door_result()
        return out

    def _rejection_result(self) -> dict[str, Any]:
        if not self._rej_errors:
            return {"score": None, **{f"error_at_{r:g}": None for r in REJECTION_RATES}}
        errors = np.concatenate(self._rej_errors)
        by = {k: _rejection_curve(errors, np.concatenate(v), REJECTION_RATES) for k, v in self._rej_scores.items()}
        primary = next((k for k in REJECTION_SCORES if k in by), None)
        base = {f"error_at_{r:g}": float(errors.mean()) if r == 0 else None for r in REJECTION_RATES}
        head = by[primary] if primary else base
        return {"score": primary, **{k: v for k, v in head.items()}, "by": by, "samples": int(len(errors))}

    def _door_result(self) -> dict[str, Any]:
        if not self._door_scores:
            return {"ap": None}
        from sklearn.metrics import average_precision_score

        truth = np.concatenate(self._door_truth)
        scores = np.concatenate(self._door_scores)
        ap = None if truth.sum() == 0 else float(average_precision_score(truth, scores))
        m = self._door_state
        state_acc = None if m.sum() == 0 else float(np.trace(m) / m.sum())
        return {"ap": ap, "columns": int(len(truth)), "door_columns": int(truth.sum()), "state_accuracy": state_acc}
