"""``omnideep inspect DIR [--json]``: validate a dataset and print its statistics and checksum.

``DIR`` is one split folder (with a ``manifest.json``) or a folder of split folders. Exit code
0 when everything checks out, 1 when any error was found (each error names its file).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("dir", type=Path, metavar="DIR", help="a dataset folder (or a folder of split folders)")
    parser.add_argument("--json", action="store_true", help="print the report as JSON on stdout")


def _print_split(name: str, rep: dict[str, Any]) -> None:
    if "frames" not in rep:
        return
    print(
        f"{name}: {rep['frames']} frames in {rep['shards']} shards, {rep['sequences']} sequences, "
        f"{rep['buildings']} buildings, {rep['bytes'] / 1e6:.1f} MB"
    )
    rows = [
        ("semantic", "  ".join(f"{k} {v:.3f}" for k, v in rep["class_frequencies"].items())),
        ("layout", "  ".join(f"{k} {v:.3f}" for k, v in rep["layout_frequencies"].items())),
        ("place", "  ".join(f"{k} {v:.3f}" for k, v in rep["place_frequencies"].items())),
        ("doors", "  ".join(f"{k} {v}" for k, v in rep["door_states"].items())),
        ("styles", "  ".join(f"{k} {v} frames" for k, v in rep["styles"].items())),
        ("range", f"mean {rep['range_mean_m']:.2f} m over valid pixels"),
        ("checksum", rep["checksum"] or "none (the dataset has errors, see below)"),
    ]
    for key, text in rows:
        print(f"  {key:<9} {text}")


def run(args: argparse.Namespace) -> int:
    from rich.console import Console

    from omnideep.data.inspect import inspect_root

    report = inspect_root(args.dir)
    if args.json:
        print(json.dumps(report, indent=2, sort_keys=True))
    elif "splits" in report:
        for name, rep in report["splits"].items():
            _print_split(name, rep)
        print(f"total: {report['frames']} frames; checksum {report['checksum']}")
    else:
        _print_split(report.get("split", str(args.dir)), report)
    err = Console(stderr=True)
    for line in report["errors"]:
        err.print(f"[red]error:[/red] {line}", highlight=False, soft_wrap=True)
    if not report["ok"]:
        print(f"inspect: {len(report['errors'])} error(s) in {args.dir}", file=sys.stderr)
    return 0 if report["ok"] else 1
