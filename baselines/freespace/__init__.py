"""Classical free-space baselines (thesis ch. 2-3): the ensemble of experts and its combiners,
online self-supervised selection, and fuzzy preference structures with rejection."""

from omnideep.baselines.freespace.methods import (
    BackprojectionBaseline,
    BKSBaseline,
    EnsembleBaseline,
    GraphBaseline,
    MajorityBaseline,
    MedianBaseline,
    RegionGrowingBaseline,
    SonarBaseline,
    StackedBaseline,
    WatershedBaseline,
)
from omnideep.baselines.freespace.online import OnlineSelection
from omnideep.baselines.uncertainty.fuzzy import FuzzyFreespace

_CLASSES: tuple[type, ...] = (
    BackprojectionBaseline,
    WatershedBaseline,
    RegionGrowingBaseline,
    GraphBaseline,
    SonarBaseline,
    StackedBaseline,
    BKSBaseline,
    MedianBaseline,
    MajorityBaseline,
    OnlineSelection,
    FuzzyFreespace,
)

#: ``--method`` name -> baseline class.
METHODS = {cls.method: cls for cls in _CLASSES}
#: The thesis's best combination by false-positive rate among the trained combiners
#: (table 2.1: stacked generalisation, the highest TPR at a low FPR).
DEFAULT_METHOD = StackedBaseline.method

__all__ = ["METHODS", "DEFAULT_METHOD", "EnsembleBaseline", *(c.__name__ for c in _CLASSES)]
