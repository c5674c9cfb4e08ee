"""``omnideep run [--config configs/run/default.yaml] [--out DIR] [--mission "..."]``: the main job.

With no arguments: the default unseen building, the shipped ONNX perception model on one
CPU thread, the default mission (corridor, doorway, room and back), mapping as it goes,
then global localisation on the map it built from a new start. Writes ``metrics.json``,
``map.pgm`` + ``map.yaml`` (nav2), PNG renderings and ``run.mcap`` into ``--out`` and prints
a summary (see omnideep/runtime/job.py).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_CONFIG = Path("configs/run/default.yaml")


def config_path(given: Path | None) -> Path | None:
    """The run config to read: ``given``, else :data:`DEFAULT_CONFIG` when it exists
    (run from the repository), else None (the built-in defaults)."""
    if given is not None:
        return given
    return DEFAULT_CONFIG if DEFAULT_CONFIG.is_file() else None


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, default=None,
                        help=f"run config YAML (default: {DEFAULT_CONFIG} when present, else the built-in defaults)")
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output folder (default out/run)")
    parser.add_argument("--mission", default=None, help='a mission sentence, e.g. "follow the corridor and enter the second room on the left"')
    parser.add_argument("--perception", choices=("onnx", "groundtruth"), default=None, help="perception source (default: the config's)")
    parser.add_argument("--model", default=None, help="ONNX perception model (default: the shipped one)")
    parser.add_argument("--seed", type=int, default=None, help="building seed")
    parser.add_argument("--max-steps", type=int, default=None, help="mission frames at most")
    parser.add_argument("--localisation-steps", type=int, default=None, help="frames of the localisation drive")
    parser.add_argument("--particles", type=int, default=None, help="Monte Carlo localisation particles")
    parser.add_argument("--localisation-drive", choices=("path", "wander"), default=None,
                        help="the mission's route replayed (default) or a wander with obstacle avoidance")


def run(args: argparse.Namespace) -> int:
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from omnideep.navigation.language import MissionParseError
    from omnideep.runtime.config import load_run_config
    from omnideep.runtime.job import run_job

    try:
        config = load_run_config(
            config_path(args.config), mission=args.mission, perception=args.perception, model=args.model, seed=args.seed,
            max_steps=args.max_steps, localisation_steps=args.localisation_steps, particles=args.particles,
            localisation_drive=args.localisation_drive,
        )
        from omnideep.navigation.language import parse_mission

        parse_mission(config.mission)  # fail before building anything
        columns = (TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total}"),
                   TimeElapsedColumn(), TextColumn("{task.fields[line]}"))
        with Progress(*columns, transient=True) as bar:
            tasks: dict[str, int] = {}

            def progress(phase: str, step: int, total: int, line: str) -> None:
                if phase not in tasks:
                    tasks[phase] = bar.add_task(phase, total=total, line="")
                bar.update(tasks[phase], completed=step, line=line)

            metrics = run_job(config, args.out, progress=progress)
    except MissionParseError as e:
        print(f"run: {e}", file=sys.stderr)
        return 2
    except ValueError as e:
        print(f"run: {e}", file=sys.stderr)
        return 2
    summary = {k: metrics[k] for k in (
        "mission_success", "collisions", "map_iou", "laser_map_iou", "semantic_map_accuracy",
        "loc_converged_after_m", "loc_rmse_m", "loop_hz",
    )}
    for b in metrics["behaviors"]:
        mark = "ok " if b["success"] else "FAIL"
        print(f"  [{mark}] {b['name']}: {b['status']} ({b['message']})")
    for event in metrics["faults"]:
        details = ", ".join(f"{k} {v}" for k, v in event.items() if k not in ("step", "fault"))
        print(f"  [fault] frame {event['step']}: {event['fault']}" + (f" ({details})" if details else ""))
    print(json.dumps(summary, indent=2))
    print(f"run: wrote metrics.json, map.pgm/map.yaml, occupancy.png, semantic_map.png, trajectory.png, run.mcap in {args.out}",
          file=sys.stderr)
    return 0
