"""Classical semantic segmentation baseline (thesis ch. 4): superpixels, heterogeneous
features and a random forest with posterior probabilities."""

from omnideep.baselines.semantic.superpixel_forest import SemanticForest

#: ``--method`` name -> baseline class.
METHODS = {SemanticForest.method: SemanticForest}
#: The thesis's method.
DEFAULT_METHOD = SemanticForest.method

__all__ = ["METHODS", "DEFAULT_METHOD", "SemanticForest"]
