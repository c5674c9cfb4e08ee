"""Fixtures for the dataset tests: synthetic frames, the tiny split config and one full run of it."""

from __future__ import annotations

import numpy as np
import pytest
from dataset_helpers import random_frame


@pytest.fixture
def frames() -> list:
    rng = np.random.default_rng(0)
    return [random_frame(rng, index=i, doors=i % 3) for i in range(5)]


@pytest.fixture(scope="session")
def tiny_config(repo_root):
    """configs/data/tiny.yaml: two tiny buildings, 12 frames, sequences of 6, shards of 4."""
    from omnideep.data.config import load_config

    return load_config(repo_root / "configs" / "data" / "tiny.yaml")


@pytest.fixture(scope="session")
def tiny_dataset(tiny_config, tmp_path_factory):
    """One full run of the tiny split (read-only: copy it before changing anything)."""
    from omnideep.data.generate import generate_dataset

    root = tmp_path_factory.mktemp("tiny-full")
    result = generate_dataset(tiny_config, root)
    assert result.complete and result.written == [0, 1, 2]
    return root
