"""How sensor noise changes the quality of the self-supervised labels.

The thesis notes that its PMD labels were noisier than hand labels. Here the same frames are
labelled again with the depth sensor's noise scaled: for the range camera, its depth image
is re-rendered from the frame's true pose in the frame's building with the noise std
``a + b z + c z^2`` and the dropout rate multiplied by each ``scale`` (0 = a perfect sensor,
1 = the rig's PMD model); for the omni-depth source, the labeller's own range noise is
scaled the same way. Every label set is scored against the renderer's ground truth with
:class:`omnideep.metrics.LabelQuality`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.classes import IGNORE, SEMANTIC
from omnideep.data.config import DatasetConfig
from omnideep.data.labelled import LabelledDataset
from omnideep.metrics import LabelQuality

__all__ = ["noise_study"]

_CLASSES = SEMANTIC[:3]


def _evenly(n_total: int, n: int) -> list[int]:
    return sorted({int(i) for i in np.linspace(0, n_total - 1, min(n, n_total))})


def noise_study(
    data: str | Path,
    source: str,
    *,
    frames: int = 64,
    scales: Sequence[float] = (0.0, 1.0, 2.0),
    seed: int = 0,
    progress: Callable[[int], None] | None = None,
) -> dict[str, Any]:
    """Label ``frames`` evenly spaced frames of ``data`` at each noise ``scale`` and score them.

    Args:
        data: a complete dataset folder.
        source: ``"rangecam"`` or ``"omnidepth"``.
        frames: frames to label per scale.
        scales: multipliers of the sensor's noise (and, for the range camera, dropouts).
        seed: seed of the re-rendered noise.
        progress: called with 1 after each labelled frame.

    Returns:
        ``{"source", "frames", "scales": [{"scale", "semantic": {class: {precision, recall,
        coverage, support}}, "noise": {...}}]}``.
    """
    from omnideep.data.generate import SplitWorld

    dataset = LabelledDataset(data, "groundtruth")
    config = DatasetConfig.from_dict(dataset.manifest["config"], source="manifest.json config")
    rig = config.rig
    picked = set(_evenly(len(dataset), frames))
    chosen = [item[0] for k, item in enumerate(dataset) if k in picked]
    world = SplitWorld(config, nthreads=0, cache=1)
    rows = []
    for scale in scales:
        if scale < 0:
            raise ValueError(f"noise scales must be >= 0, got {scale}")
        quality = LabelQuality(_CLASSES)
        noise: dict[str, float]
        if source == "rangecam":
            from omnideep.labels.rangecam import rangecam_labels
            from omnideep.sim.rangecam import render_range_camera

            rc = rig.rangecam
            scaled = dataclasses.replace(
                rc,
                noise_a=rc.noise_a * scale,
                noise_b=rc.noise_b * scale,
                noise_c=rc.noise_c * scale,
                dropout_rate=min(1.0, rc.dropout_rate * scale),
            )
            noise = {"std_at_2m_m": scaled.noise_a + 2 * scaled.noise_b + 4 * scaled.noise_c, "dropout_rate": scaled.dropout_rate}
            for k, frame in enumerate(chosen):
                sim = world._get(int(frame.extra["building"]))[1]
                rng = np.random.default_rng(np.random.SeedSequence([seed, k]))
                depth = render_range_camera(sim.scene, frame.pose, scaled, rng, reflectivity=sim.reflectivity)
                labels = rangecam_labels(dataclasses.replace(frame, rangecam_depth=depth), rig)
                _score(quality, labels.semantic, frame)
                if progress:
                    progress(1)
        elif source == "omnidepth":
            from omnideep.labels.omnidepth import OmniDepthConfig, omnidepth_labels

            base = OmniDepthConfig()
            cfg = dataclasses.replace(base, noise_std_m=base.noise_std_m * scale, noise_rel=base.noise_rel * scale)
            noise = {"std_at_2m_m": cfg.noise_std_m + 2 * cfg.noise_rel}
            for k, frame in enumerate(chosen):
                rng = np.random.default_rng(np.random.SeedSequence([seed, k]))
                labels = omnidepth_labels(frame, rig.camera, rig.camera_height, cfg, rng=rng)
                _score(quality, labels.semantic, frame)
                if progress:
                    progress(1)
        else:
            raise ValueError(f"unknown label source {source!r} (known: rangecam, omnidepth)")
        rows.append({"scale": float(scale), "noise": noise, "semantic": quality.result()})
    return {"source": source, "dataset": str(data), "frames": len(chosen), "scales": rows}


def _score(quality: LabelQuality, semantic: np.ndarray, frame: Any) -> None:
    gt = np.where(frame.omni_semantic < len(_CLASSES), frame.omni_semantic, IGNORE).astype(np.uint8)
    quality.update(semantic, gt, frame.omni_valid)
