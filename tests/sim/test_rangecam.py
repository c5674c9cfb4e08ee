"""The range camera: floor depth, noise growth, dropouts, presets and extrinsics."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from omnideep.sim.rangecam import (
    MaterialReflectivity,
    RangeCameraConfig,
    material_reflectivity,
    range_camera_geometry,
    range_camera_rotation,
    render_range_camera,
    standard_normal_table,
)

CLEAN = dict(
    noise_a=0.0, noise_b=0.0, noise_c=0.0, dropout_rate=0.0, min_signal=0.0, max_incidence_deg=90.0
)


@pytest.fixture(scope="module")
def hall(make_box_room):
    # a floor with walls far away: the camera's view of the floor is unobstructed
    return make_box_room(40.0, 40.0, 3.0)


def _floor_depth(config: RangeCameraConfig) -> np.ndarray:
    """Analytic z depth of the floor for every pixel (inf where the ray does not go down)."""
    fx, fy, cx, cy = config.intrinsics
    v, u = np.mgrid[0 : config.height, 0 : config.width].astype(np.float64)
    ray = np.stack(
        [(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], axis=-1
    )  # z = 1: z depth per unit
    down = -(ray @ range_camera_rotation(config.tilt_deg).T)[
        ..., 2
    ]  # metres of drop per unit z depth
    return np.where(down > 0, config.position[2] / np.where(down > 0, down, 1.0), np.inf)


def test_rotation_is_proper_and_points_forward_and_down():
    r = range_camera_rotation(30.0)
    np.testing.assert_allclose(r @ r.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    np.testing.assert_allclose(
        r[:, 2], [math.cos(math.radians(30)), 0.0, -math.sin(math.radians(30))], atol=1e-12
    )
    np.testing.assert_allclose(r[:, 0], [0.0, -1.0, 0.0], atol=1e-12)  # image right = robot right


def test_floor_depth_matches_the_analytic_value(hall):
    cfg = RangeCameraConfig.pmd(**CLEAN, max_range=30.0)
    depth = render_range_camera(hall, np.array([20.0, 20.0, 0.7]), cfg, np.random.default_rng(0))
    assert depth.shape == (204, 204) and depth.dtype == np.float32
    expected = _floor_depth(cfg)
    assert np.isfinite(expected).all()  # the whole view is floor
    np.testing.assert_allclose(depth, expected, rtol=2e-4)


def test_kinect_preset_and_max_range(hall):
    cfg = RangeCameraConfig.kinect(**CLEAN)
    assert (cfg.width, cfg.height, cfg.hfov_deg, cfg.vfov_deg) == (320, 240, 57.0, 43.0)
    depth = render_range_camera(hall, np.array([20.0, 20.0, 0.0]), cfg, np.random.default_rng(0))
    expected = _floor_depth(cfg)
    beyond = expected > cfg.max_range
    assert beyond.any() and (~beyond).any()
    assert (depth[beyond] == 0).all()
    np.testing.assert_allclose(depth[~beyond], expected[~beyond], rtol=2e-4)


def test_dropouts_occur_at_the_configured_rate(hall):
    cfg = RangeCameraConfig.pmd(**{**CLEAN, "dropout_rate": 0.2}, max_range=30.0)
    depth = render_range_camera(hall, np.array([20.0, 20.0, 0.0]), cfg, np.random.default_rng(1))
    assert (depth == 0).mean() == pytest.approx(0.2, abs=0.01)


def test_dropout_rates_zero_and_one_are_exact(hall):
    pose = np.array([20.0, 20.0, 0.0])
    for rate, zeros in ((0.0, 0.0), (1.0, 1.0)):
        cfg = RangeCameraConfig.pmd(**{**CLEAN, "dropout_rate": rate}, max_range=30.0)
        depth = render_range_camera(hall, pose, cfg, np.random.default_rng(4))
        assert (depth == 0).mean() == zeros


def test_noise_grows_with_distance(hall):
    cfg = RangeCameraConfig.pmd(
        dropout_rate=0.0, min_signal=0.0, max_range=30.0, noise_a=0.002, noise_b=0.0, noise_c=0.004
    )
    depth = render_range_camera(hall, np.array([20.0, 20.0, 0.0]), cfg, np.random.default_rng(2))
    expected = _floor_depth(cfg)
    err = depth - expected
    for lo, hi in ((1.2, 1.5), (3.0, 4.0)):
        band = (expected > lo) & (expected < hi)
        z = expected[band]
        predicted = np.sqrt(np.mean((cfg.noise_a + cfg.noise_c * z**2) ** 2))
        assert np.std(err[band]) == pytest.approx(predicted, rel=0.1)


def test_dark_and_oblique_surfaces_drop_out(hall):
    cfg = RangeCameraConfig.pmd(**{**CLEAN, "min_signal": 0.005}, max_range=30.0)
    pose = np.array([20.0, 20.0, 0.0])
    bright = render_range_camera(
        hall, pose, cfg, np.random.default_rng(3), reflectivity=lambda h: np.ones(len(h.t))
    )
    dark = render_range_camera(
        hall, pose, cfg, np.random.default_rng(3), reflectivity=lambda h: np.full(len(h.t), 0.1)
    )
    expected = _floor_depth(cfg)
    # signal = rho cos(incidence) / z^2: the dark floor vanishes where it is far (and grazing)
    assert (bright > 0).mean() > 0.99
    assert 0.05 < (dark > 0).mean() < 0.9
    assert expected[dark > 0].max() < expected[(bright > 0) & (dark == 0)].min() + 0.5
    oblique = dataclasses.replace(cfg, min_signal=0.0, max_incidence_deg=70.0)
    d = render_range_camera(hall, pose, oblique, np.random.default_rng(3))
    far = (
        expected > cfg.position[2] / math.cos(math.radians(70.0)) * 1.05
    )  # floor seen beyond 70 deg incidence
    assert far.any() and (d[far] == 0).all()


def test_config_presets_and_errors():
    cfg = RangeCameraConfig.from_dict({"preset": "kinect", "tilt_deg": 20})
    assert (cfg.width, cfg.tilt_deg, cfg.max_range) == (320, 20.0, 4.5)
    assert RangeCameraConfig.from_dict({}) == RangeCameraConfig.pmd()
    with pytest.raises(ValueError, match="preset"):
        RangeCameraConfig.from_dict({"preset": "lidar"})
    with pytest.raises(ValueError, match="fov"):
        RangeCameraConfig.from_dict({"fov": 3})
    g = range_camera_geometry(RangeCameraConfig.pmd())
    assert g.rays_robot.shape == (204 * 204, 3)
    np.testing.assert_allclose(np.linalg.norm(g.rays_robot, axis=1), 1.0, atol=1e-6)


def test_extrinsics_map_the_optical_axis_and_centre():
    cfg = RangeCameraConfig.pmd()
    t = cfg.robot_from_camera
    np.testing.assert_allclose(t[:3, 3], cfg.position)
    # a point 2 m along the optical axis lies ahead of the robot and below the camera
    p = t @ np.array([0.0, 0.0, 2.0, 1.0])
    tilt = math.radians(cfg.tilt_deg)
    np.testing.assert_allclose(
        p[:3],
        [cfg.position[0] + 2 * math.cos(tilt), 0.0, cfg.position[2] - 2 * math.sin(tilt)],
        atol=1e-12,
    )
    k = cfg.camera_matrix
    assert k[0, 2] == pytest.approx((cfg.width - 1) / 2) and k[0, 0] == pytest.approx(
        cfg.width / 2 / math.tan(math.radians(20))
    )


def test_table_normals_have_unit_variance_and_gaussian_tails():
    z = standard_normal_table(np.random.default_rng(0), 400_000)
    assert z.dtype == np.float32 and z.shape == (400_000,)
    np.testing.assert_array_equal(z, standard_normal_table(np.random.default_rng(0), 400_000))
    assert abs(z.mean()) < 0.01 and z.std() == pytest.approx(1.0, abs=0.01)
    for k, share in ((1.0, 0.3173), (2.0, 0.0455), (3.0, 0.0027)):  # two-sided Gaussian tails
        assert (np.abs(z) > k).mean() == pytest.approx(share, rel=0.1)
    assert np.abs(z).max() < 4.4


def test_material_reflectivity_reads_the_mean_albedo_and_zero_for_misses():
    refl = material_reflectivity(np.array([[0.2, 0.4, 0.6], [1.0, 1.0, 1.0]], np.float32))
    assert isinstance(refl, MaterialReflectivity)
    np.testing.assert_allclose(refl.of_materials(np.array([0, 1, -1, 2, 7])), [0.4, 1, 0, 0, 0])
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        material_reflectivity(np.ones((2, 4)))


def test_any_reflectivity_function_gets_the_same_result_as_the_material_table(make_box_room):
    # walls of distinct materials: the per-material table and a function of the hits agree
    room = make_box_room(6.0, 4.0, 3.0)
    refl = material_reflectivity(np.linspace(0.05, 1.0, 18)[:, None].repeat(3, 1))
    cfg = RangeCameraConfig.pmd(min_signal=0.02)
    pose = np.array([1.0, 2.0, 0.3])
    table = render_range_camera(room, pose, cfg, np.random.default_rng(5), reflectivity=refl)
    func = render_range_camera(
        room, pose, cfg, np.random.default_rng(5), reflectivity=lambda h: refl(h) + 0.0
    )
    np.testing.assert_array_equal(table, func)
    assert 0.05 < (table == 0).mean() < 0.95  # the dark materials drop out, the bright do not
