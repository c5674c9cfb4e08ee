"""``omnideep preview --config C --out sheet.png`` (or ``--data DIR``): a contact sheet of frames.

Rows of RGB, range, semantic and layout overlays, polar panorama, bird's-eye view and the
top-down place map with the robot's path and pose, chosen to show every place category.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--config", type=Path, help="split YAML to simulate frames from")
    source.add_argument("--data", type=Path, help="an existing dataset folder (no simulation)")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--frames", type=int, default=6, help="rows of the sheet (default 6)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--threads", type=int, default=0, help="ray-casting threads (0 = all cores)")


def run(args: argparse.Namespace) -> int:
    from omnideep.data.contact_sheet import preview_from_config, preview_from_dataset
    from omnideep.data.manifest import ManifestError
    from omnideep.data.shards import ShardError

    if args.frames < 1:
        print("preview: --frames must be >= 1", file=sys.stderr)
        return 2
    try:
        if args.config is not None:
            from omnideep.data.config import load_config

            config = load_config(args.config).with_overrides(seed=args.seed)
            preview = preview_from_config(config, args.frames, nthreads=args.threads)
        else:
            preview = preview_from_dataset(args.data, args.frames)
    except (ValueError, TypeError, FileNotFoundError, ManifestError, ShardError) as e:
        print(f"preview: {e}", file=sys.stderr)
        return 2
    preview.write(args.out)
    print(f"wrote {args.out} ({len(preview.frames)} frames)")
    return 0
