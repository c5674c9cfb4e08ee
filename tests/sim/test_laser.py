"""The SICK LMS-200 laser: beam layout, analytic ranges in a box room, max range, noise."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from omnideep.sim.laser import LaserConfig, laser_azimuths, render_laser

IDEAL = LaserConfig(noise_std=0.0, dropout_rate=0.0)


def _box_ranges(
    x: float, y: float, yaw: float, az: np.ndarray, width: float, depth: float
) -> np.ndarray:
    """Distance from (x, y) to the walls of the box [0, width] x [0, depth] along yaw + az."""
    a = yaw + az
    dx, dy = np.cos(a), np.sin(a)
    with np.errstate(divide="ignore"):
        tx = np.where(dx > 1e-12, (width - x) / dx, np.where(dx < -1e-12, -x / dx, np.inf))
        ty = np.where(dy > 1e-12, (depth - y) / dy, np.where(dy < -1e-12, -y / dy, np.inf))
    return np.minimum(tx, ty)


def test_beam_layout():
    az = laser_azimuths(LaserConfig())
    assert az.shape == (181,)
    np.testing.assert_allclose(az, -math.pi / 2 + np.arange(181) * math.pi / 180, atol=1e-12)


@pytest.mark.parametrize("pose", [(3.0, 2.0, 0.0), (5.5, 4.0, 2.3), (1.0, 1.0, -0.7)])
def test_ranges_in_a_box_room_are_the_analytic_distances(make_box_room, pose):
    room = make_box_room(8.0, 6.0, 2.8)
    x, y, yaw = pose
    ranges = render_laser(room, np.array(pose), IDEAL, np.random.default_rng(0))
    assert ranges.shape == (181,) and ranges.dtype == np.float32
    sx, sy = x + IDEAL.mount_x * math.cos(yaw), y + IDEAL.mount_x * math.sin(yaw)
    expected = np.minimum(
        _box_ranges(sx, sy, yaw, laser_azimuths(IDEAL), 8.0, 6.0), IDEAL.max_range
    )
    np.testing.assert_allclose(ranges, expected, atol=1e-4)


def test_nothing_within_range_reads_max_range(make_box_room):
    hall = make_box_room(30.0, 30.0, 3.0)
    ranges = render_laser(hall, np.array([15.0, 15.0, 0.0]), IDEAL, np.random.default_rng(0))
    np.testing.assert_array_equal(ranges, np.full(181, 8.0, np.float32))


def test_noise_and_lost_returns(make_box_room):
    room = make_box_room(8.0, 6.0, 2.8)
    pose = np.array([3.0, 3.0, 0.0])
    clean = render_laser(room, pose, IDEAL, np.random.default_rng(0))
    noisy_cfg = dataclasses.replace(IDEAL, noise_std=0.02)
    errors = np.concatenate(
        [render_laser(room, pose, noisy_cfg, np.random.default_rng(k)) - clean for k in range(40)]
    )
    assert np.std(errors) == pytest.approx(0.02, rel=0.1)
    lossy = dataclasses.replace(IDEAL, dropout_rate=0.5)
    lost = np.mean(
        [render_laser(room, pose, lossy, np.random.default_rng(k)) == 8.0 for k in range(20)]
    )
    assert lost == pytest.approx(0.5, abs=0.05)


def test_config_errors():
    with pytest.raises(ValueError, match="beams"):
        LaserConfig.from_dict({"beams": 10})
    with pytest.raises(ValueError, match="max_range"):
        LaserConfig(max_range=-1.0)
