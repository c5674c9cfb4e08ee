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
