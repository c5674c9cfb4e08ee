"""The laser-fitted image-to-metric regression of thesis 8.3.2 (omnideep.mapping.range_regression)."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.geometry.birdseye import birdseye_grid
from omnideep.mapping.range_regression import (
    RangeRegression,
    beam_directions,
    border_radii,
    calibrated_ranges,
    fit_range_regression,
    floor_pixels,
    laser_targets,
    regression_birdseye_grid,
)
from omnideep.sim.simulator import RigConfig


@pytest.fixture(scope="module")
def rig():
    return RigConfig()


def test_fit_recovers_the_curve_despite_outliers():
    rng = np.random.default_rng(0)
    r = rng.uniform(20, 90, 2000)
    truth = 1e-5 * r**3 - 1e-3 * r**2 + 0.06 * r + 0.2
    d = truth + rng.normal(0, 0.01, r.size)
    bad = rng.random(r.size) < 0.3  # a third of the beams hit a table's legs: much nearer
    d[bad] *= rng.uniform(0.3, 0.8, bad.sum())
    reg = fit_range_regression(r, d)
    grid = np.linspace(25, 85, 50)
    np.testing.assert_allclose(reg.range_of(grid), 1e-5 * grid**3 - 1e-3 * grid**2 + 0.06 * grid + 0.2, atol=0.02)
    assert reg.inliers < 0.8 * reg.samples  # the outliers were left out
    # a plain least-squares fit is pulled down by them
    ls = np.polyfit(r, d, 3)
    assert np.abs(np.polyval(ls, grid) - reg.range_of(grid)).max() > 0.1


def test_radius_of_inverts_range_of():
    reg = RangeRegression(coef=(1e-5, -1e-3, 0.06, 0.2), r_min=20.0, r_max=90.0)
    r = np.linspace(21, 89, 30)
    np.testing.assert_allclose(reg.radius_of(reg.range_of(r)), r, atol=0.05)
    assert np.isnan(reg.radius_of(np.array([100.0]))[0])  # beyond the fitted radii


def test_border_radii_find_the_edge_of_a_floor_disc():
    h = w = 201
    v, u = np.mgrid[0:h, 0:w]
    p = (np.hypot(u - 100, v - 100) < 40).astype(np.float32)
    az = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    dirs = np.stack([np.cos(az), np.sin(az)], axis=1)
    radii = border_radii(p, np.array([100.0, 100.0]), dirs, r_min=5, r_max=99)
    np.testing.assert_allclose(radii, 40.0, atol=1.0)
    assert np.isnan(border_radii(np.ones((h, w), np.float32), np.array([100.0, 100.0]), dirs, 5, 90)).all()
    with pytest.raises(ValueError, match=r"\(B, 2\)"):
        border_radii(p, np.array([100.0, 100.0]), az, 5, 90)


def test_calibrated_ranges_round_trip_floor_points(rig):
    cam, h = rig.camera, rig.camera_height
    az = np.array([0.0, 0.7, -1.9, 3.0])
    dist = np.array([0.8, 1.5, 2.2, 3.0])
    xy = np.stack([dist * np.cos(az), dist * np.sin(az)], axis=1)
    centre, dirs = beam_directions(cam, h, az)
    radii = np.linalg.norm(floor_pixels(cam, h, xy) - centre, axis=1)
    np.testing.assert_allclose(calibrated_ranges(cam, h, centre, dirs, radii), dist, rtol=1e-3)


def test_laser_targets_are_robot_centred_and_drop_no_returns():
    az, d = laser_targets(np.array([1.0, 8.0, 2.0]), np.array([-0.5, 0.0, np.pi / 2]), mount_x=0.2, max_range=8.0)
    assert len(d) == 2
    np.testing.assert_allclose(d[1], np.hypot(0.2, 2.0))
    np.testing.assert_allclose(az[1], np.arctan2(2.0, 0.2))


def test_regression_grid_fitted_on_the_calibration_matches_the_calibrated_grid(rig):
    cam, h = rig.camera, rig.camera_height
    dist = np.linspace(0.4, 3.5, 200)
    centre, _ = beam_directions(cam, h, np.zeros(1))
    radii = np.linalg.norm(floor_pixels(cam, h, np.stack([dist, np.zeros_like(dist)], axis=1)) - centre, axis=1)
    reg = fit_range_regression(radii, dist, degree=5, residual_threshold=0.01)
    uv, valid = regression_birdseye_grid(reg, cam, camera_height=h, size=(40, 40), resolution=0.1)
    ref_uv, ref_valid = birdseye_grid(cam, camera_height=h, size=(40, 40), resolution=0.1)
    both = valid & ref_valid.numpy()
    assert both.sum() > 0.5 * ref_valid.numpy().sum()
    err = np.linalg.norm(uv - ref_uv.numpy(), axis=-1)[both]
    assert np.median(err) < 0.3 and err.max() < 1.5  # pixels


def test_save_load_round_trip_and_bad_file(tmp_path):
    reg = RangeRegression(coef=(0.001, 0.05, 0.1), r_min=10.0, r_max=80.0, inliers=5, samples=9)
    reg.save(tmp_path / "r.json")
    assert RangeRegression.load(tmp_path / "r.json") == reg
    (tmp_path / "bad.json").write_text('{"coef": [1.0]}')
    with pytest.raises(ValueError, match="bad.json"):
        RangeRegression.load(tmp_path / "bad.json")
