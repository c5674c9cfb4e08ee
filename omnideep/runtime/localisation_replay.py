"""Global localisation replayed on the maps of earlier runs (``omnideep bench localise``).

A building directory of ``omnideep bench run`` (``building-NNN``) holds what its mission
left: the occupancy map it built (the last ``/map`` grid of ``run.mcap``, in percent) and
the mission's poses (``/pose``). :func:`replay_localisation` runs only the localisation
phase of :func:`omnideep.runtime.job.run_job` there (:func:`omnideep.runtime.job.localisation_phase`),
with the run config given (its ``mcl`` settings, perception and drive): a new start on the
recorded route, the route replayed, and a kidnap halfway in every second building as
:func:`omnideep.runtime.benchmark.bench_runs` does. Localiser settings can so be compared over a hundred buildings in minutes (about 6 s
a building on one core, against a minute or more for the mission).

Departures from the job, which make a replay's figures comparable with other replays of the
same runs but not with the runs' own: the map is the logged one (percent, so within 0.005
of the job's probabilities; its free cells are those below 0.5, the job's ``free_mask``
up to that rounding), and the start and the kidnap are drawn from a generator of the
replay's own (seeded by the building), not from the state the mission left.
"""

from __future__ import annotations

import base64
import dataclasses
import json
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.runtime.config import RunConfig

__all__ = ["RecordedRun", "read_recorded_run", "replay_localisation", "replay_runs"]

_BUILDING_DIR = re.compile(r"building-(\d+)$")


@dataclass(frozen=True)
class RecordedRun:
    """What a ``bench run`` building directory keeps of its mission.

    Attributes:
        seed: the building's seed (``metrics.json`` ``building_seed``).
        index: its place in the benchmark (``building-NNN``): odd ones get a kidnap.
        occupancy: ``(rows, cols)`` the map's occupancy probabilities (0.5: unknown).
        trajectory: ``(T, 3)`` the mission's poses ``(x, y, yaw)``, metres and radians.
    """

    seed: int
    index: int
    occupancy: np.ndarray
    trajectory: np.ndarray


def read_recorded_run(run_dir: str | Path, shape: tuple[int, int] | None = None) -> RecordedRun:
    """Read a ``bench run`` building directory (``metrics.json`` and ``run.mcap``).

    Args:
        run_dir: the ``building-NNN`` directory.
        shape: ``(rows, cols)`` the map must have (None: the logged grid's own).

    Raises:
        ValueError: the directory's name, a missing file or topic, or a map of another shape.
    """
    from omnideep.mapping.mcap_log import read_mcap

    run_dir = Path(run_dir)
    match = _BUILDING_DIR.search(run_dir.name)
    if match is None:
        raise ValueError(f"{run_dir}: not a bench run building directory (building-NNN)")
    for name in ("metrics.json", "run.mcap"):
        if not (run_dir / name).is_file():
            raise ValueError(f"{run_dir}: no {name}")
    seed = int(json.loads((run_dir / "metrics.json").read_text())["building_seed"])
    log = read_mcap(run_dir / "run.mcap")
    for topic in ("/map", "/pose"):
        if not log.get(topic):
            raise ValueError(f"{run_dir / 'run.mcap'}: no {topic} message")
    grid = log["/map"][-1][2]
    cells = np.frombuffer(base64.b64decode(grid["data"]), np.uint8)
    cols = int(grid["column_count"])
    data = cells.reshape(len(cells) // cols, cols)
    if shape is not None and data.shape != tuple(shape):
        raise ValueError(f"{run_dir / 'run.mcap'}: map is {data.shape}, the building's grid is {tuple(shape)}")
    poses = [m["pose"] for _, _, m in log["/pose"]]
    trajectory = np.array(
        [[p["position"]["x"], p["position"]["y"], 2.0 * np.arctan2(p["orientation"]["z"], p["orientation"]["w"])]
         for p in poses]
    )
    return RecordedRun(seed, int(match.group(1)), data / 100.0, trajectory)


def replay_localisation(run_dir: str | Path, config: RunConfig) -> dict[str, Any]:
    """The localisation phase of the job on a recorded run's map and route.

    Args:
        run_dir: a ``bench run`` building directory.
        config: the run config (its ``seed`` is replaced by the recorded building's).

    Returns:
        ``building_seed``, ``loc_converged_after_m``, ``loc_rmse_m``, ``loc_kidnapped`` and
        ``mcl_update_ms`` as in the job's ``metrics.json``, plus ``loc_errors_m`` and
        ``loc_yaw_errors_rad`` per frame.
    """
    from omnideep.runtime.benchmark import kidnap_frame
    from omnideep.runtime.job import _stats, build_perception, localisation_phase
    from omnideep.runtime.loop import World, map_spec
    from omnideep.sim.building import generate_building
    from omnideep.sim.simulator import Simulator

    seed = int(json.loads((Path(run_dir) / "metrics.json").read_text())["building_seed"])
    config = dataclasses.replace(config, seed=seed)
    building = generate_building(config.building, seed=seed, style=config.style)
    spec = map_spec(building, config.map_resolution)
    run = read_recorded_run(run_dir, spec.shape)
    config = dataclasses.replace(config, kidnap_at=kidnap_frame(run.index, config.localisation_steps))
    world = World(building, Simulator(building, config.rig, nthreads=1), np.random.default_rng([seed, 7, 1]))
    loc, _ = localisation_phase(
        config, world, build_perception(config, building), run.occupancy, run.occupancy < 0.5, spec,
        run.trajectory,
    )
    return {
        "building_seed": seed,
        "loc_converged_after_m": loc.converged_after_m,
        "loc_rmse_m": loc.rmse_m,
        "loc_kidnapped": loc.kidnapped,
        "mcl_update_ms": _stats(loc.update_ms),
        "loc_errors_m": [round(e, 4) for e in loc.errors_m],
        "loc_yaw_errors_rad": [round(e, 4) for e in loc.yaw_errors_rad],
    }


def replay_runs(
    run_dirs: Sequence[str | Path],
    config: RunConfig,
    progress: Callable[[int, int, dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """:func:`replay_localisation` in each directory; the localisation figures of
    :func:`omnideep.runtime.benchmark.localisation_figures` plus the per-building results."""
    from omnideep.runtime.benchmark import localisation_figures

    if not run_dirs:
        raise ValueError("no run directories to replay")
    runs = []
    for k, run_dir in enumerate(run_dirs):
        runs.append(replay_localisation(run_dir, config))
        if progress is not None:
            progress(k + 1, len(run_dirs), runs[-1])
    return {"buildings": len(runs), "figures": localisation_figures(runs), "runs": runs}
