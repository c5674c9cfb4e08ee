"""The labels one frame gets from a depth source, in the omni image.

Self-supervised labels are never exact: every pixel carries a class or ``IGNORE`` (no
evidence: outside the depth sensor's view, a dropout, the blind spot) and a confidence in
``[0, 1]``. The free-space mask is derived from the semantic one (floor is free, vertical
and clutter are obstacles) so the two can never disagree.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from omnideep.classes import IGNORE, SEMANTIC

__all__ = ["LabelSet", "freespace_from_semantic"]

_FLOOR = SEMANTIC.index("floor")


def freespace_from_semantic(semantic: np.ndarray, overhang: np.ndarray | None = None) -> np.ndarray:
    """``(H, W)`` uint8 free-space ids (:data:`omnideep.classes.FREESPACE`: 0 obstacle, 1 floor)
    from semantic ids; ``IGNORE`` stays ``IGNORE``; floor where ``overhang (H, W)`` bool is set
    is an obstacle."""
    semantic = np.asarray(semantic)
    free = semantic == _FLOOR
    if overhang is not None:
        free &= ~np.asarray(overhang, bool)
    out = free.astype(np.uint8)
    out[semantic == IGNORE] = IGNORE
    return out


@dataclass
class LabelSet:
    """Dense self-supervised labels of one omni frame.

    Attributes:
        semantic: ``(H, W)`` uint8 ids of ``SEMANTIC[:3]`` (floor / vertical / clutter) or
            ``IGNORE`` where there is no evidence.
        layout: ``(H, W)`` uint8 ids of :data:`omnideep.classes.LAYOUT` from the fitted plane
            normal in the robot frame, ``IGNORE`` where unknown (no plane, or no evidence).
        confidence: ``(H, W)`` float32 in ``[0, 1]``; 0 wherever ``semantic`` is ``IGNORE``.
        overhang: ``(H, W)`` bool, floor pixels under something the robot would touch (not
            free), or ``None`` where the labeller does not tell.
    """

    semantic: np.ndarray
    layout: np.ndarray
    confidence: np.ndarray
    overhang: np.ndarray | None = None

    def __post_init__(self) -> None:
        shapes = {self.semantic.shape, self.layout.shape, self.confidence.shape}
        if self.overhang is not None:
            shapes.add(self.overhang.shape)
        if len(shapes) != 1 or self.semantic.ndim != 2:
            raise ValueError(
                "LabelSet arrays must share one (H, W) shape, got "
                f"semantic {self.semantic.shape}, layout {self.layout.shape}, confidence {self.confidence.shape}"
                + ("" if self.overhang is None else f", overhang {self.overhang.shape}")
            )
        if self.overhang is not None and self.overhang.dtype != np.bool_:
            raise ValueError(f"LabelSet overhang must be bool, got {self.overhang.dtype}")
        if self.semantic.dtype != np.uint8 or self.layout.dtype != np.uint8:
            raise ValueError(f"LabelSet semantic/layout must be uint8, got {self.semantic.dtype}/{self.layout.dtype}")
        if self.confidence.dtype != np.float32:
            raise ValueError(f"LabelSet confidence must be float32, got {self.confidence.dtype}")

    @property
    def freespace(self) -> np.ndarray:
        """``(H, W)`` uint8: 1 free floor, 0 obstacle (or floor under an overhang), ``IGNORE``
        unknown."""
        return freespace_from_semantic(self.semantic, self.overhang)

    @classmethod
    def empty(cls, height: int, width: int) -> LabelSet:
        """All pixels unknown."""
        return cls(
            semantic=np.full((height, width), IGNORE, np.uint8),
            layout=np.full((height, width), IGNORE, np.uint8),
            confidence=np.zeros((height, width), np.float32),
        )
