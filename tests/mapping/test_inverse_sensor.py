"""Inverse sensor models: vision (free 0, border 1 with a Gaussian, unknown 0.5) and laser."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.mapping.inverse_sensor import (
    InverseSensorConfig,
    LaserInverseConfig,
    inverse_sensor_birdseye,
    inverse_sensor_laser,
    local_grid_points,
)
from omnideep.sim.laser import LaserConfig, laser_azimuths

RES = 0.05


def test_local_grid_points_follow_the_birdseye_axes():
    x, y = local_grid_points((5, 7), RES)
    # Row 0 is forward (+x), column 0 is left (+y), the centre cell is the robot.
    assert x[0, 3] == pytest.approx(2 * RES) and y[2, 0] == pytest.approx(3 * RES)
    assert x[2, 3] == 0 and y[2, 3] == 0


def test_birdseye_model_free_border_gaussian_unknown():
    free_prob = np.zeros((41, 41), np.float32)
    free_prob[10:, :] = 1.0  # floor up to 0.5 m ahead of the robot (row 20), obstacle beyond
    valid = np.ones_like(free_prob, bool)
    valid[:, 36:] = False  # an unseen strip on the right
    cfg = InverseSensorConfig(sigma=0.05)
    out = inverse_sensor_birdseye(free_prob, RES, valid=valid, config=cfg)
    assert out.shape == (41, 41) and out.dtype == np.float32
    np.testing.assert_allclose(out[10:, :36], 0.0)  # certain floor: occupancy 0
    np.testing.assert_allclose(
        out[9, 5:36], 1.0
    )  # the border: first obstacle on each line of sight
    # Beyond it along the line of sight: 0.5 + 0.5 exp(-d^2 / 2 sigma^2), unknown past 3 sigma.
    # The forward line of sight meets its first obstacle cell (row 9) 0.55 m out.
    for row in (8, 7, 6):
        d = (20 - row) * RES - 0.55
        assert out[row, 20] == pytest.approx(0.5 + 0.5 * np.exp(-0.5 * (d / 0.05) ** 2), abs=1e-6)
    np.testing.assert_allclose(out[:5, 20], 0.5)
    np.testing.assert_allclose(out[:, 36:], 0.5)  # unseen: unknown
    assert np.all(np.diff(out[:10, 20]) >= 0)  # fades monotonically away from the border


def _wedge(half_angle: float, near: float) -> np.ndarray:
    """Floor within ``near`` metres of the robot and in a forward wedge (a view through a doorway)."""
    x, y = local_grid_points((81, 81), RES)
    return ((np.hypot(x, y) < near) | ((x > 0) & (np.abs(np.arctan2(y, x)) < half_angle))).astype(
        np.float32
    )


def test_ray_border_ignores_occlusion_edges_and_edge_border_does_not():
    free_prob = _wedge(np.deg2rad(15), 0.5)
    x, y = local_grid_points((81, 81), RES)
    r, az = np.hypot(x, y), np.arctan2(y, x)
    # Cells just outside the wedge's side, 1.5 m out: an occlusion edge along the line of sight.
    side = (free_prob == 0) & (np.abs(r - 1.5) < 0.3) & (np.abs(np.abs(az) - np.deg2rad(15)) < 0.04)
    ring = (free_prob == 0) & (r < 0.54) & (np.abs(az) > 0.5)  # the obstacle ring next to the floor
    assert side.sum() > 10 and ring.sum() > 10
    ray = inverse_sensor_birdseye(free_prob, RES)
    edge = inverse_sensor_birdseye(free_prob, RES, config=InverseSensorConfig(border="edge"))
    assert np.all(ray[side] == 0.5)  # unknown: seen past the border of their own line of sight
    assert np.mean(edge[side] == 1.0) > 0.5  # the literal edge model calls them obstacles
    assert np.mean(ray[ring] == 1.0) > 0.9 and np.mean(edge[ring] == 1.0) > 0.9


def test_birdseye_model_soft_free_probabilities_and_no_border_at_the_view_edge():
    free_prob = np.full((9, 9), 0.8, np.float32)
    valid = np.zeros((9, 9), bool)
    valid[2:7, 2:7] = True
    out = inverse_sensor_birdseye(free_prob, RES, valid=valid)
    np.testing.assert_allclose(out[2:7, 2:7], 0.2, atol=1e-6)  # 1 - p_free
    assert np.all(out[~valid] == 0.5)  # unseen cells next to the floor are no border


def test_birdseye_model_rejects_bad_input():
    with pytest.raises(ValueError, match="free_prob"):
        inverse_sensor_birdseye(np.zeros((3, 4, 1)), RES)
    with pytest.raises(ValueError, match="valid"):
        inverse_sensor_birdseye(np.zeros((3, 4)), RES, valid=np.ones((4, 3), bool))
    with pytest.raises(ValueError, match="sigma"):
        InverseSensorConfig(sigma=0.0)
    with pytest.raises(ValueError, match="border"):
        InverseSensorConfig.from_dict({"border": "blob"})
    with pytest.raises(ValueError, match="unknown"):
        InverseSensorConfig.from_dict({"sigmaa": 1.0})


def test_laser_model_free_hit_unknown():
    cfg = LaserConfig()
    az = laser_azimuths(cfg)
    ranges = np.full(len(az), cfg.max_range, np.float32)
    ranges[90] = 2.0  # the beam straight ahead hits at 2 m from the scanner
    size = (161, 161)
    lcfg = LaserInverseConfig()
    out = inverse_sensor_laser(
        ranges, az, size=size, resolution=RES, max_range=cfg.max_range, mount_x=0.0, config=lcfg
    )
    x, y = local_grid_points(size, RES)
    ahead = np.abs(y) < 1e-9
    on = lambda d: ahead & (np.abs(x - d) < 1e-9)  # noqa: E731
    assert out[on(1.0)] == pytest.approx(lcfg.p_free)
    assert out[on(2.0)] == pytest.approx(lcfg.p_occupied)
    assert out[on(3.0)] == pytest.approx(0.5)  # behind the hit
    assert out[on(-1.0)] == pytest.approx(0.5)  # behind the scanner: outside the field of view
    # Max-range beams mark free space, never an obstacle.
    left = (np.abs(x) < 1e-9) & (np.abs(y - 3.0) < 1e-9)
    assert out[left] == pytest.approx(lcfg.p_free)
    assert out.max() == pytest.approx(lcfg.p_occupied)


def test_laser_model_rejects_bad_beams():
    with pytest.raises(ValueError, match="ranges and azimuths"):
        inverse_sensor_laser(np.ones(3), np.arange(4.0), size=(5, 5), resolution=RES, max_range=8.0)
    with pytest.raises(ValueError, match="increasing"):
        inverse_sensor_laser(
            np.ones(3), np.array([0.0, 0.2, 0.1]), size=(5, 5), resolution=RES, max_range=8.0
        )


def test_birdseye_model_max_range_leaves_far_cells_unknown():
    free_prob = np.ones((81, 81), np.float32)
    free_prob[:5, :] = 0.0  # a wall 1.75 m ahead
    x, y = local_grid_points((81, 81), RES)
    r = np.hypot(x, y)
    out = inverse_sensor_birdseye(free_prob, RES, config=InverseSensorConfig(max_range=1.0))
    np.testing.assert_allclose(out[r > 1.0], 0.5)  # beyond the range: unknown, the wall too
    np.testing.assert_allclose(out[r <= 1.0], 0.0)  # within it: the floor
    full = inverse_sensor_birdseye(free_prob, RES)
    assert full[4, 40] == 1.0  # without the range the wall is the border
    with pytest.raises(ValueError, match="max_range"):
        InverseSensorConfig(max_range=0.0)
