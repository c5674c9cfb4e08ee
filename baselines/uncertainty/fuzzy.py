"""Free space with fuzzy preference structures and rejection (thesis 3.3, 3.4).

:class:`FuzzyFreespace` runs the ensemble of experts (:mod:`omnideep.baselines.freespace.ensemble`,
which keeps the colour models, seeds and regions frame to frame) and decomposes the floor /
obstacle memberships of its base classifiers into preference ``P``, conflict ``I`` and
ignorance ``J`` (:mod:`.preference`). ``classifier`` picks the decision and its uncertainty
(thesis symbols of tables 3.1 / 3.2):

- ``hs``: hue-saturation backprojection, per pixel (``C_hs``, ``I_hs``, ``J_hs``);
- ``rg``: normalised r-g backprojection, per pixel;
- ``region_growing``: region-growing memberships, per pixel (``C_rg``);
- ``pixel``: the 3.4 ensemble of the floor classifier and the obstacle classifier (hs and
  r-g backprojection and region growing), pixel-wise;
- ``watershed`` / ``graph``: the same ensemble aggregated over the watershed / graph
  regions (``C_ws``, ``C_gc``; table 3.2 region-wise).

``ignorance_from`` (``watershed`` or ``graph``) replaces the ignorance map by that of the
region ensemble while keeping the decision (``C_hs, J_ws`` of table 3.1).

Outputs: ``freespace`` (floor where ``P(floor, obstacle) > P(obstacle, floor)``),
``freespace_prob`` ``(1 + P_fo - P_of) / 2``, ``conflict`` (``I``), ``ignorance`` (``J``)
and ``preference`` (``P_fo``).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np

from omnideep.frame import Frame

from ..freespace.ensemble import FrameOutput
from ..freespace.methods import EnsembleBaseline
from .preference import PreferenceStructure, decompose, ensemble_preference

__all__ = ["CLASSIFIERS", "FuzzyFreespace", "preference_of"]

#: Choices of ``classifier``.
CLASSIFIERS: tuple[str, ...] = ("hs", "rg", "region_growing", "pixel", "watershed", "graph")


def _memberships(out: FrameOutput) -> tuple[np.ndarray, np.ndarray]:
    """``(3, H, W)`` floor and obstacle memberships of hs, r-g backprojection and region growing."""
    bp, mu = out.backprojection, out.membership
    floor = np.stack([bp[..., 0], bp[..., 2], mu[..., 0]])
    obstacle = np.stack([bp[..., 1], bp[..., 3], mu[..., 1]])
    return floor, obstacle


def preference_of(out: FrameOutput, classifier: str, *, alpha: float = 0.2) -> PreferenceStructure:
    """The floor-vs-obstacle preference structure of one classifier on one frame's output."""
    floor, obstacle = _memberships(out)
    if classifier == "hs":
        return decompose(floor[0], obstacle[0])
    if classifier == "rg":
        return decompose(floor[1], obstacle[1])
    if classifier == "region_growing":
        return decompose(floor[2], obstacle[2])
    if classifier == "pixel":
        return ensemble_preference(floor, obstacle, alpha=alpha)
    if classifier in ("watershed", "graph"):
        regions = out.watershed_regions if classifier == "watershed" else out.graph_regions
        return ensemble_preference(floor, obstacle, alpha=alpha, regions=regions)
    raise ValueError(f"unknown classifier {classifier!r} (known: {list(CLASSIFIERS)})")


class FuzzyFreespace(EnsembleBaseline):
    """Floor / obstacle decisions with conflict and ignorance (see the module docstring).

    Args:
        classifier: one of :data:`CLASSIFIERS` (default ``watershed``: the region-wise
            ensemble, the thesis's best under rejection).
        ignorance_from: ``None``, ``"watershed"`` or ``"graph"``.
        quantile: the ``alpha``-quantile of the ensemble weak preference (thesis 0.2; named
            apart from the colour models' EMA ``alpha``).
        **ensemble: fields of :class:`~omnideep.baselines.freespace.ensemble.EnsembleConfig`.
    """

    task: ClassVar[str] = "freespace"
    method: ClassVar[str] = "fuzzy"

    def __init__(self, classifier: str = "watershed", ignorance_from: str | None = None, quantile: float = 0.2, **ensemble: Any) -> None:
        if classifier not in CLASSIFIERS:
            raise ValueError(f"fuzzy: unknown classifier {classifier!r} (known: {list(CLASSIFIERS)})")
        if ignorance_from not in (None, "watershed", "graph"):
            raise ValueError(f"fuzzy: ignorance_from must be None, 'watershed' or 'graph', got {ignorance_from!r}")
        if not 0 <= quantile <= 1:
            raise ValueError(f"fuzzy: quantile must be in [0, 1], got {quantile}")
        self.classifier = classifier
        self.ignorance_from = ignorance_from
        self.quantile = float(quantile)
        super().__init__(**ensemble)

    def config(self) -> dict[str, Any]:
        return {"classifier": self.classifier, "ignorance_from": self.ignorance_from, "quantile": self.quantile,
                **asdict(self.ensemble.config)}

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        out = self.last = self.ensemble.step(frame)
        ps = preference_of(out, self.classifier, alpha=self.quantile)
        ignorance = ps.ignorance
        if self.ignorance_from is not None and self.ignorance_from != self.classifier:
            ignorance = preference_of(out, self.ignorance_from, alpha=self.quantile).ignorance
        valid = out.valid
        return {
            "freespace": (ps.prefers_i() & valid).astype(np.uint8),
            "freespace_prob": ((1 + ps.p_ij - ps.p_ji) / 2).astype(np.float32),
            "conflict": np.where(valid, ps.conflict, 0).astype(np.float32),
            "ignorance": np.where(valid, ignorance, -1).astype(np.float32),
            "preference": ps.p_ij.astype(np.float32),
        }
