"""torchmetrics wrappers for the perception tasks (validation and test of :mod:`perception_module`).

Every pixel metric is computed from a torchmetrics confusion matrix (rows ground truth,
columns prediction), counted on pixels inside the mirror annulus whose target is not
``IGNORE``, so the counts sum over batches and DDP processes exactly:

* free space: the thesis's FPR / TPR / error ``f`` (a false positive is an obstacle pixel
  labelled floor; :func:`omnideep.metrics.freespace_rates_from_confusion`) and pixel accuracy;
* semantic: pixel accuracy and mIoU over floor / vertical / clutter;
* layout: pixel accuracy (and mIoU);
* place: accuracy and accuracy per class (recall of each of :data:`omnideep.classes.PLACE`);
* door: average precision of per-azimuth door presence (``BinaryAveragePrecision`` on 201
  thresholds: bounded memory on long validation runs) and door-state accuracy on door bins;
* rejection (:class:`RejectionCurve`): free-space error at rejection rates 0, 0.1, ..., 0.4 and
  AURC, rejecting the pixels with the highest score first — fuzzy conflict ``I`` and
  ignorance ``J`` of the pairwise preference head (decision by the preference rule), and the
  baselines of the softmax decision: 1 - max softmax, the entropy of the free-space head
  (nats) and, when the caller passes it, MC-dropout's predictive entropy
  (:mod:`omnideep.models.mc_dropout`) — on a random subsample of pixels per image.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import nn
from torchmetrics import Metric
from torchmetrics.classification import BinaryAveragePrecision, MulticlassConfusionMatrix

from omnideep.classes import FREESPACE, IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.metrics import freespace_rates_from_confusion

__all__ = ["PerceptionMetrics", "RejectionCurve", "confusion_scores", "REJECTION_RATES"]

#: Rejection rates of the thesis's tables 3.1 / 3.2.
REJECTION_RATES: tuple[float, ...] = (0.0, 0.1, 0.2, 0.3, 0.4)
_PIXEL_CLASSES = {"freespace": FREESPACE, "semantic": SEMANTIC[:3], "layout": LAYOUT}


def confusion_scores(matrix: torch.Tensor, names: Sequence[str]) -> dict[str, float]:
    """Pixel accuracy, mIoU and per-class IoU / accuracy (recall) of a ``(C, C)`` confusion.

    Classes without ground truth and predictions are left out of the mean IoU.
    """
    m = matrix.double()
    total = m.sum()
    tp = torch.diagonal(m)
    support, predicted = m.sum(1), m.sum(0)
    union = support + predicted - tp
    out = {"pixel_accuracy": float(tp.sum() / total) if total > 0 else math.nan}
    ious = []
    for k, name in enumerate(names):
        iou = float(tp[k] / union[k]) if union[k] > 0 else math.nan
        out[f"iou.{name}"] = iou
        out[f"accuracy.{name}"] = float(tp[k] / support[k]) if support[k] > 0 else math.nan
        if not math.isnan(iou):
            ious.append(iou)
    out["miou"] = float(np.mean(ious)) if ious else math.nan
    return out


class RejectionCurve(Metric):
    """Error at rejection rates from per-pixel errors and rejection scores (higher = reject first).

    Args:
        names: the score names (e.g. ``conflict``, ``ignorance``, ``softmax``).
        rates: rejection rates.
        pixels_per_image: random pixels kept per image and update (bounded memory).
    """

    full_state_update = False

    def __init__(self, names: Sequence[str], *, rates: Sequence[float] = REJECTION_RATES, pixels_per_image: int = 1024) -> None:
        super().__init__()
        self.names, self.rates, self.pixels_per_image = tuple(names), tuple(rates), pixels_per_image
        for name in self.names:
            self.add_state(f"errors_{name}", default=[], dist_reduce_fx="cat")
            self.add_state(f"scores_{name}", default=[], dist_reduce_fx="cat")

    def update(self, name: str, errors: torch.Tensor, scores: torch.Tensor, mask: torch.Tensor) -> None:
        """Add the masked pixels of ``errors (B, H, W)`` bool and ``scores (B, H, W)``."""
        if name not in self.names:
            raise KeyError(f"unknown rejection score {name!r} (known: {list(self.names)})")
        for b in range(errors.shape[0]):
            idx = torch.nonzero(mask[b].reshape(-1)).squeeze(1)
            if idx.numel() > self.pixels_per_image:
                gen = torch.Generator(device="cpu").manual_seed(int(idx.numel()) + b)
                pick = torch.randperm(idx.numel(), generator=gen)[: self.pixels_per_image].to(idx.device)
                idx = idx[pick]
            getattr(self, f"errors_{name}").append(errors[b].reshape(-1)[idx].float())
            getattr(self, f"scores_{name}").append(scores[b].reshape(-1)[idx].float())

    def compute(self) -> dict[str, float]:
        from omnideep.fuzzy.rejection import aurc, error_at_rejection

        out: dict[str, float] = {}
        for name in self.names:
            errors, scores = getattr(self, f"errors_{name}"), getattr(self, f"scores_{name}")
            if isinstance(errors, list):
                if not errors:
                    continue
                errors, scores = torch.cat(errors), torch.cat(scores)
            e, s = errors.cpu().numpy().astype(bool), scores.cpu().numpy()
            table = error_at_rejection(e, s, rates=self.rates)
            for rate in self.rates:
                out[f"{name}.error_at_{rate:g}"] = float(table[float(rate)])
            out[f"{name}.aurc"] = float(aurc(e, s))
        return out


class PerceptionMetrics(nn.Module):
    """All metrics of the tasks a network has; ``update(outputs, batch)``, ``compute() -> dict``.

    Args:
        tasks: the network's tasks (subset of ``freespace, semantic, layout, place, door``).
        fuzzy: the network has the free-space preference head (enables conflict / ignorance
            rejection).
        mc_dropout: :meth:`update` receives an MC-dropout score (enables its rejection curve).
    """

    def __init__(self, tasks: Sequence[str], *, fuzzy: bool = False, mc_dropout: bool = False) -> None:
        super().__init__()
        self.tasks = tuple(tasks)
        self.confusions = nn.ModuleDict()
        for task in self.tasks:
            if task in _PIXEL_CLASSES:
                self.confusions[task] = MulticlassConfusionMatrix(len(_PIXEL_CLASSES[task]), ignore_index=IGNORE)
        if "place" in self.tasks:
            self.confusions["place"] = MulticlassConfusionMatrix(len(PLACE))
        if "door" in self.tasks:
            self.door_ap = BinaryAveragePrecision(thresholds=201)
            self.confusions["door_state"] = MulticlassConfusionMatrix(2, ignore_index=IGNORE)
        self.rejection = None
        if "freespace" in self.tasks:
            names = ("conflict", "ignorance") if fuzzy else ()
            names += ("softmax", "entropy") + (("mc_dropout",) if mc_dropout else ())
            self.rejection = RejectionCurve(names)

    @torch.no_grad()
    def update(
        self,
        outputs: dict[str, torch.Tensor],
        batch: dict[str, torch.Tensor],
        *,
        mc_dropout: torch.Tensor | None = None,
    ) -> None:
        """Add a batch; ``mc_dropout (B, H, W)`` is the MC-dropout score of the free-space pixels."""
        valid = batch["valid"]
        for task in self.tasks:
            if task not in _PIXEL_CLASSES:
                continue
            target = torch.where(valid, batch[task], torch.full_like(batch[task], IGNORE))
            self.confusions[task].update(outputs[task].argmax(1), target)
        if "place" in self.tasks:
            self.confusions["place"].update(outputs["place"].argmax(1), batch["place"])
        if "door" in self.tasks:
            self.door_ap.update(torch.sigmoid(outputs["door"]).reshape(-1), batch["door"].reshape(-1).long())
            self.confusions["door_state"].update(outputs["door_state"].argmax(1), batch["door_state"])
        if self.rejection is not None:
            self._update_rejection(outputs, batch, valid, mc_dropout)

    def _update_rejection(self, outputs, batch, valid, mc_dropout) -> None:
        target = batch["freespace"]
        mask = valid & (target != IGNORE)
        prob = torch.softmax(outputs["freespace"].float(), 1)
        wrong = prob.argmax(1) != target
        self.rejection.update("softmax", wrong, 1.0 - prob.max(1).values, mask)
        entropy = -(prob * torch.log(prob.clamp_min(1e-12))).sum(1)
        self.rejection.update("entropy", wrong, entropy, mask)
        if "mc_dropout" in self.rejection.names:
            if mc_dropout is None:
                raise ValueError("PerceptionMetrics(mc_dropout=True).update needs the mc_dropout score")
            self.rejection.update("mc_dropout", wrong, mc_dropout, mask)
        if "freespace_pref" in outputs and "conflict" in self.rejection.names:
            from omnideep.fuzzy.preference import (
                conflict,
                decide,
                decompose_minmax,
                ignorance,
                pairwise_matrix,
            )

            r = torch.sigmoid(outputs["freespace_pref"].float()).movedim(1, -1)  # (B, H, W, 2)
            p_, i_, j_ = decompose_minmax(pairwise_matrix(r))
            decision = decide(p_)
            wrong = decision != target
            self.rejection.update("conflict", wrong, conflict(i_, decision), mask)
            self.rejection.update("ignorance", wrong, ignorance(j_, decision), mask)

    def compute(self) -> dict[str, float]:
        """Flat ``{"freespace.fpr": ..., "semantic.miou": ..., "rejection.conflict.error_at_0.2": ...}``."""
        out: dict[str, float] = {}
        for task, metric in self.confusions.items():
            matrix = metric.compute()
            if task == "freespace":
                rates = freespace_rates_from_confusion(matrix.cpu().numpy())
                for key in ("fpr", "tpr", "error"):
                    out[f"freespace.{key}"] = math.nan if rates[key] is None else float(rates[key])
            names = {"place": PLACE, "door_state": ("closed", "open")}.get(task, _PIXEL_CLASSES.get(task))
            scores = confusion_scores(matrix, names)
            if task in ("place", "door_state"):
                out[f"{task}.accuracy"] = scores["pixel_accuracy"]
                out.update({f"{task}.{k}": v for k, v in scores.items() if k.startswith("accuracy.")})
            else:
                out.update({f"{task}.{k}": v for k, v in scores.items() if k in ("pixel_accuracy", "miou")})
        if "door" in self.tasks:
            out["door.ap"] = float(self.door_ap.compute())
        if self.rejection is not None:
            out.update({f"rejection.{k}": v for k, v in self.rejection.compute().items()})
        return out

    def reset(self) -> None:
        for metric in self.confusions.values():
            metric.reset()
        if "door" in self.tasks:
            self.door_ap.reset()
        if self.rejection is not None:
            self.rejection.reset()
