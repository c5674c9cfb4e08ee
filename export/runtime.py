"""Run an exported perception model with onnxruntime (no torch needed at inference).

:class:`PerceptionRuntime` loads a model written by :func:`omnideep.export.onnx.export_onnx`,
checks its metadata against the camera the robot has (a clear error on a mismatch: a model
trained for one mirror and image size gives nonsense on another), and runs it on 8-bit RGB
omni images. :meth:`PerceptionRuntime.__call__` returns the logits under the network's output
names; :meth:`PerceptionRuntime.probabilities` softmaxes / sigmoids them;
:func:`decisions` turns probabilities into the per-frame prediction dict of
:class:`omnideep.evaluation.Scorer` (classes, probabilities, fuzzy conflict and ignorance).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
from omnideep.export.onnx import read_metadata

__all__ = ["PerceptionRuntime", "camera_mismatch", "decisions", "to_probabilities"]

#: Outputs whose class axis is softmaxed (axis 1 of the batched output).
_SOFTMAX = ("freespace", "semantic", "layout", "place", "door_state")
#: Outputs that are independent sigmoids.
_SIGMOID = ("door", "freespace_pref", "semantic_pref")


def camera_mismatch(
    expected: dict[str, Any], given: dict[str, Any], *, rel_tol: float = 1e-6
) -> list[str]:
    """Fields where two camera dicts differ (``"field: model X, given Y"``); empty when they match."""
    out = []
    for key in sorted(set(expected) | set(given)):
        a, b = expected.get(key, "<missing>"), given.get(key, "<missing>")
        if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
            if math.isclose(float(a), float(b), rel_tol=rel_tol, abs_tol=1e-9):
                continue
        elif isinstance(a, list) and isinstance(b, list) and len(a) == len(b):
            if np.allclose(np.asarray(a, float), np.asarray(b, float), rtol=rel_tol, atol=1e-9):
                continue
        elif a == b:
            continue
        out.append(f"{key}: model {a!r}, given {b!r}")
    return out


class PerceptionRuntime:
    """An exported PerceptionNet on onnxruntime's CPU provider.

    Args:
        path: the ``.onnx`` file.
        camera: the camera the images come from (a camera model or its dict); checked against
            the model's metadata. ``None`` skips the check.
        threads: onnxruntime intra-op threads (inter-op is 1, sequential execution).

    Raises:
        FileNotFoundError: no such file.
        ValueError: the file holds no omnideep metadata, or the camera does not match it (the
            message lists the differing fields).

    Attributes:
        metadata: ``net.metadata()`` of the exported net (plus ``omnideep_version``).
        output_names: output keys, in the model's order.
        input_size: ``(H, W)`` of the omni images it takes.
    """

    def __init__(self, path: str | Path, *, camera: Any = None, threads: int = 1) -> None:
        import onnxruntime as ort

        self.path = Path(path)
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path}: model not found")
        if threads < 1:
            raise ValueError(f"threads must be >= 1, got {threads}")
        options = ort.SessionOptions()
        options.intra_op_num_threads = int(threads)
        options.inter_op_num_threads = 1
        options.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
        options.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        self.session = ort.InferenceSession(
            str(self.path), options, providers=["CPUExecutionProvider"]
        )
        self.metadata = read_metadata(self.session)
        self.metadata.setdefault("source", str(self.path))
        self.output_names = tuple(o.name for o in self.session.get_outputs())
        shape = self.metadata["input"]["shape"]
        self.input_size = (int(shape[2]), int(shape[3]))
        if camera is not None:
            given = camera if isinstance(camera, dict) else camera.to_dict()
            diff = camera_mismatch(self.metadata["camera"], given)
            if diff:
                raise ValueError(
                    f"{self.path}: the model was exported for another camera; differing fields: "
                    + "; ".join(diff)
                )

    @property
    def tasks(self) -> tuple[str, ...]:
        return tuple(self.metadata["tasks"])

    def prepare(self, rgb: np.ndarray) -> tuple[np.ndarray, bool]:
        """``rgb (H, W, 3) | (B, H, W, 3)`` uint8 (or float in ``[0, 1]``) -> model input
        ``(B, 3, H, W)`` float32, and whether a single image was given."""
        rgb = np.asarray(rgb)
        single = rgb.ndim == 3
        batch = rgb[None] if single else rgb
        h, w = self.input_size
        if batch.ndim != 4 or batch.shape[1:] != (h, w, 3):
            raise ValueError(
                f"{self.path.name}: rgb must have shape ({h}, {w}, 3) or (B, {h}, {w}, 3), got {rgb.shape}"
            )
        if batch.dtype == np.uint8:
            x = batch.astype(np.float32) / 255.0
        elif np.issubdtype(batch.dtype, np.floating):
            x = batch.astype(np.float32)
        else:
            raise TypeError(
                f"{self.path.name}: rgb must be uint8 (or float in [0, 1]), got {batch.dtype}"
            )
        return np.ascontiguousarray(x.transpose(0, 3, 1, 2)), single

    def __call__(self, rgb: np.ndarray) -> dict[str, np.ndarray]:
        """Logits of every output for ``rgb (H, W, 3)`` or ``(B, H, W, 3)`` uint8 RGB.

        Returns:
            output name -> float32 logits with the network's shapes; a single ``(H, W, 3)``
            image gives them without the batch axis (``freespace (2, H, W)``, ``place (4,)``...).
        """
        x, single = self.prepare(rgb)
        result = self.logits(x)
        return {k: v[0] for k, v in result.items()} if single else result

    def logits(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """Batched logits of a prepared input ``x (B, 3, H, W)`` float32 (:meth:`prepare`)."""
        outs = self.session.run(list(self.output_names), {"image": x})
        return dict(zip(self.output_names, outs, strict=True))

    def probabilities(self, rgb: np.ndarray) -> dict[str, np.ndarray]:
        """Like :meth:`__call__`, with softmax over the classes and sigmoids on door / ``*_pref``."""
        x, single = self.prepare(rgb)
        probs = to_probabilities(self.logits(x))
        return {k: v[0] for k, v in probs.items()} if single else probs


def _softmax(x: np.ndarray, axis: int) -> np.ndarray:
    z = x - x.max(axis=axis, keepdims=True)
    e = np.exp(z)
    return e / e.sum(axis=axis, keepdims=True)


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


def to_probabilities(logits: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Batched logits -> probabilities (softmax on axis 1 or sigmoid, per output)."""
    out = {}
    for name, value in logits.items():
        if name in _SOFTMAX:
            out[name] = _softmax(value.astype(np.float32), axis=1)
        elif name in _SIGMOID:
            out[name] = _sigmoid(value.astype(np.float32))
        else:
            raise KeyError(f"unknown output {name!r}")
    return out


