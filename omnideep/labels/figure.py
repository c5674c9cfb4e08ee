"""The label figure: RGB | self-supervised labels | ground truth, for several frames."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from omnideep.classes import SEMANTIC
from omnideep.data.contact_sheet import SEMANTIC_COLORS, colorize
from omnideep.data.manifest import read_manifest
from omnideep.data.shards import read_shard
from omnideep.io import atomic_write_bytes
from omnideep.labels.dataset import label_shard_path, read_label_shard

__all__ = ["write_label_figure"]

#: Opacity of label colours over the RGB image; unlabelled pixels are dimmed.
ALPHA = 0.6


def _overlay(rgb: np.ndarray, labels: np.ndarray) -> np.ndarray:
    base = rgb.astype(np.float64) / 255.0
    color, labelled = colorize(labels, SEMANTIC_COLORS)
    return np.where(labelled[..., None], (1 - ALPHA) * base + ALPHA * color, 0.3 * base)


def write_label_figure(data: Path, labels: Path, out: Path, *, frames: int = 6, title: str = "") -> Path:
    """Write a PNG with one row per frame: omni RGB, its self-supervised semantic labels
    (unknown pixels dimmed) and the renderer's ground truth.

    Args:
        data: the dataset folder.
        labels: its label folder (``omnideep labels --out``).
        out: PNG path.
        frames: rows; frames are taken evenly across the shards.
        title: figure title.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    manifest = read_manifest(Path(data))
    shards = manifest["shards"]
    picks = np.unique(np.linspace(0, len(shards) - 1, frames).round().astype(int))
    rows = []
    for i, s in enumerate(picks):
        shard = shards[int(s)]
        frs = read_shard(Path(data) / shard["file"])
        lab = read_label_shard(label_shard_path(Path(labels), shard["index"]))
        k = (len(frs) // 2 + i * 7) % len(frs)
        f = frs[k]
        rows.append((f, lab["semantic"][k], f"shard {shard['index']} frame {k}"))

    fig = Figure(figsize=(9, 3 * len(rows) + 0.6))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(rows), 3, squeeze=False)
    for r, (f, sem, name) in enumerate(rows):
        gt = np.where(f.omni_valid, f.omni_semantic, 255).astype(np.uint8)
        for c, (img, head) in enumerate(
            [
                (f.omni_rgb / 255.0, "omni RGB"),
                (_overlay(f.omni_rgb, sem), "self-supervised labels"),
                (_overlay(f.omni_rgb, gt), "ground truth (evaluation only)"),
            ]
        ):
            ax = axes[r, c]
            ax.imshow(img, interpolation="nearest")
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(head, fontsize=10)
            if c == 0:
                ax.set_ylabel(name, fontsize=8)
    handles = [Patch(color=SEMANTIC_COLORS[i], label=n) for i, n in enumerate(SEMANTIC)]
    fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=9, frameon=False)
    if title:
        fig.suptitle(title, fontsize=11)
    fig.tight_layout(rect=(0, 0.04, 1, 0.97))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80, metadata={"Software": None})
    atomic_write_bytes(Path(out), buf.getvalue())
    return Path(out)
