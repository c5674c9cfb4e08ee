"""``omnideep run``'s job: build the world, run the mission, localise, write the results.

Outputs in ``OUT``:

    metrics.json          the figures of the run (see :func:`run_job`)
    map.pgm, map.yaml     the occupancy map, nav2 / map_server format
    occupancy.png         the occupancy map; semantic_map.png the place map (figure 8.8)
    trajectory.png        the mission's path and the localisation run's truth and estimates
    run.mcap              images, poses, odometry, commands, occupancy grid, status messages
                          (Foxglove's JSON schemas; readable without ROS)
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.runtime.config import RunConfig

__all__ = ["run_job", "build_perception", "localisation_phase"]


def build_perception(config: RunConfig, building: Any) -> Any:
    """The run's perception: the ONNX model (its camera checked against the rig) or the
    renderer's ground truth."""
    rig = config.rig
    if config.perception == "groundtruth":
        from omnideep.navigation.ground_truth import GroundTruthPerception

        return GroundTruthPerception(
            building, rig.camera, rig.camera_height, size=config.birdseye_size, resolution=config.birdseye_resolution
        )
    from omnideep.export.runtime import PerceptionRuntime
    from omnideep.runtime.perception import OnnxPerception

    path = config.model_path
    if not path.is_file():
        raise ValueError(
            f"{path}: no ONNX perception model (train and export one, see docs/training.md, "
            "or run with perception: groundtruth)"
        )
    runtime = PerceptionRuntime(path, camera=rig.camera, threads=config.threads)
    regression = None
    if config.range_regression is not None:
        from omnideep.mapping.range_regression import RangeRegression

        regression = RangeRegression.load(config.range_regression)
    return OnnxPerception(
        runtime, rig.camera, rig.camera_height, size=config.birdseye_size, resolution=config.birdseye_resolution,
        range_regression=regression, free_threshold=config.free_threshold,
        mirror_average=config.mirror_average,
    )


def localisation_phase(
    config: RunConfig,
    world: Any,
    perception: Any,
    occupancy: np.ndarray,
    known_free: np.ndarray,
    spec: Any,
    trajectory: Any,
    progress: Callable[[int, str], None] | None = None,
) -> tuple[Any, str]:
    """The job's global localisation on a map, from a new unknown start.

    Args:
        config: the run config (``mcl``, ``particles``, the drive, convergence,
            ``kidnap_at`` and the local grids' inverse sensor model,
            :meth:`RunConfig.map_inverse_sensor`; its ``seed`` seeds the particle filter).
        world: the simulated robot (:class:`omnideep.runtime.loop.World`); its generator
            draws the start.
        perception: frames to percepts.
        occupancy: ``(rows, cols)`` the map's occupancy probabilities.
        known_free: ``(rows, cols)`` bool, the map's known free cells: the new start (and
            the kidnap) lie there, since a robot put where it never mapped cannot match its
            view against the map.
        spec: the map's grid (:class:`omnideep.mapping.occupancy.GridSpec`).
        trajectory: ``(T, 3)`` the mission's poses, the route the ``path`` drive replays.
        progress: called with ``(step, status line)`` each frame.

    Returns:
        The :class:`omnideep.runtime.loop.LocalisationOutcome`, and the drive it used:
        ``"path"`` (the mission's route replayed) or ``"wander"`` (also for a route of one
        pose).
    """
    from omnideep.mapping.mcl import MonteCarloLocalizer
    from omnideep.navigation.avoidance import ObstacleAvoidance
    from omnideep.runtime.loop import localise, start_pose_random
    from omnideep.runtime.path_drive import RouteReplay

    mcl_rng = np.random.default_rng(np.random.SeedSequence([config.seed, 11]))
    localizer = MonteCarloLocalizer(
        occupancy, spec, dataclasses.replace(config.mcl, num_particles=config.particles), rng=mcl_rng
    )

    def mapped(xy: np.ndarray) -> np.ndarray:
        j, i, inside = spec.cell_of(xy)
        return inside & known_free[j, i]

    drive = None
    if config.localisation_drive == "path" and len(trajectory) > 1:
        drive = RouteReplay(np.asarray(trajectory), config.localisation_steps)
    start = start_pose_random(world, mapped) if drive is None else drive.start(world.rng, mapped)
    nav = config.navigation
    outcome = localise(
        world, perception, localizer, ObstacleAvoidance(nav.avoidance, nav.limits),
        start=start, rig=config.rig, drive=drive, rate_hz=config.rate_hz,
        steps=config.localisation_steps, speed=config.localisation_speed,
        converged_within=config.converged_within, converged_frames=config.converged_frames,
        converged_yaw_within=config.converged_yaw_within,
        kidnap_at=config.kidnap_at, mapped=mapped, inverse_sensor=config.map_inverse_sensor(),
        progress=progress,
    )
    return outcome, ("path" if drive is not None else "wander")


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"median": None, "p90": None}
    a = np.asarray(values)
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90))}


