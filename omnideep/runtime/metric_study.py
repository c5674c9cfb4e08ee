"""Calibrated camera model against the thesis's laser-fitted regression (8.3.2), measured.

:func:`metric_study` renders frames at random waypoints of training buildings, pairs the
learned free space's border radius with the laser's floor distance on every beam
(:mod:`omnideep.mapping.range_regression`), fits the robust regression on ``fit_frames``
frames (the thesis: 50 images x 180 beams), and scores the regression and the calibrated
model on ``test_frames`` frames of other, unseen buildings: the absolute range error per
beam against the laser (median, 75th percentile, fraction within 0.1 m).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from omnideep.runtime.config import RunConfig

__all__ = ["collect_pairs", "metric_study"]


def collect_pairs(
    config: RunConfig,
    seeds: Sequence[int],
    frames: int,
    *,
    rng_seed: int = 0,
    progress: Callable[[int, int], None] | None = None,
) -> dict[str, np.ndarray]:
    """Border radius (pixels, the model's floor probability), laser floor distance (metres)
    and the calibrated model's distance (metres) of every laser return in ``frames`` frames
    spread over the buildings ``seeds``: ``{"radius", "laser", "calibrated"}``, each ``(N,)``."""
    from omnideep.export.runtime import PerceptionRuntime
    from omnideep.mapping.range_regression import (
        beam_directions,
        border_radii,
        calibrated_ranges,
        floor_pixels,
        laser_targets,
    )
    from omnideep.runtime.perception import OnnxPerception
    from omnideep.sim.building import generate_building
    from omnideep.sim.laser import laser_azimuths
    from omnideep.sim.simulator import Simulator

    rig = config.rig
    runtime = PerceptionRuntime(config.model_path, camera=rig.camera, threads=config.threads)
    perception = OnnxPerception(runtime, rig.camera, rig.camera_height)
    camera = rig.camera
    azimuths = laser_azimuths(rig.laser)
    # search the border between the robot's footprint and the image's edge
    centre, _ = beam_directions(camera, rig.camera_height, np.zeros(1))
    r_min = float(np.linalg.norm(floor_pixels(camera, rig.camera_height, [0.35, 0.0])[0] - centre))
    r_max = 0.5 * min(camera.width, camera.height)
    rng = np.random.default_rng(rng_seed)
    out: dict[str, list[np.ndarray]] = {"radius": [], "laser": [], "calibrated": []}
    per_building = max(1, math.ceil(frames / len(seeds)))
    done = 0
    for seed in seeds:
        building = generate_building(config.building, seed=int(seed), style=config.style)
        sim = Simulator(building, rig, nthreads=1)
        wp = np.asarray(building.waypoints, np.float64)
        for _ in range(per_building):
            if done >= frames:
                break
            k = int(rng.integers(len(wp)))
            pose = np.array([wp[k, 0], wp[k, 1], rng.uniform(-math.pi, math.pi)])
            frame = sim.render(pose, odometry=np.zeros(3), time=0.0, index=done, rng=rng.spawn(1)[0])
            p_floor = perception.floor_probability(perception.outputs(frame))
            az, dist = laser_targets(
                np.asarray(frame.laser), azimuths, mount_x=rig.laser.mount_x, max_range=rig.laser.max_range
            )
            c, dirs = beam_directions(camera, rig.camera_height, az)
            radius = border_radii(p_floor, c, dirs, r_min, r_max)
            out["radius"].append(radius)
            out["laser"].append(dist)
            out["calibrated"].append(calibrated_ranges(camera, rig.camera_height, c, dirs, radius))
            done += 1
            if progress is not None:
                progress(done, frames)
    return {k: np.concatenate(v) if v else np.zeros(0) for k, v in out.items()}


def _errors(predicted: np.ndarray, laser: np.ndarray) -> dict[str, float]:
    err = np.abs(predicted - laser)
    err = err[np.isfinite(err)]
    return {
        "beams": int(len(err)),
        "median_abs_m": float(np.median(err)),
        "p75_abs_m": float(np.percentile(err, 75)),
        "within_0.1m": float(np.mean(err <= 0.1)),
    }


def metric_study(
    config: RunConfig,
    *,
    fit_seeds: Sequence[int],
    test_seeds: Sequence[int],
    fit_frames: int = 50,
    test_frames: int = 50,
    progress: Callable[[str, int, int], None] | None = None,
) -> tuple[dict[str, Any], Any]:
    """Fit the regression on ``fit_frames`` frames of ``fit_seeds`` and compare it with the
    calibrated model on ``test_frames`` frames of ``test_seeds`` (see the module docstring).

    Returns:
        The figures (JSON-ready) and the fitted :class:`~omnideep.mapping.range_regression.RangeRegression`.
    """
    from omnideep.mapping.range_regression import fit_range_regression

    if set(fit_seeds) & set(test_seeds):
        raise ValueError(f"fit and test buildings overlap: {sorted(set(fit_seeds) & set(test_seeds))}")
    tick = (lambda phase: None) if progress is None else (lambda phase: lambda k, n: progress(phase, k, n))
    train = collect_pairs(config, fit_seeds, fit_frames, rng_seed=1, progress=tick("fit"))
    test = collect_pairs(config, test_seeds, test_frames, rng_seed=2, progress=tick("test"))
    regression = fit_range_regression(train["radius"], train["laser"])
    return {
        "regression": {"coef": list(regression.coef), "r_min": regression.r_min, "r_max": regression.r_max,
                       "inliers": regression.inliers, "samples": regression.samples},
        "fit": {"seeds": list(map(int, fit_seeds)), "frames": fit_frames, "pairs": int(np.isfinite(train["radius"]).sum())},
        "test": {"seeds": list(map(int, test_seeds)), "frames": test_frames},
        "calibrated": _errors(test["calibrated"], test["laser"]),
        "regression_errors": _errors(regression.range_of(test["radius"]), test["laser"]),
    }, regression
