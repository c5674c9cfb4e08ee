"""The main job over many unseen buildings, against the targets of the runtime issue.

Each building runs :func:`omnideep.runtime.job.run_job` (its own seed, the same mission and
settings otherwise); every second building also gets a kidnapped-robot trial halfway
through its localisation drive. The summary quotes each figure beside its target.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.runtime.config import RunConfig

__all__ = ["TARGETS", "bench_runs", "kidnap_frame", "localisation_figures", "summarise"]

#: Target per figure: (comparison, value).
TARGETS: dict[str, tuple[str, float]] = {
    "mission_success": (">=", 0.95),
    "collisions": ("<=", 0.0),
    "map_iou": (">=", 0.80),
    "loc_converged_within_5m_fraction": (">=", 0.90),
    "loc_rmse_m": ("<=", 0.15),
    "kidnap_recovered_fraction": (">=", 0.90),
    "loop_hz": (">=", 10.0),
    "mcl_update_ms": ("<=", 20.0),
}


def _median(values: Sequence[float | None]) -> float | None:
    v = [x for x in values if x is not None]
    return float(np.median(v)) if v else None


def kidnap_frame(index: int, steps: int) -> int | None:
    """The frame of the localisation drive at which building ``index`` of a benchmark is
    kidnapped: halfway in every second building (odd ``index``), None in the others and in
    drives of fewer than 20 frames."""
    return steps // 2 if index % 2 == 1 and steps >= 20 else None


def localisation_figures(runs: Sequence[dict[str, Any]]) -> dict[str, float | None]:
    """The global-localisation figures of per-building metrics: the fraction converged
    within 5 m of travel, the medians of the distance to convergence and of the RMSE after
    it, the fraction of converged runs whose RMSE exceeds 0.15 m, the fraction of kidnaps
    recovered and the median MCL update time."""
    kid = [r["loc_kidnapped"] for r in runs if r.get("loc_kidnapped")]
    rmse = [r["loc_rmse_m"] for r in runs if r["loc_rmse_m"] is not None]
    return {
        "loc_converged_within_5m_fraction": float(
            np.mean([r["loc_converged_after_m"] is not None and r["loc_converged_after_m"] <= 5.0 for r in runs])
        ),
        "loc_converged_after_m": _median([r["loc_converged_after_m"] for r in runs]),
        "loc_rmse_m": _median(rmse),
        "loc_rmse_above_0.15m_fraction": float(np.mean(np.asarray(rmse) > 0.15)) if rmse else None,
        "kidnap_recovered_fraction": float(np.mean([k["recovered"] for k in kid])) if kid else None,
        "mcl_update_ms": _median([r["mcl_update_ms"]["median"] for r in runs]),
    }


def summarise(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Aggregate per-building metrics and compare them with :data:`TARGETS`."""
    if not runs:
        raise ValueError("no runs to summarise")
    kid = [r["loc_kidnapped"] for r in runs if r.get("loc_kidnapped")]
    # Behaviors tried again after a failed attempt (ArbiterConfig.retries), and of those the
    # ones that then succeeded: what the retry adds to mission_success.
    retried = [b for r in runs for b in r.get("behaviors", []) if b.get("retried")]
    figures: dict[str, float | None] = {
        "mission_success": float(np.mean([r["mission_success"] for r in runs])),
        "behaviors_retried": float(len(retried)),
        "behaviors_succeeded_on_retry": float(sum(bool(b["success"]) for b in retried)),
        "collisions": float(np.sum([r["collisions"] for r in runs])),
        "map_iou": float(np.mean([r["map_iou"] for r in runs])),
        "laser_map_iou": float(np.mean([r["laser_map_iou"] for r in runs])),
        "semantic_map_accuracy": _median([r["semantic_map_accuracy"] for r in runs]),
        **localisation_figures(runs),
        "loop_hz": _median([r["loop_hz"] for r in runs]),
    }
    table = {}
    for name, (op, target) in TARGETS.items():
        value = figures.get(name)
        met = None if value is None else (value >= target if op == ">=" else value <= target)
        table[name] = {"value": value, "target": f"{op} {target:g}", "met": met}
    return {"buildings": len(runs), "kidnap_trials": len(kid), "figures": figures, "targets": table}


def bench_runs(
    config: RunConfig,
    out: Path,
    *,
    buildings: int = 20,
    first_seed: int = 10_000,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Run the job in ``buildings`` unseen buildings (seeds ``first_seed ...``) into
    ``out/building-NNN`` and return :func:`summarise` of them plus the per-building metrics."""
    from omnideep.runtime.job import run_job

    if buildings < 1:
        raise ValueError(f"buildings must be >= 1, got {buildings}")
    runs = []
    for k in range(buildings):
        cfg = dataclasses.replace(
            config, seed=first_seed + k, kidnap_at=kidnap_frame(k, config.localisation_steps)
        )
        metrics = run_job(cfg, Path(out) / f"building-{k:03d}")
        runs.append(metrics)
        if progress is not None:
            progress(k + 1, buildings, metrics)
    summary = summarise(runs)
    summary["runs"] = [
        {key: r[key] for key in ("building_seed", "mission_success", "collisions", "map_iou", "laser_map_iou",
                                 "semantic_map_accuracy", "loc_converged_after_m", "loc_rmse_m", "loc_kidnapped",
                                 "loop_hz")}
        for r in runs
    ]
    return summary
