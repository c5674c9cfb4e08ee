"""Shared fixtures: paths to the repository, its configs and the optional real data."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO


@pytest.fixture(scope="session")
def realdata() -> Path:
    """``../shared/realdata`` (or ``$OMNIDEEP_REALDATA``); tests using it skip where it is absent."""
    path = Path(os.environ.get("OMNIDEEP_REALDATA", REPO.parent / "shared" / "realdata"))
    if not path.is_dir():
        pytest.skip(f"real data folder {path} is absent")
    return path


@pytest.fixture
def one_torch_thread():
    """One torch thread for the test (``pytestmark = pytest.mark.usefixtures("one_torch_thread")``):
    on a loaded 2-core machine a second thread spins and slows tiny nets 10-100x."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)


@pytest.fixture(scope="session")
def tiny_labelled_dataset(repo_root, tmp_path_factory) -> Path:
    """configs/data/tiny.yaml generated once per session (12 frames: two buildings, sequences of
    6, shards of 4) and labelled from both depth sources (``labels/rangecam``,
    ``labels/omnidepth``). Read-only: copy it before changing anything."""
    from omnideep.data.config import load_config
    from omnideep.data.generate import generate_dataset
    from omnideep.labels.dataset import label_dataset

    root = tmp_path_factory.mktemp("tiny-labelled")
    result = generate_dataset(load_config(repo_root / "configs" / "data" / "tiny.yaml"), root)
    assert result.complete
    for source in ("rangecam", "omnidepth"):
        label_dataset(root, source)
    return root
