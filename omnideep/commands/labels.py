"""``omnideep labels --data DIR --source rangecam|omnidepth [--out DIR] [--report OUT]``.

Writes self-supervised label shards beside a generated dataset (resumable, atomic,
checksummed; see omnideep/labels/dataset.py) and a JSON quality report: for ``floor``,
``vertical`` and ``clutter`` their ``precision``, ``recall`` and ``coverage`` against the
renderer's ground truth.

``--noise-study OUT`` runs the noise study instead (omnideep/labels/noise_study.py): the same
``--noise-frames`` frames labelled with the sensor noise scaled by each ``--noise-scales``
factor, and their quality, as JSON.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--data", type=Path, required=True, help="a dataset folder (omnideep generate)")
    parser.add_argument("--source", choices=("rangecam", "omnidepth"), required=True, help="depth source")
    parser.add_argument("--out", type=Path, default=None, help="label folder (default DATA/labels/SOURCE)")
    parser.add_argument("--report", type=Path, default=None, help="write the quality report JSON here")
    parser.add_argument("--seed", type=int, default=0, help="seed of the labeller's own sensor noise")
    parser.add_argument("--first-shards", type=int, default=None, metavar="N",
                        help="label only the first N shards (a training subset)")
    parser.add_argument("--figure", type=Path, default=None, help="write RGB | labels | ground truth rows here (PNG)")
    parser.add_argument("--figure-frames", type=int, default=6, help="rows of the figure (default 6)")
    parser.add_argument("--noise-study", type=Path, default=None, metavar="OUT",
                        help="instead of labelling: label frames at several noise levels, write the quality JSON here")
    parser.add_argument("--noise-frames", type=int, default=64, help="frames of the noise study (default 64)")
    parser.add_argument("--noise-scales", type=float, nargs="+", default=[0.0, 1.0, 2.0],
                        help="noise multipliers of the study (default 0 1 2)")


def run(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from omnideep.data.manifest import ManifestError, read_manifest
    from omnideep.data.shards import ShardError
    from omnideep.io import atomic_write_text
    from omnideep.labels.dataset import label_dataset

    if args.noise_study is not None:
        return _noise_study(args)
    try:
        shards = read_manifest(args.data)["shards"][: args.first_shards]
        total = sum(int(s["frames"]) for s in shards)
        with Progress(transient=True) as bar:
            task = bar.add_task(f"labels ({args.source})", total=total)
            result = label_dataset(
                args.data, args.source, out=args.out, seed=args.seed, first_shards=args.first_shards,
                progress=lambda n: bar.advance(task, n),
            )
    except (ValueError, FileNotFoundError, ManifestError, ShardError) as e:
        print(f"labels: {e}", file=sys.stderr)
        return 2
    if args.figure is not None:
        from omnideep.labels.figure import write_label_figure

        write_label_figure(
            args.data, result.out, args.figure, frames=args.figure_frames,
            title=f"{result.report['split']}: labels from {args.source}",
        )
    text = json.dumps(result.report, indent=2) + "\n"
    if args.report is not None:
        atomic_write_text(args.report, text)
    print(text, end="")
    print(
        f"labels: {len(result.written)} shard(s) written, {len(result.skipped)} up to date, in {result.out}",
        file=sys.stderr,
    )
    return 0


def _noise_study(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from omnideep.data.manifest import ManifestError
    from omnideep.data.shards import ShardError
    from omnideep.io import atomic_write_text
    from omnideep.labels.noise_study import noise_study

    try:
        with Progress(transient=True) as bar:
            task = bar.add_task(f"noise study ({args.source})", total=args.noise_frames * len(args.noise_scales))
            report = noise_study(
                args.data, args.source, frames=args.noise_frames, scales=args.noise_scales, seed=args.seed,
                progress=lambda n: bar.advance(task, n),
            )
    except (ValueError, FileNotFoundError, ManifestError, ShardError) as e:
        print(f"labels: {e}", file=sys.stderr)
        return 2
    text = json.dumps(report, indent=2) + "\n"
    atomic_write_text(args.noise_study, text)
    for row in report["scales"]:
        sem = row["semantic"]
        cells = ", ".join(
            f"{c} P {sem[c]['precision'] or 0:.3f} C {sem[c]['coverage'] or 0:.3f}" for c in ("floor", "vertical", "clutter")
        )
        print(f"noise x{row['scale']:g}: {cells}")
    return 0