def decisions(
    probs: dict[str, np.ndarray], *, fuzzy_decision: bool = False
) -> dict[str, np.ndarray]:
    """One frame's probabilities (no batch axis) -> the prediction dict of the Scorer.

    Every task decides by its most probable class (the softmax head is trained on all labelled
    pixels). Where a ``*_pref`` output is present, its preference structure (min/max
    decomposition) gives the per-pixel ``conflict`` and ``ignorance`` of the decided class, the
    rejection scores; with ``fuzzy_decision`` the class itself comes from the structure
    (weighted voting on strict preference, thesis 3.3.1).

    Returns:
        ``freespace (H, W)`` uint8 + ``freespace_prob`` P(floor) (+ ``conflict``, ``ignorance``);
        ``semantic (H, W)`` uint8 + ``semantic_prob (3, H, W)`` (+ ``semantic_conflict``,
        ``semantic_ignorance``); ``layout (H, W)``; ``place`` 0-d + ``place_prob``; ``door (A,)``
        probability + ``door_state (A,)`` uint8.
    """
    from omnideep.fuzzy.preference import (
        conflict,
        decide,
        decompose_minmax,
        ignorance,
        pairwise_matrix,
    )

    pred: dict[str, np.ndarray] = {}
    for task in ("freespace", "semantic"):
        if task not in probs:
            continue
        p = probs[task]
        prefix = "" if task == "freespace" else "semantic_"
        if f"{task}_pref" in probs:
            R = pairwise_matrix(np.moveaxis(probs[f"{task}_pref"], 0, -1))
            strict, indiff, incomp = decompose_minmax(R)
            k = decide(strict) if fuzzy_decision else p.argmax(axis=0)
            pred[task] = k.astype(np.uint8)
            pred[prefix + "conflict"] = conflict(indiff, k).astype(np.float32)
            pred[prefix + "ignorance"] = ignorance(incomp, k).astype(np.float32)
        else:
            pred[task] = p.argmax(axis=0).astype(np.uint8)
        if task == "freespace":
            pred["freespace_prob"] = p[1].astype(np.float32)
        else:
            pred["semantic_prob"] = p.astype(np.float32)
    if "layout" in probs:
        pred["layout"] = probs["layout"].argmax(axis=0).astype(np.uint8)
    if "place" in probs:
        pred["place"] = np.asarray(int(probs["place"].argmax()))
        pred["place_prob"] = probs["place"].astype(np.float32)
    if "door" in probs:
        pred["door"] = probs["door"].astype(np.float32)
        pred["door_state"] = probs["door_state"].argmax(axis=0).astype(np.uint8)
    return pred
