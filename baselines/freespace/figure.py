"""A figure like thesis figs. 2.9 and 3.5: input, experts, combiners and P / I / J maps.

One row per chosen frame: the omni input, the ground-truth free space, the floor posterior of
each expert and each combiner of the ensemble, and the preference ``P``, conflict ``I`` and
ignorance ``J`` of the watershed-region ensemble (thesis 3.4). The sequence is run from its
first frame up to each chosen frame so that the colour models and seeds carry over as on the
robot. For simulated data only (real images must not be written into the repository).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from omnideep.data.labelled import LabelledDataset, groundtruth_targets

from ..interface import load_baseline
from ..uncertainty.fuzzy import preference_of
from .ensemble import COMBINERS, EXPERTS, ExpertEnsemble

__all__ = ["write_freespace_figure"]


def _ensemble_of(model_path: Path) -> ExpertEnsemble:
    from . import METHODS

    model, _ = load_baseline(model_path, METHODS)
    ensemble = getattr(model, "ensemble", None)
    if not isinstance(ensemble, ExpertEnsemble):
        raise ValueError(f"{model_path}: method {model.method!r} has no ensemble of experts to draw (use e.g. stacked or fuzzy)")
    return ensemble


def write_freespace_figure(model_path: Path, data: Path, frames: Sequence[int], out: Path) -> Path:
    """Draw the figure for dataset frames ``frames`` (indices in recording order) into ``out``.

    Args:
        model_path: a saved ensemble-based free-space model (any ensemble method or fuzzy).
        data: a simulated dataset folder.
        frames: dataset frame indices, one row each.
        out: PNG path (written atomically).
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from omnideep.io import atomic_write_bytes

    if not frames:
        raise ValueError("figure: no frames chosen")
    ensemble = _ensemble_of(Path(model_path))
    dataset = LabelledDataset(data, "groundtruth", max_frames=max(frames) + 1)
    if max(frames) >= len(dataset):
        raise ValueError(f"figure: frame {max(frames)} is beyond the {len(dataset)} frames of {data}")
    wanted = set(frames)
    rows = []
    start = 0
    for sequence in dataset.sequences():
        indices = range(start, start + len(sequence))
        chosen = [j for j in indices if j in wanted]
        if chosen:  # run only sequences holding a chosen frame, from their start
            ensemble.reset()
            for j, (frame, _) in zip(indices, sequence[: chosen[-1] - start + 1], strict=False):
                result = ensemble.step(frame)
                if j in wanted:
                    rows.append((j, frame, result, preference_of(result, "watershed")))
        start += len(sequence)
    columns = ["input", "ground truth", *EXPERTS, *COMBINERS, "P (ws)", "I (ws)", "J (ws)"]
    fig, axes = plt.subplots(len(rows), len(columns), figsize=(1.6 * len(columns), 1.75 * len(rows)), squeeze=False)
    for r, (k, frame, result, ps) in enumerate(rows):
        valid = result.valid
        gt = groundtruth_targets(frame).freespace.astype(np.float32)
        gt[gt == 255] = np.nan
        images = [frame.omni_rgb, gt, *(result.prob[n] for n in (*EXPERTS, *COMBINERS)), ps.p_ij, ps.conflict, np.clip(ps.ignorance, 0, 1)]
        for c, (ax, img) in enumerate(zip(axes[r], images, strict=True)):
            if c == 0:
                ax.imshow(img)
                ax.set_ylabel(f"frame {k}", fontsize=7)
            else:
                ax.imshow(np.where(valid, img, np.nan), cmap="viridis" if c >= len(columns) - 3 else "gray", vmin=0, vmax=1)
            ax.set_xticks([])
            ax.set_yticks([])
            if r == 0:
                ax.set_title(columns[c], fontsize=7)
    fig.suptitle("free space: P(floor) of each expert and combiner (white = floor); fuzzy P / I / J of the watershed-region ensemble", fontsize=8)
    fig.tight_layout()
    import io

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    out = Path(out)
    atomic_write_bytes(out, buf.getvalue())
    return out
