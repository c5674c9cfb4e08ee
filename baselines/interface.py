"""What every classical baseline is, and how a trained one is saved and loaded.

A baseline is fitted on a :class:`~omnideep.data.labelled.LabelledDataset` (ground-truth or
self-supervised targets) and then run frame by frame along sequences, as on the robot: state
(colour models, seeds, previous segmentations) carries from one frame to the next and is
cleared by :meth:`Baseline.reset` at the start of each sequence.

A trained baseline is saved as one ``skops`` file (a zip of JSON and numpy arrays, never a
pickle): ``{"format", "format_version", "task", "method", "config", "data", "state"}``, where
``state`` is what :meth:`Baseline.get_state` returns (numbers, strings, lists, dicts, numpy
arrays and scikit-learn estimators). :func:`load_baseline` refuses any type outside
:data:`TRUSTED_TYPES` before anything is built.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path
from typing import Any, ClassVar

import numpy as np

from omnideep.frame import Frame

__all__ = ["Baseline", "save_baseline", "load_baseline", "TRUSTED_TYPES", "FORMAT"]

FORMAT = "omnideep-baseline"
FORMAT_VERSION = 1

#: The scikit-learn (and numpy) types a saved baseline may contain besides builtins.
TRUSTED_TYPES: tuple[str, ...] = (
    "numpy.dtype",
    "numpy.ndarray",
    "numpy.float64",
    "numpy.float32",
    "numpy.int64",
    "numpy.int32",
    "numpy.bool_",
    "numpy.random._mt19937.MT19937",
    "numpy.random.mtrand.RandomState",
    "numpy.random._pickle.__randomstate_ctor",
    "numpy.random._pickle.__bit_generator_ctor",
    "numpy.core.multiarray.scalar",
    "numpy._core.multiarray.scalar",
    "sklearn.naive_bayes.GaussianNB",
    "sklearn.naive_bayes.MultinomialNB",
    "sklearn.naive_bayes.CategoricalNB",
    "sklearn.ensemble._forest.RandomForestClassifier",
    "sklearn.ensemble._forest.ExtraTreesClassifier",
    "sklearn.tree._classes.DecisionTreeClassifier",
    "sklearn.tree._classes.ExtraTreeClassifier",
    "sklearn.tree._tree.Tree",
    "sklearn.svm._classes.SVC",
    "sklearn.svm._classes.LinearSVC",
    "sklearn.linear_model._logistic.LogisticRegression",
    "sklearn.cluster._kmeans.KMeans",
    "sklearn.cluster._kmeans.MiniBatchKMeans",
    "sklearn.preprocessing._data.StandardScaler",
    "sklearn.multiclass.OneVsRestClassifier",
    "sklearn.preprocessing._label.LabelBinarizer",
    "sklearn.preprocessing._label.LabelEncoder",
    "scipy.sparse._csr.csr_matrix",
    "builtins.slice",
    "builtins.getattr",
)


class Baseline(ABC):
    """A classical method for one task.

    Subclasses set ``task`` (``freespace``, ``semantic``, ``layout``, ``place``, ``door``) and
    ``method`` (the ``--method`` name), take typed keyword arguments in ``__init__`` (their
    configuration, returned by :meth:`config`), and implement the four abstract methods.

    ``predict`` returns a dict of numpy arrays in the omni image of ``frame``; the keys a task
    uses (those :class:`omnideep.evaluation.Scorer` reads):

    - freespace: ``freespace`` ``(H, W)`` uint8 (1 floor, 0 obstacle), optional
      ``freespace_prob`` ``(H, W)`` float32 P(floor), ``conflict`` / ``ignorance`` ``(H, W)``
      float32 rejection scores (higher = less trustworthy);
    - semantic: ``semantic`` ``(H, W)`` uint8 ids of ``SEMANTIC[:3]``, optional
      ``semantic_prob`` ``(3, H, W)``;
    - layout: ``layout`` ``(H, W)`` uint8 ids of ``LAYOUT``;
    - place: ``place`` 0-d int, optional ``place_prob`` ``(4,)``;
    - door: ``door`` ``(A,)`` float32 per-azimuth door probability (panorama columns),
      ``door_state`` ``(A,)`` uint8 (0 closed, 1 open).
    """

    task: ClassVar[str]
    method: ClassVar[str]

    @abstractmethod
    def config(self) -> dict[str, Any]:
        """The keyword arguments that rebuild this baseline (JSON values)."""

    @abstractmethod
    def fit(self, data: Any) -> None:
        """Train on a :class:`~omnideep.data.labelled.LabelledDataset` (its ``label_source``
        says whether the targets are ground truth or self-supervised)."""

    @abstractmethod
    def get_state(self) -> dict[str, Any]:
        """Everything :meth:`set_state` needs after ``cls(**config)`` (see module docstring)."""

    @abstractmethod
    def set_state(self, state: dict[str, Any]) -> None:
        """Restore what :meth:`get_state` returned."""

    def reset(self) -> None:  # noqa: B027 - stateless methods need not override it
        """Forget what carried over from previous frames (start of a new sequence)."""

    @abstractmethod
    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        """Outputs for one frame, the next of the current sequence (see the class docstring)."""


def save_baseline(model: Baseline, path: str | Path, *, data: dict[str, Any] | None = None) -> Path:
    """Write ``model`` to ``path`` atomically as a skops file.

    Args:
        model: a fitted baseline.
        path: destination file (conventionally ``*.skops``).
        data: the data configuration it was trained on (dataset path, split, label source,
            camera), stored beside the model so evaluation can check it.
    """
    import skops.io as sio

    from omnideep.io import atomic_write_bytes

    payload = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "task": model.task,
        "method": model.method,
        "config": model.config(),
        "data": data or {},
        "state": model.get_state(),
    }
    path = Path(path)
    atomic_write_bytes(path, sio.dumps(payload))
    return path


def load_baseline(path: str | Path, methods: dict[str, type[Baseline]]) -> tuple[Baseline, dict[str, Any]]:
    """Read a baseline written by :func:`save_baseline`, refusing untrusted types.

    Args:
        path: the skops file.
        methods: ``--method`` name -> class for the file's task (each task package's ``METHODS``).

    Returns:
        ``(model, data)``: the restored baseline and the data configuration it was trained on.

    Raises:
        ValueError: not a baseline file, an untrusted type inside, or an unknown method.
    """
    import skops.io as sio

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such baseline model file")
    blob = path.read_bytes()
    try:
        untrusted = [t for t in sio.get_untrusted_types(data=blob) if t not in TRUSTED_TYPES]
    except Exception as exc:  # a zip skops cannot parse
        raise ValueError(f"{path}: not a skops baseline file ({exc})") from exc
    if untrusted:
        raise ValueError(f"{path}: refusing to load untrusted types {untrusted}")
    payload = sio.loads(blob, trusted=list(TRUSTED_TYPES))
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise ValueError(f"{path}: not an omnideep baseline file (format {payload.get('format') if isinstance(payload, dict) else type(payload).__name__!r})")
    method = payload["method"]
    if method not in methods:
        raise ValueError(f"{path}: method {method!r} is not one of {sorted(methods)} for task {payload['task']!r}")
    model = methods[method](**payload["config"])
    model.set_state(payload["state"])
    return model, payload["data"]
