"""Histogram backprojection with a short-term memory of colour models (thesis 2.3.2, 3.3.5).

Named steps:

1. **colour_bins**: each pixel's 2D colour quantised to ``bins x bins`` cells, in the
   hue-saturation plane of HSV (``"hs"``) or the normalised red-green plane (``"rg"``:
   ``r = R / (R + G + B)``, ``g = G / (R + G + B)``);
2. **colour_histogram**: the normalised 2D histogram of a pixel set (sums to 1);
3. **backproject** (eq. 2.3.1): ``B(u, v) = min(M(c(u, v)) / H(c(u, v)), 1)``, ``M`` the
   model, ``H`` the histogram of the current frame;
4. **intersection** (eq. 2.3.3): ``d(M1, M2) = sum min(M1, M2)`` (1 exact match, 0 none);
5. :class:`ModelMemory`: the models of one class. A new observation updates the most
   similar stored model by an exponential moving average (eq. 2.3.2, ``alpha = 0.6``) when
   their intersection is at least ``new_model_below`` (0.4), else starts a new model
   (replacing the oldest when ``capacity`` models are stored: 5 for obstacles, 2 for the
   floor); models matched by none of the last ``max_unused`` (30) frames are dropped. A class
   is scored by its best model (eq. 3.3.5).
"""

from __future__ import annotations

from typing import Any, Literal

import cv2
import numpy as np

__all__ = [
    "ColourSpace",
    "COLOUR_SPACES",
    "colour_bins",
    "colour_histogram",
    "backproject",
    "intersection",
    "ModelMemory",
]

ColourSpace = Literal["hs", "rg"]
#: The two colour planes of the thesis.
COLOUR_SPACES: tuple[str, ...] = ("hs", "rg")


def colour_bins(rgb: np.ndarray, space: ColourSpace, bins: int = 32) -> np.ndarray:
    """Histogram cell of every pixel.

    Args:
        rgb: ``(H, W, 3)`` uint8 image.
        space: ``"hs"`` (hue, saturation of HSV) or ``"rg"`` (normalised red, green).
        bins: cells per axis (thesis: 32).

    Returns:
        ``(H, W)`` int64 cell index ``i * bins + j`` in ``[0, bins * bins)``.
    """
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be (H, W, 3) uint8, got {rgb.shape} {rgb.dtype}")
    if space == "hs":
        hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)  # H in [0, 180), S in [0, 255]
        a = hsv[..., 0].astype(np.int64) * bins // 180
        b = hsv[..., 1].astype(np.int64) * bins // 256
    elif space == "rg":
        x = rgb.astype(np.float64)
        s = x.sum(axis=2) + 1e-9
        a = np.minimum((x[..., 0] / s * bins).astype(np.int64), bins - 1)
        b = np.minimum((x[..., 1] / s * bins).astype(np.int64), bins - 1)
    else:
        raise ValueError(f"unknown colour space {space!r} (known: {list(COLOUR_SPACES)})")
    return np.clip(a, 0, bins - 1) * bins + np.clip(b, 0, bins - 1)


def colour_histogram(cells: np.ndarray, mask: np.ndarray, bins: int = 32) -> np.ndarray:
    """Normalised histogram ``(bins, bins)`` float64 of ``cells[mask]`` (zeros if empty)."""
    if cells.shape != mask.shape:
        raise ValueError(f"cells {cells.shape} and mask {mask.shape} differ in shape")
    counts = np.bincount(cells[mask].ravel(), minlength=bins * bins).astype(np.float64)
    total = counts.sum()
    return (counts / total if total > 0 else counts).reshape(bins, bins)


