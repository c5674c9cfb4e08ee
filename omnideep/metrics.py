"""The one module for evaluation metrics: confusion counts, label quality, free-space rates.

Every metric here is computed from integer label images (numpy arrays, or anything
``np.asarray`` accepts, e.g. CPU tensors) of any shape, ``pred`` and ``gt`` alike:

* ids ``0 .. C - 1`` name classes of a vocabulary (:mod:`omnideep.classes`);
* ``ignore`` (default :data:`omnideep.classes.IGNORE`) in ``gt`` means "no ground truth":
  the pixel is skipped; in ``pred`` it means "unlabelled" (a self-supervised label with no
  evidence) and is counted apart from the class confusions, so that a label source is
  judged by its *precision* among the pixels it labels and by its *coverage*.

Undefined ratios (a class nobody labelled, a class with no ground-truth support) are
``None`` (JSON ``null``), never NaN.

Free-space rates follow thesis 2.3.3 / 2.4.2: positives are floor pixels; a false positive
is an obstacle pixel labelled floor, a false negative a floor pixel labelled obstacle;
``FPR = FP / negatives``, ``TPR = TP / positives`` and the aggregated classification error
of eq. 2.4.1 is ``f = (2 FPR + FNR) / 3`` with ``FNR = 1 - TPR`` (false positives weigh
twice: missing an obstacle is worse than underestimating the free space).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from omnideep.classes import FREESPACE, IGNORE

__all__ = [
    "confusion",
    "label_quality",
    "LabelQuality",
    "freespace_rates",
    "freespace_rates_from_confusion",
]

_FLOOR = FREESPACE.index("floor")
_OBSTACLE = FREESPACE.index("obstacle")


def _ratio(num: int, den: int) -> float | None:
    return None if den == 0 else float(num) / float(den)


def confusion(
    pred: Any,
    gt: Any,
    num_classes: int,
    *,
    valid: Any = None,
    ignore: int = IGNORE,
    unlabelled: bool = False,
) -> np.ndarray:
    """Confusion counts of predicted against ground-truth class ids.

    Args:
        pred: ``(...)`` integer class ids in ``[0, num_classes)`` or ``ignore`` (unlabelled).
        gt: ``(...)`` integer class ids in ``[0, num_classes)`` or ``ignore`` (skipped);
            same shape as ``pred``.
        num_classes: ``C``, the size of the vocabulary.
        valid: optional ``(...)`` bool mask; pixels where it is False are skipped.
        ignore: the id meaning "no label".
        unlabelled: also return, as a last column, the pixels of each ground-truth class
            whose prediction is ``ignore``.

    Returns:
        ``(C, C)`` int64 counts, rows ground truth, columns prediction (``(C, C + 1)`` with
        the unlabelled column when ``unlabelled`` is True). Pixels with ``pred == ignore``
        are never in the ``(C, C)`` block.

    Raises:
        ValueError: for mismatched shapes or ids outside ``[0, C)`` other than ``ignore``
            (map classes outside the vocabulary to ``ignore`` first).
    """
    pred = np.asarray(pred)
    gt = np.asarray(gt)
    if pred.shape != gt.shape:
        raise ValueError(f"pred and gt must have the same shape, got {pred.shape} and {gt.shape}")
    if num_classes < 1:
        raise ValueError(f"num_classes must be >= 1, got {num_classes}")
    if not (np.issubdtype(pred.dtype, np.integer) and np.issubdtype(gt.dtype, np.integer)):
        raise ValueError(f"pred and gt must hold integer ids, got {pred.dtype} and {gt.dtype}")
    keep = gt != ignore
    if valid is not None:
        valid = np.asarray(valid)
        if valid.shape != gt.shape or valid.dtype != bool:
            raise ValueError(
                f"valid must be a bool mask of shape {gt.shape}, got {valid.dtype} {valid.shape}"
            )
        keep &= valid
    g = gt[keep].astype(np.int64)
    p = pred[keep].astype(np.int64)
    for name, ids, allow_ignore in (("gt", g, False), ("pred", p, True)):
        bad = (ids < 0) | (ids >= num_classes)
        if allow_ignore:
            bad &= ids != ignore
        if bad.any():
            raise ValueError(
                f"{name} holds id {int(ids[bad][0])} outside [0, {num_classes}) "
                f"(and not ignore={ignore}); map classes outside the vocabulary to ignore"
            )
    p = np.where(p == ignore, num_classes, p)  # the unlabelled column
    counts = np.bincount(g * (num_classes + 1) + p, minlength=num_classes * (num_classes + 1))
    counts = counts.reshape(num_classes, num_classes + 1).astype(np.int64)
    return counts if unlabelled else counts[:, :num_classes].copy()


def _quality_from_counts(counts: np.ndarray, class_names: Sequence[str]) -> dict[str, dict]:
    """:func:`label_quality`'s result from ``(C, C + 1)`` counts (last column: unlabelled)."""
    c = len(class_names)
    block = counts[:, :c]
    tp = np.diag(block)
    labelled_as = block.sum(axis=0)  # pixels with a ground-truth class labelled as each class
    support = counts.sum(axis=1)
    out: dict[str, dict] = {}
    for k, name in enumerate(class_names):
        out[name] = {
            "precision": _ratio(tp[k], labelled_as[k]),
            "recall": _ratio(tp[k], support[k]),
            "coverage": _ratio(support[k] - counts[k, c], support[k]),
            "support": int(support[k]),
        }
    total = int(support.sum())
    labelled = int(block.sum())
    out["overall"] = {
        "coverage": _ratio(labelled, total),
        "accuracy": _ratio(int(tp.sum()), labelled),
        "support": total,
    }
    return out


