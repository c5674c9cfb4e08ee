"""Shared helpers of the runtime tests (imported by module name, like tests/data/dataset_helpers.py)."""

from __future__ import annotations

from omnideep.runtime.config import RunConfig
from omnideep.sim.building import BuildingConfig


def tiny_run_config(**overrides) -> RunConfig:
    """A closed-loop run on the tiny building with ground-truth perception, seconds long."""
    base = dict(
        seed=3,
        building=BuildingConfig.tiny(),
        perception="groundtruth",
        mission="follow the corridor until the end",
        max_steps=40,
        localisation_steps=12,
        particles=300,
        mcap_image_every=10,
    )
    base.update(overrides)
    return RunConfig(**base)