def backproject(model: np.ndarray, frame_hist: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Eq. 2.3.1: ``min(M(c) / H(c), 1)`` per pixel.

    Args:
        model: ``(bins, bins)`` normalised reference model ``M``.
        frame_hist: ``(bins, bins)`` normalised histogram ``H`` of the current frame.
        cells: ``(H, W)`` cell indices (:func:`colour_bins`).

    Returns:
        ``(H, W)`` float32 in ``[0, 1]`` (0 where the frame has no pixel of that colour).
    """
    if model.shape != frame_hist.shape:
        raise ValueError(f"model {model.shape} and frame histogram {frame_hist.shape} differ in shape")
    m, h = model.ravel(), frame_hist.ravel()
    ratio = np.where(h > 0, np.minimum(m / np.where(h > 0, h, 1.0), 1.0), 0.0)
    return ratio[cells].astype(np.float32)


def intersection(m1: np.ndarray, m2: np.ndarray) -> float:
    """Eq. 2.3.3: ``sum min(M1, M2)`` of two normalised histograms (1 = exact match)."""
    return float(np.minimum(m1, m2).sum())


class ModelMemory:
    """The short-term memory of the colour models of one class (see the module docstring).

    Args:
        capacity: most models kept (thesis: 5 obstacle, 2 floor).
        alpha: EMA smoothing factor of eq. 2.3.2 (thesis 0.6, weight of the new histogram).
        new_model_below: intersection under which a new model starts (thesis 0.4).
        max_unused: frames after which a model no observation matched is dropped (thesis 30).
    """

    def __init__(self, capacity: int, *, alpha: float = 0.6, new_model_below: float = 0.4, max_unused: int = 30) -> None:
        if capacity < 1 or not 0 < alpha <= 1 or not 0 <= new_model_below <= 1 or max_unused < 1:
            raise ValueError(
                f"ModelMemory: need capacity >= 1, 0 < alpha <= 1, 0 <= new_model_below <= 1, max_unused >= 1; "
                f"got {capacity}, {alpha}, {new_model_below}, {max_unused}"
            )
        self.capacity = capacity
        self.alpha = alpha
        self.new_model_below = new_model_below
        self.max_unused = max_unused
        self.models: list[np.ndarray] = []
        self.created: list[int] = []
        self.last_used: list[int] = []
        self.clock = 0

    def __len__(self) -> int:
        return len(self.models)

    def observe(self, hist: np.ndarray) -> int:
        """Take one frame's histogram of the class (normalised; skipped if empty) and advance
        the clock one frame. Returns the index of the model it updated or created (-1 if
        skipped)."""
        self.clock += 1
        index = -1
        if hist.sum() > 0:
            scores = [intersection(hist, m) for m in self.models]
            best = int(np.argmax(scores)) if scores else -1
            if best >= 0 and scores[best] >= self.new_model_below:
                self.models[best] = self.alpha * hist + (1.0 - self.alpha) * self.models[best]
                self.last_used[best] = self.clock
                index = best
            else:
                if len(self.models) >= self.capacity:
                    oldest = int(np.argmin(self.created))
                    for lst in (self.models, self.created, self.last_used):
                        del lst[oldest]
                self.models.append(hist.astype(np.float64).copy())
                self.created.append(self.clock)
                self.last_used.append(self.clock)
                index = len(self.models) - 1
        # Drop models no observation matched in the last max_unused frames (never the one just used).
        keep = [k for k in range(len(self.models)) if self.clock - self.last_used[k] < self.max_unused or k == index]
        if len(keep) < len(self.models):
            index = keep.index(index) if index in keep else -1
            self.models = [self.models[k] for k in keep]
            self.created = [self.created[k] for k in keep]
            self.last_used = [self.last_used[k] for k in keep]
        return index

    def backproject(self, frame_hist: np.ndarray, cells: np.ndarray) -> np.ndarray:
        """Eq. 3.3.5: the best match over the stored models, ``(H, W)`` float32 (0 if empty)."""
        if not self.models:
            return np.zeros(cells.shape, np.float32)
        out = backproject(self.models[0], frame_hist, cells)
        for m in self.models[1:]:
            np.maximum(out, backproject(m, frame_hist, cells), out=out)
        return out

    def get_state(self) -> dict[str, Any]:
        return {
            "models": np.stack(self.models) if self.models else np.zeros((0, 1, 1)),
            "created": list(self.created),
            "last_used": list(self.last_used),
            "clock": self.clock,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.models = [np.asarray(m, np.float64) for m in state["models"]]
        self.created = [int(c) for c in state["created"]]
        self.last_used = [int(c) for c in state["last_used"]]
        self.clock = int(state["clock"])
