"""``omnideep generate --config C --out DIR``: simulate a split into shards plus a manifest.

Deterministic (same config and seed give identical bytes), resumable (complete shards are
skipped) and shardable across machines (``--shard-index I --num-shards N`` takes the shards
``s`` with ``s % N == I``; how the outputs combine: :mod:`omnideep.data.manifest`).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, required=True, help="split YAML, e.g. configs/data/tiny.yaml")
    parser.add_argument("--out", type=Path, required=True, help="dataset folder (created; resumed if present)")
    parser.add_argument("--shard-index", type=int, default=0, metavar="I", help="this run's share: shards s with s %% N == I")
    parser.add_argument("--num-shards", type=int, default=1, metavar="N", help="number of shares (machines or jobs)")
    parser.add_argument("--seed", type=int, default=None, help="override the config's seed")
    parser.add_argument("--frames", type=int, default=None, help="override the config's total number of frames")
    parser.add_argument("--threads", type=int, default=0, help="ray-casting threads (0 = all cores)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from omnideep.data.config import load_config
    from omnideep.data.generate import generate_dataset

    try:
        config = load_config(args.config).with_overrides(seed=args.seed, frames=args.frames)
        result = generate_dataset(
            config,
            args.out,
            shard_index=args.shard_index,
            num_shards=args.num_shards,
            nthreads=args.threads,
            progress=not args.no_progress and sys.stderr.isatty(),
        )
    except (ValueError, TypeError, FileNotFoundError) as e:
        print(f"generate: {e}", file=sys.stderr)
        return 2
    state = "complete" if result.complete else "incomplete (other shards still missing)"
    print(
        f"{config.name}: wrote {len(result.written)} shard(s) ({result.frames_written} frames), "
        f"skipped {len(result.skipped)} complete, of {len(result.owned)} owned / {result.planned} planned "
        f"in {result.seconds:.1f} s; {args.out} is {state}"
    )
    return 0
