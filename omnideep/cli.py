"""The ``omnideep`` console command (also ``python -m omnideep``).

Each subcommand lives in ``omnideep/commands/<name>.py`` with ``configure(parser)`` and
``run(args) -> int``; this module only wires them, importing a command's module when it
runs so that ``omnideep --help`` stays fast.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from omnideep.commands.lightning import LIGHTNING_COMMANDS

__all__ = ["main", "build_parser"]

#: (subcommand, one-line help). The module is ``omnideep.commands.<subcommand>``.
COMMANDS: tuple[tuple[str, str], ...] = (
    ("run", "the main job: a mission in an unseen building, mapping, then global localisation"),
    ("calibrate", "calibrate a catadioptric camera from checkerboard corners"),
    ("generate", "generate a simulated dataset (sharded, resumable, deterministic)"),
    ("inspect", "validate a dataset and print its statistics and checksum"),
    ("preview", "write a contact sheet of simulated frames"),
    ("labels", "self-supervised labels from depth for a dataset, with a quality report"),
    ("bench", "benchmarks (sim: simulator throughput; onnx: model latency; run: the main job over many buildings; localise: its localisation replayed; "
              "perception, report: learned vs engineered perception and its report)"),
    ("baseline", "classical baselines: fit, eval (Scorer JSON) and figures"),
    ("export", "export a trained perception checkpoint to ONNX (with metadata, checked)"),
    ("eval", "score an exported ONNX model on a dataset's ground truth (JSON)"),
    ("eval-real", "evaluate models and baselines on real images (ZInD tour, OCamCalib mirror images)"),
)


def _module_name(command: str) -> str:
    return "omnideep.commands." + command.replace("-", "_")


def build_parser(argv: list[str]) -> argparse.ArgumentParser:
    """The top-level parser; only the subcommand named in ``argv`` gets its full options."""
    parser = argparse.ArgumentParser(prog="omnideep", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    chosen = next((a for a in argv if not a.startswith("-")), None)
    for name, help_ in COMMANDS:
        p = sub.add_parser(name, help=help_, description=help_)
        # Import a command's module only when it is the one being parsed (keeps --help fast).
        if name == chosen:
            importlib.import_module(_module_name(name)).configure(p)
    # fit / validate / test / predict: listed here, parsed by LightningCLI (omnideep.commands.lightning).
    for name, help_ in LIGHTNING_COMMANDS.items():
        sub.add_parser(name, help=help_, description=help_, add_help=False)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run ``omnideep`` with ``argv`` (default: ``sys.argv[1:]``); returns the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] in LIGHTNING_COMMANDS:
        from omnideep.commands.lightning import run_lightning

        return run_lightning(argv[0], argv[1:])
    args = build_parser(argv).parse_args(argv)
    module = importlib.import_module(_module_name(args.command))
    return int(module.run(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
