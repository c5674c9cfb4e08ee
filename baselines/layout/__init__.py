"""Classical surface-layout baseline (thesis ch. 5): a free-space / vertical cascade with
oriented lines, floor-wall boundary and HOG features, and random forests."""

from omnideep.baselines.layout.layout_forest import ORIENTATION_GROUPS, LayoutForest

#: ``--method`` name -> baseline class.
METHODS = {LayoutForest.method: LayoutForest}
#: The thesis's method.
DEFAULT_METHOD = LayoutForest.method

__all__ = ["METHODS", "DEFAULT_METHOD", "LayoutForest", "ORIENTATION_GROUPS"]