def run_job(
    config: RunConfig,
    out: Path,
    *,
    progress: Callable[[str, int, int, str], None] | None = None,
) -> dict[str, Any]:
    """Run the main job and write its outputs into ``out``.

    Returns:
        The metrics (also written to ``out/metrics.json``): ``mission_success`` (fraction
        of high-level behaviors that ended in the commanded place), ``collisions``,
        ``map_iou`` (occupancy vs the floor plan, on known cells), ``laser_map_iou`` (vision
        map vs the laser map of the same run, on cells both know), ``semantic_map_accuracy``,
        ``loc_converged_after_m`` (metres travelled before the global estimate converged,
        null if it never did), ``loc_rmse_m`` (after convergence), ``loop_hz`` (perception +
        behaviors + mapping per frame, median), ``mcl_update_ms`` (median), plus details.
    """
    from omnideep.io import atomic_write_text
    from omnideep.mapping.mcap_log import McapLog
    from omnideep.mapping.nav2 import write_nav2_map
    from omnideep.mapping.occupancy import (
        OccupancyGrid,
        ground_truth_free,
        map_iou,
    )
    from omnideep.mapping.render import (
        draw_trajectories,
        occupancy_image,
        semantic_image,
        write_png,
    )
    from omnideep.mapping.semantic_map import SemanticMap, semantic_accuracy
    from omnideep.navigation.missions import navigator
    from omnideep.runtime.loop import (
        World,
        map_spec,
        run_mission,
        start_pose,
    )
    from omnideep.sim.building import generate_building
    from omnideep.sim.simulator import Simulator

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t_start = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence([config.seed, 7]))
    building = generate_building(config.building, seed=config.seed, style=config.style)
    world = World(building, Simulator(building, config.rig, nthreads=1), rng)
    perception = build_perception(config, building)
    nav = config.navigation
    arbiter = navigator(config.mission, nav)
    spec = map_spec(building, config.map_resolution)
    occupancy = OccupancyGrid(spec, config.map_occupancy())
    laser_map, semantic = OccupancyGrid(spec), SemanticMap(spec)

    def tick(phase: str, total: int) -> Callable[[int, str], None] | None:
        return None if progress is None else (lambda step, line: progress(phase, step + 1, total, line))

    start = start_pose(building, rng)
    with McapLog(out / "run.mcap") as log:
        mission = run_mission(
            world, perception, arbiter, start=start, occupancy=occupancy, laser_map=laser_map,
            semantic=semantic, rig=config.rig, rate_hz=config.rate_hz, max_steps=config.max_steps,
            local_size=config.birdseye_size, log=log, image_every=config.mcap_image_every, faults=config.faults,
            # The map's (and localisation's) view: the bird's-eye free space near the robot only.
            inverse_sensor=config.map_inverse_sensor(),
            progress=tick("mission", config.max_steps),
        )
        probs = occupancy.probabilities()
        log.grid(mission.steps / config.rate_hz, probs, spec)
        # Global localisation on the map just built, from a new unknown start.
        loc, drive = localisation_phase(
            config, world, perception, probs, occupancy.free_mask(), spec, mission.trajectory,
            progress=tick("localisation", config.localisation_steps),
        )
        for k, (truth, est) in enumerate(zip(loc.truth, loc.estimates, strict=True)):
            t = (mission.steps + k) / config.rate_hz
            log.pose(t, truth, topic="/localisation/truth")
            log.pose(t, est, topic="/localisation/estimate")

    truth_free = ground_truth_free(spec, building)
    vision_iou = map_iou(probs, occupancy.observed, truth_free)
    laser_probs = laser_map.probabilities()
    both = occupancy.observed & laser_map.observed
    laser_iou = map_iou(probs, both, laser_probs < 0.5)
    sem_labels = semantic.expanded(occupancy.free_mask())
    semantic_acc = semantic_accuracy(sem_labels, spec, building)

    write_nav2_map(out, probs, spec, observed=occupancy.observed)
    write_png(out / "occupancy.png", occupancy_image(probs, occupancy.observed, scale=2))
    write_png(out / "semantic_map.png", semantic_image(sem_labels, scale=2))
    traj = np.asarray(mission.trajectory)
    write_png(
        out / "trajectory.png",
        draw_trajectories(
            occupancy_image(probs, occupancy.observed, scale=2), spec,
            {name: np.asarray(path) for name, path in (
                ("mission", traj), ("localisation truth", loc.truth), ("localisation estimate", loc.estimates)
            ) if len(path)},
            scale=2,
        ),
    )
    behaviors = mission.behaviors
    step_ms = _stats(mission.step_ms)
    metrics: dict[str, Any] = {
        "mission": config.mission,
        "perception": config.perception,
        "model": str(config.model_path) if config.perception == "onnx" else None,
        "building_seed": config.seed,
        "style": config.style,
        "mission_success": float(np.mean([b["success"] for b in behaviors])) if behaviors else 0.0,
        "behaviors": behaviors,
        "collisions": int(mission.collisions),
        "contact_frames": int(mission.contact_frames),
        "map_iou": vision_iou.mean,
        "map_iou_free": vision_iou.free,
        "map_known_fraction": vision_iou.known_fraction,
        "laser_map_iou": laser_iou.mean,
        "semantic_map_accuracy": semantic_acc.accuracy,
        "semantic_map_coverage": semantic_acc.coverage,
        "loc_converged_after_m": loc.converged_after_m,
        "loc_rmse_m": loc.rmse_m,
        "loop_hz": (1000.0 / step_ms["median"]) if step_ms["median"] else None,
        "loop_ms": step_ms,
        "stage_ms": {k: _stats(v) for k, v in mission.stage_ms.items()},
        "mcl_update_ms": _stats(loc.update_ms),
        "loc_kidnapped": loc.kidnapped,
        "particles": config.particles,
        "localisation_drive": drive,
        "steps": mission.steps,
        "distance_m": mission.distance_m,
        "events": mission.events,
        "faults": [e for e in mission.events if "fault" in e],
        "wall_s": time.perf_counter() - t_start,
    }
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2) + "\n")
    return metrics
