"""Classical door detection baseline (thesis 7.5): spatial-pyramid HOG on sliding panorama
windows with a random forest, and an open/closed meta-classifier."""

from omnideep.baselines.door.detector import DoorDetector

#: ``--method`` name -> baseline class.
METHODS = {DoorDetector.method: DoorDetector}
#: The thesis's method.
DEFAULT_METHOD = DoorDetector.method

__all__ = ["METHODS", "DEFAULT_METHOD", "DoorDetector"]
