"""The ensemble-of-experts free-space baselines as :class:`~omnideep.baselines.interface.Baseline` s.

Every method runs the whole :class:`~.ensemble.ExpertEnsemble` (the seed-based experts take
their seeds from the stacked combination, as in the thesis, whose table 2.1 therefore
credits watershed's and graph segmentation's accuracy to the ensemble) and reports one of
its outputs: an expert (``backprojection``, ``watershed``, ``region_growing``, ``graph``,
``sonar``) or a combiner (``stacked``, ``bks``, ``median``, ``majority``).
"""

from __future__ import annotations

from dataclasses import asdict
from typing import Any, ClassVar

import numpy as np

from omnideep.frame import Frame

from ..interface import Baseline
from .ensemble import EnsembleConfig, ExpertEnsemble, FrameOutput

__all__ = [
    "EnsembleBaseline",
    "BackprojectionBaseline",
    "WatershedBaseline",
    "RegionGrowingBaseline",
    "GraphBaseline",
    "SonarBaseline",
    "StackedBaseline",
    "BKSBaseline",
    "MedianBaseline",
    "MajorityBaseline",
]


def freespace_outputs(prob: np.ndarray, valid: np.ndarray) -> dict[str, np.ndarray]:
    """``freespace`` (1 floor where P(floor) >= 0.5 inside ``valid``) and ``freespace_prob``."""
    return {"freespace": ((prob >= 0.5) & valid).astype(np.uint8), "freespace_prob": prob.astype(np.float32)}


class EnsembleBaseline(Baseline):
    """The ensemble of experts reporting the output named by ``output``.

    Args:
        **config: fields of :class:`~.ensemble.EnsembleConfig` (unknown names are refused).
    """

    task: ClassVar[str] = "freespace"
    output: ClassVar[str] = "stacked"

    def __init__(self, **config: Any) -> None:
        self.ensemble = ExpertEnsemble(EnsembleConfig.from_dict(config, source=f"{self.method} config"))
        self.last: FrameOutput | None = None

    def config(self) -> dict[str, Any]:
        return asdict(self.ensemble.config)

    def fit(self, data: Any) -> None:
        self.fit_summary = self.ensemble.fit(data.sequences(), data.manifest, total=len(data))

    def get_state(self) -> dict[str, Any]:
        return self.ensemble.get_state()

    def set_state(self, state: dict[str, Any]) -> None:
        self.ensemble.set_state(state)

    def reset(self) -> None:
        self.ensemble.reset()
        self.last = None

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on another dataset's omni camera (see :meth:`ExpertEnsemble.use_camera`)."""
        self.ensemble.use_camera(manifest)

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        self.last = self.ensemble.step(frame)
        return freespace_outputs(self.last.prob[self.output], self.last.valid)


class BackprojectionBaseline(EnsembleBaseline):
    method = output = "backprojection"


class WatershedBaseline(EnsembleBaseline):
    method = output = "watershed"


class RegionGrowingBaseline(EnsembleBaseline):
    method = output = "region_growing"


class GraphBaseline(EnsembleBaseline):
    method = output = "graph"


class SonarBaseline(EnsembleBaseline):
    method = output = "sonar"


class StackedBaseline(EnsembleBaseline):
    method = output = "stacked"


class BKSBaseline(EnsembleBaseline):
    method = output = "bks"


class MedianBaseline(EnsembleBaseline):
    method = output = "median"


class MajorityBaseline(EnsembleBaseline):
    method = output = "majority"
