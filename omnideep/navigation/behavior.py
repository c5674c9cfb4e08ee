"""The stage interface every behavior implements, and what a stage gives per frame.

A *stage* is one basic behavior running with its parameters (corridor following until a
door, a door traversal, ...). The arbiter (:mod:`omnideep.navigation.arbitration`) calls
``step(percept)`` once per frame while the stage is active; obstacle avoidance may override
the command the stage returns, but the stage still sees every frame (so trackers and stop
conditions keep their state).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

from omnideep.navigation.command import Command
from omnideep.navigation.perception import Percept

__all__ = ["StageOutput", "Stage"]


@dataclass(frozen=True)
class StageOutput:
    """What one stage gives per frame.

    Attributes:
        command: the motor command.
        done: the stage has finished (successfully unless ``failed``).
        failed: the stage cannot finish.
        message: status text (why it failed, or what it is doing).
    """

    command: Command
    done: bool = False
    failed: bool = False
    message: str = ""


class Stage(Protocol):
    """A basic behavior with its parameters."""

    name: str

    def reset(self) -> None:
        """Start afresh (called when the stage is activated)."""

    def step(self, percept: Percept) -> StageOutput:
        """The command for this frame."""
