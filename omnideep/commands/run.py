"""``omnideep run``: the main job on an embedded default.

Until the runtime loop lands (perception -> behaviors -> maps on the robot's CPU), the main
job exercises everything below it on one default building: it generates the building,
drives the simulated robot along a COLD-like trajectory through rooms, corridors, doorways
and a hall, writes the frames as a dataset (sharded and resumable, like
``omnideep generate``), validates it like ``omnideep inspect``, and writes a contact sheet
and a summary:

    OUT/data/             the dataset (manifest.json, shards/, buildings/)
    OUT/contact_sheet.png RGB, range, semantic, layout, panorama, bird's-eye, map with path
    OUT/summary.json      counts, class and place frequencies, checksum, timings
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

#: The embedded default: one building of the default generator (all four place
#: categories), the default rig, one COLD-like tour of 160 frames (32 s at 5 Hz).
DEFAULT_FRAMES = 160
DEFAULT_STYLE = "office"


def default_config(*, seed: int, frames: int):
    """The embedded default split config (``name: run``)."""
    from omnideep.data.config import DatasetConfig
    from omnideep.sim.simulator import TrajectoryConfig

    return DatasetConfig(
        name="run",
        seed=seed,
        frames=frames,
        num_buildings=1,
        shard_size=32,
        styles=(DEFAULT_STYLE,),
        trajectory=TrajectoryConfig(num_frames=frames),
    )


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", type=Path, default=Path("out/run"), help="output folder (default out/run)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the default building and trajectory")
    parser.add_argument("--frames", type=int, default=DEFAULT_FRAMES, help=f"frames to simulate (default {DEFAULT_FRAMES})")
    parser.add_argument("--sheet-frames", type=int, default=6, help="rows of the contact sheet (default 6)")


def run(args: argparse.Namespace) -> int:
    from omnideep.classes import PLACE
    from omnideep.data.contact_sheet import preview_from_dataset
    from omnideep.data.generate import generate_dataset
    from omnideep.data.inspect import inspect_dataset
    from omnideep.io import atomic_write_text

    if args.frames < 1 or args.sheet_frames < 1:
        print("run: --frames and --sheet-frames must be >= 1", file=sys.stderr)
        return 2
    out: Path = args.out
    data = out / "data"
    config = default_config(seed=args.seed, frames=args.frames)

    t0 = time.perf_counter()
    result = generate_dataset(config, data, progress=True)
    t_generate = time.perf_counter() - t0

    report = inspect_dataset(data)
    if not report.get("ok", False):
        for err in report.get("errors", []):
            print(f"run: {err}", file=sys.stderr)
        return 1

    t1 = time.perf_counter()
    preview = preview_from_dataset(data, args.sheet_frames)
    sheet = out / "contact_sheet.png"
    preview.write(sheet)
    t_sheet = time.perf_counter() - t1

    places = report.get("place_frequencies", {})
    summary = {
        "job": "simulate default building (runtime loop comes in a later milestone)",
        "seed": args.seed,
        "frames": report["frames"],
        "checksum": report["checksum"],
        "shards_written": len(result.written),
        "shards_skipped": len(result.skipped),
        "place_categories_seen": [p for p in PLACE if places.get(p, 0) > 0],
        "place_frequencies": places,
        "semantic_frequencies": report.get("class_frequencies", {}),
        "layout_frequencies": report.get("layout_frequencies", {}),
        "generate_s": round(t_generate, 2),
        "contact_sheet_s": round(t_sheet, 2),
        "dataset": str(data),
        "contact_sheet": str(sheet),
    }
    atomic_write_text(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2))
    return 0
