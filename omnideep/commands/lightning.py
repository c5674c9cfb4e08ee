"""``omnideep fit|validate|test|predict``: LightningCLI over PerceptionModule and OmniDataModule.

Everything after the subcommand goes to :class:`lightning.pytorch.cli.LightningCLI`, so its
options work as documented there: ``--config configs/multitask.yaml`` (repeatable),
``--print_config``, dotted overrides (``--trainer.max_epochs 3``, ``--data.train_dir DIR``,
``--model.net.init_args.width 8``), ``--ckpt_path`` for validate / test / predict, and scaling out
with ``--trainer.strategy ddp --trainer.devices N --trainer.num_nodes M`` (docs/training.md).

``data.door_bins`` is linked to ``model.net.init_args.panorama_width`` (door targets per
panorama column), so the two cannot disagree. ``seed_everything`` (default 0) seeds Python,
numpy and torch before anything is built.
"""

from __future__ import annotations

import sys
import warnings
from typing import Any

__all__ = ["LIGHTNING_COMMANDS", "omni_cli", "run_lightning"]

#: Subcommand -> one-line help; all of them run through :func:`run_lightning`.
LIGHTNING_COMMANDS: dict[str, str] = {
    "fit": "train a perception network (LightningCLI: --config configs/<task>.yaml)",
    "validate": "score a checkpoint on the validation split (LightningCLI, --ckpt_path)",
    "test": "score a checkpoint on the test split (LightningCLI, --ckpt_path)",
    "predict": "run a checkpoint on data.predict_dir (LightningCLI, --ckpt_path)",
}


def omni_cli() -> type:
    """The ``LightningCLI`` subclass of these commands (built on call: importing Lightning is slow)."""
    from lightning.pytorch.cli import LightningCLI

    class OmniCLI(LightningCLI):
        """LightningCLI with the door bins following the panorama width."""

        def add_arguments_to_parser(self, parser: Any) -> None:
            parser.link_arguments("model.net.init_args.panorama_width", "data.door_bins")

    return OmniCLI


def run_lightning(subcommand: str, args: list[str]) -> int:
    """Run LightningCLI's ``subcommand`` with ``args`` (the rest of the command line)."""
    if subcommand not in LIGHTNING_COMMANDS:
        raise ValueError(f"unknown lightning subcommand {subcommand!r} (known: {list(LIGHTNING_COMMANDS)})")
    from omnideep.datamodules.omni import OmniDataModule
    from omnideep.models.perception_module import PerceptionModule

    argv = [subcommand, *args]
    with warnings.catch_warnings():
        # Called in-process (tests, scripts) sys.argv is someone else's: LightningCLI warns.
        warnings.filterwarnings("ignore", message=".*args parameter is intended to run from within Python")
        omni_cli()(
            PerceptionModule,
            OmniDataModule,
            args=None if sys.argv[1:] == argv else argv,
            seed_everything_default=0,
            save_config_kwargs={"overwrite": True},
            parser_kwargs={"prog": "omnideep"},
            auto_configure_optimizers=False,
        )
    return 0
