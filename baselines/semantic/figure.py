"""Figures like thesis Figs. 4.12 and 5.8: input, classification (label opacity = posterior of
the chosen class), ground truth. Semantic: green floor, blue vertical, red clutter; layout:
red plane-x, green plane-y, blue plane-z (the axis colours of Fig. 5.4). Simulated frames only."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from omnideep.classes import IGNORE

__all__ = ["SEMANTIC_COLOURS", "LAYOUT_COLOURS", "overlay", "semantic_figure"]

#: RGB (0..1) of floor, vertical, clutter as in the thesis's figures.
SEMANTIC_COLOURS = np.array([[0.1, 0.8, 0.1], [0.1, 0.3, 0.95], [0.9, 0.1, 0.1]])
#: RGB (0..1) of plane-x, plane-y, plane-z.
LAYOUT_COLOURS = np.array([[0.9, 0.1, 0.1], [0.1, 0.8, 0.1], [0.1, 0.3, 0.95]])


def overlay(rgb: np.ndarray, ids: np.ndarray, alpha: np.ndarray, colours: np.ndarray = SEMANTIC_COLOURS) -> np.ndarray:
    """``(H, W, 3)`` float image: class ``colours`` blended over ``rgb`` with per-pixel ``alpha``."""
    base = np.asarray(rgb, np.float64) / 255.0
    known = ids != IGNORE
    colour = np.zeros_like(base)
    colour[known] = colours[ids[known]]
    a = np.where(known, np.clip(alpha, 0.0, 1.0), 0.0)[..., None]
    return (1 - a) * base + a * colour


def semantic_figure(model, frames: list, path: str | Path) -> Path:
    """Rows of (input, prediction with posterior opacity, ground truth) for ``frames``, for a
    semantic or a layout model (``model.output`` picks the targets and colours), written
    atomically in the format of the path's suffix (``.png``, ``.jpg``)."""
    import io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omnideep.data.labelled import groundtruth_targets
    from omnideep.io import atomic_write_bytes

    fig, axes = plt.subplots(len(frames), 3, figsize=(7.5, 2.5 * len(frames)), squeeze=False)
    for row, frame in zip(axes, frames, strict=True):
        key = getattr(model, "output", "semantic")
        colours = LAYOUT_COLOURS if key == "layout" else SEMANTIC_COLOURS
        out = model.predict(frame)
        ids = out[key]
        conf = np.take_along_axis(out[f"{key}_prob"], np.where(ids == IGNORE, 0, ids)[None].astype(np.int64), 0)[0]
        gt = getattr(groundtruth_targets(frame), key)
        panels = (frame.omni_rgb / 255.0, overlay(frame.omni_rgb, ids, conf, colours), overlay(frame.omni_rgb, gt, np.full(gt.shape, 0.8), colours))
        for ax, img, title in zip(row, panels, ("input", "classification (opacity = posterior)", "ground truth"), strict=True):
            ax.imshow(img)
            ax.set_axis_off()
            ax.set_title(title, fontsize=8)
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix.lstrip(".").lower() or "png", dpi=90)
    plt.close(fig)
    path = Path(path)
    atomic_write_bytes(path, buf.getvalue())
    return path
