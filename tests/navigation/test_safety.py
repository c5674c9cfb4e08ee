"""The safety supervisor: stop on missing/stale perception, odometry spikes, an unknown front."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.navigation.perception import Percept, birdseye_xy
from omnideep.navigation.safety import SafetyConfig, SafetySupervisor


def percept(t, odom=(0.0, 0.0, 0.0), free=...):
    grid = np.ones((120, 120), np.float32) if free is ... else free
    return Percept(time=t, odometry=np.asarray(odom, float), free=grid)


def test_good_frames_pass():
    s = SafetySupervisor()
    assert s.check(percept(0.0)) is None
    assert s.check(percept(0.2, (0.08, 0.0, 0.05))) is None


def test_dropped_frame_stops():
    s = SafetySupervisor()
    s.check(percept(0.0))
    assert "missing" in s.check(percept(0.2, free=None))


def test_stale_perception_stops():
    s = SafetySupervisor(SafetyConfig(max_age=0.5))
    assert "stale" in s.check(percept(1.0), now=1.8)
    s = SafetySupervisor()
    s.check(percept(1.0))
    assert "did not advance" in s.check(percept(1.0))


@pytest.mark.parametrize("odom, word", [((0.6, 0.0, 0.0), "m in"), ((0.0, 0.0, 0.9), "deg")])
def test_odometry_spike_stops_once(odom, word):
    s = SafetySupervisor()
    s.check(percept(0.0))
    reason = s.check(percept(0.2, odom))
    assert reason is not None and "odometry spike" in reason and word in reason
    assert s.check(percept(0.4, odom)) is None  # the new odometry is the reference now


def test_unknown_front_stops_but_unknown_behind_does_not():
    x, y = birdseye_xy((120, 120), 0.05)
    front = np.where(x > 0.3, np.nan, 1.0).astype(np.float32)
    back = np.where(x < -0.3, np.nan, 1.0).astype(np.float32)
    assert "front unknown" in SafetySupervisor().check(percept(0.0, free=front))
    assert SafetySupervisor().check(percept(0.0, free=back)) is None
    tiny = np.ones((8, 8), np.float32)  # 0.4 m across: covers nothing of the sector
    assert "does not cover" in SafetySupervisor().check(percept(0.0, free=tiny))


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="max_unknown_fraction"):
        SafetyConfig(max_unknown_fraction=1.5)
    with pytest.raises(ValueError, match="shape"):
        Percept(time=0.0, odometry=np.zeros(2))


def test_memory_fills_the_blind_disc_from_earlier_frames():
    from omnideep.navigation.perception import FreeSpaceMemory

    x, y = birdseye_xy((80, 80), 0.075)
    # An obstacle 1.2 m ahead, seen; then the robot drives 1 m forward and it is in the
    # blind disc (NaN) of the new grid.
    first = np.where(np.hypot(x - 1.2, y) < 0.1, 0.0, 1.0).astype(np.float32)
    first[np.hypot(x, y) < 0.55] = np.nan
    second = np.ones_like(first)
    second[np.hypot(x, y) < 0.55] = np.nan
    memory = FreeSpaceMemory()
    memory.update(first, 0.075, np.zeros(3))
    filled = memory.update(second, 0.075, np.array([1.0, 0.0, 0.0]))
    near = np.hypot(x - 0.2, y) < 0.05
    assert np.all(filled[near] == 0.0)  # the obstacle, now 0.2 m ahead
    assert np.isfinite(filled[np.hypot(x, y) < 0.3]).all()
    assert np.array_equal(filled[np.isfinite(second)], second[np.isfinite(second)])  # seen now wins


def test_memory_forgets_cells_not_seen_for_max_age_frames():
    from omnideep.navigation.perception import FreeSpaceMemory

    memory = FreeSpaceMemory(max_age=3)
    seen = np.zeros((20, 20), np.float32)
    blind = np.full((20, 20), np.nan, np.float32)
    memory.update(seen, 0.05, np.zeros(3))
    for _ in range(3):
        assert np.isfinite(memory.update(blind, 0.05, np.zeros(3))).all()  # remembered
    assert np.isnan(memory.update(blind, 0.05, np.zeros(3))).all()  # 4 frames unseen: forgotten
    with pytest.raises(ValueError, match="max_age"):
        FreeSpaceMemory(max_age=0)