def label_quality(
    pred: Any,
    gt: Any,
    class_names: Sequence[str],
    *,
    valid: Any = None,
    ignore: int = IGNORE,
) -> dict[str, dict]:
    """Precision, recall and coverage of a (self-supervised) labelling per class.

    For class ``c`` with ``TP`` pixels labelled ``c`` whose ground truth is ``c``:

    * ``precision = TP / (pixels labelled c among those with a ground-truth class)``;
    * ``recall = TP / (ground-truth pixels of c)``;
    * ``coverage`` = fraction of the ground-truth pixels of ``c`` that got any label
      (``pred != ignore``);
    * ``support`` = number of ground-truth pixels of ``c``.

    ``"overall"`` holds ``coverage`` (labelled fraction of all pixels with ground truth),
    ``accuracy`` (correct fraction of the labelled ones) and ``support``.

    Args:
        pred, gt, valid, ignore: as :func:`confusion`.
        class_names: the names of ids ``0 .. C - 1``.

    Returns:
        ``{name: {"precision", "recall", "coverage", "support"}, "overall": {...}}``; a ratio
        with a zero denominator is ``None`` (a class with no support has ``None`` recall and
        coverage; a class nobody labelled has ``None`` precision).
    """
    acc = LabelQuality(class_names, ignore=ignore)
    acc.update(pred, gt, valid)
    return acc.result()


class LabelQuality:
    """Accumulates :func:`label_quality` over many frames without storing them.

    Args:
        class_names: names of ids ``0 .. C - 1``.
        ignore: the id meaning "no label".

    Example:
        >>> q = LabelQuality(("floor", "vertical", "clutter"))
        >>> for pred, gt in pairs:  # doctest: +SKIP
        ...     q.update(pred, gt)
        >>> q.result()["floor"]["precision"]  # doctest: +SKIP
    """

    def __init__(self, class_names: Sequence[str], *, ignore: int = IGNORE) -> None:
        if len(class_names) < 1 or len(set(class_names)) != len(class_names):
            raise ValueError(f"class_names must be non-empty and unique, got {list(class_names)}")
        if "overall" in class_names:
            raise ValueError("'overall' is reserved and cannot be a class name")
        self.class_names = tuple(class_names)
        self.ignore = ignore
        c = len(self.class_names)
        #: ``(C, C + 1)`` int64 counts: rows ground truth, columns prediction, last: unlabelled.
        self.counts = np.zeros((c, c + 1), np.int64)

    def update(self, pred: Any, gt: Any, valid: Any = None) -> None:
        """Add one frame (any shape; see :func:`confusion`)."""
        self.counts += confusion(
            pred, gt, len(self.class_names), valid=valid, ignore=self.ignore, unlabelled=True
        )

    def result(self) -> dict[str, dict]:
        """The :func:`label_quality` of everything added so far."""
        return _quality_from_counts(self.counts, self.class_names)


def freespace_rates_from_confusion(matrix: Any) -> dict[str, float | int | None]:
    """Thesis free-space rates from a ``(2, 2)`` confusion of :data:`FREESPACE` ids.

    Args:
        matrix: ``(2, 2)`` counts, rows ground truth, columns prediction, ids of
            :data:`omnideep.classes.FREESPACE` (0 obstacle, 1 floor).

    Returns:
        ``fpr`` (obstacle pixels labelled floor / obstacle pixels), ``tpr`` (floor pixels
        labelled floor / floor pixels), ``error`` ``(2 FPR + (1 - TPR)) / 3`` (eq. 2.4.1),
        ``positives`` and ``negatives`` (pixel counts); a rate without pixels is ``None``
        (and then so is ``error``).
    """
    m = np.asarray(matrix)
    if m.shape != (2, 2):
        raise ValueError(f"freespace confusion must be (2, 2), got {m.shape}")
    positives = int(m[_FLOOR].sum())
    negatives = int(m[_OBSTACLE].sum())
    fpr = _ratio(int(m[_OBSTACLE, _FLOOR]), negatives)
    tpr = _ratio(int(m[_FLOOR, _FLOOR]), positives)
    error = None if fpr is None or tpr is None else (2.0 * fpr + (1.0 - tpr)) / 3.0
    return {"fpr": fpr, "tpr": tpr, "error": error, "positives": positives, "negatives": negatives}


def freespace_rates(
    pred: Any, gt: Any, *, valid: Any = None, ignore: int = IGNORE
) -> dict[str, float | int | None]:
    """Thesis FPR, TPR and error ``f`` of a floor / obstacle labelling (positives = floor).

    Args:
        pred, gt: ``(...)`` :data:`omnideep.classes.FREESPACE` ids (0 obstacle, 1 floor) or
            ``ignore``; e.g. :func:`omnideep.labels.labelset.freespace_from_semantic`.
            Unlabelled predictions are left out of the rates (judge them by coverage).
        valid, ignore: as :func:`confusion`.

    Returns:
        As :func:`freespace_rates_from_confusion`.
    """
    return freespace_rates_from_confusion(confusion(pred, gt, 2, valid=valid, ignore=ignore))
