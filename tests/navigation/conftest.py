"""Fixtures of the behavior tests."""

from __future__ import annotations

import pytest
from synthetic_world import World2D, corridor_world


@pytest.fixture
def corridor() -> World2D:
    return corridor_world()
