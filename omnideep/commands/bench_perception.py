"""``omnideep bench perception`` and ``omnideep bench report``: the sub-commands of ``bench``
that compare learned and engineered perception (:mod:`omnideep.benchmark`).

``perception [--config configs/bench/perception.yaml] [--work DIR] [--json OUT]`` fits,
exports and scores everything the config names (resumable through ``--work``) and writes the
summary JSON. ``report --results OUT.json --out docs/benchmark.md`` renders it as markdown
with figures beside it (``docs/figures/benchmark_*.png``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

DEFAULT_CONFIG = Path("configs/bench/perception.yaml")


def configure(sub: argparse._SubParsersAction) -> None:
    """Add ``perception`` and ``report`` to the ``bench`` sub-parsers."""
    p = sub.add_parser(
        "perception", help="learned models vs engineered baselines on test, shift and real ZInD",
        description="Fit every baseline, export every checkpoint, score both on the splits and the real "
        "ZInD tour of the config, and write the per-task summary JSON (resumable through --work).",
    )
    p.add_argument("--config", type=Path, default=DEFAULT_CONFIG, help=f"benchmark YAML (default {DEFAULT_CONFIG})")
    p.add_argument("--work", type=Path, default=Path("runs/bench-perception"),
                   help="fitted models, exports and per-split results (resumable; default runs/bench-perception)")
    p.add_argument("--json", type=Path, default=Path("docs/results/benchmark_perception.json"), metavar="OUT",
                   help="the summary (default docs/results/benchmark_perception.json)")
    r = sub.add_parser("report", help="markdown report with figures from a bench perception JSON",
                       description="Render a `bench perception` JSON as markdown with PNG figures beside it.")
    r.add_argument("--results", type=Path, default=Path("docs/results/benchmark_perception.json"),
                   help="the JSON of bench perception")
    r.add_argument("--out", type=Path, default=Path("docs/benchmark.md"), help="markdown file to write")
    r.add_argument("--figures", type=Path, default=None,
                   help="folder for the PNGs (default: figures/ beside --out)")


def run_perception(args: argparse.Namespace) -> int:
    from omnideep.benchmark.perception import load_bench_config, run_perception_bench
    from omnideep.io import atomic_write_text

    try:
        config = load_bench_config(args.config)
        summary = run_perception_bench(config, args.work)
    except (FileNotFoundError, ValueError, TypeError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    args.json.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(args.json, json.dumps(summary, indent=1, sort_keys=True, allow_nan=False) + "\n")
    for task, table in summary["tasks"].items():
        best = table["best"]
        line = "  ".join(f"{kind} {s}: {name}" for kind in ("learned", "engineered") for s, name in best[kind].items())
        print(f"  {task:10s} {line}")
    print(f"bench: wrote {args.json}")
    return 0


def run_report(args: argparse.Namespace) -> int:
    from omnideep.benchmark.report import write_report

    try:
        path = write_report(args.results, args.out, figures=args.figures)
    except (FileNotFoundError, ValueError) as exc:
        print(f"bench: {exc}", file=sys.stderr)
        return 2
    print(f"bench: wrote {path}")
    return 0
