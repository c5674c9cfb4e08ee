"""The omni camera: rays, ground truth, image orientation, camera effects, determinism."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from omnideep.classes import IGNORE, LAYOUT, SEMANTIC
from omnideep.geometry.camera import pixel_grid
from omnideep.sim.omnicam import (
    NO_INSTANCE,
    CameraEffects,
    apply_camera_effects,
    cast_omni,
    default_omni_camera,
    omni_geometry,
    omni_ground_truth,
    random_bytes,
    rays_to_world,
    render_omni,
    world_rays,
)

HEIGHT = 1.1
CAMERA = default_omni_camera(128)


@pytest.fixture(scope="module")
def geometry():
    return omni_geometry(CAMERA, HEIGHT)


def _render(scene, shader, pose, geometry, effects=None, seed=0):
    return render_omni(
        scene,
        shader,
        np.asarray(pose, float),
        geometry,
        effects or CameraEffects.ideal(),
        np.random.default_rng(seed),
    )


def test_default_camera_sees_75_degrees_from_the_floor_to_above_the_horizon():
    cam = default_omni_camera()
    assert (cam.width, cam.height) == (256, 256)
    assert 0.8 <= cam.xi <= 0.9
    top = math.degrees(cam.angle_from_axis(cam.r_max))
    bottom = math.degrees(cam.angle_from_axis(cam.r_min))
    assert top == pytest.approx(102.5, abs=0.01)  # 12.5 deg above the horizon
    assert top - bottom == pytest.approx(75.0, abs=0.01)
    # the blind spot's edge looks at the floor beyond the Pioneer's body (0.26 m)
    assert HEIGHT * math.tan(math.radians(bottom)) > 0.4


def test_valid_is_the_camera_annulus(room, shader, geometry):
    r = _render(room, shader, [3.0, 2.0, 0.0], geometry)
    expected = CAMERA.valid_pixels(
        pixel_grid(CAMERA.height, CAMERA.width, dtype=torch.float64)
    ).numpy()
    np.testing.assert_array_equal(r.valid, expected)
    assert (r.semantic[~r.valid] == IGNORE).all() and (r.layout[~r.valid] == IGNORE).all()
    assert (r.instance[~r.valid] == NO_INSTANCE).all() and (r.range[~r.valid] == 0).all()
    assert (r.semantic[r.valid] != IGNORE).all()


def test_floor_pixels_are_where_rays_hit_the_floor(room, shader, geometry):
    pose = np.array([3.0, 2.0, 0.4])
    r = _render(room, shader, pose, geometry)
    # analytic floor hit of every annulus ray (the room's floor spans 0..8 x 0..6)
    c, s = math.cos(pose[2]), math.sin(pose[2])
    d = geometry.rays_robot.astype(np.float64)
    dx, dy, dz = c * d[:, 0] - s * d[:, 1], s * d[:, 0] + c * d[:, 1], d[:, 2]
    down = dz < 0
    t = np.where(down, HEIGHT / np.where(down, -dz, 1.0), np.inf)
    x, y = pose[0] + t * dx, pose[1] + t * dy
    margin = 0.05
    inside = down & (x > margin) & (x < 8 - margin) & (y > margin) & (y < 6 - margin)
    outside = ~down | (x < -margin) | (x > 8 + margin) | (y < -margin) | (y > 6 + margin)
    sem = r.semantic.ravel()[geometry.pixel_index]
    floor = SEMANTIC.index("floor")
    assert inside.sum() > 1000 and outside.sum() > 1000
    assert (sem[inside] == floor).all()
    assert (sem[outside] != floor).all()
    # and the range of floor pixels is the analytic distance
    rng_px = r.range.ravel()[geometry.pixel_index]
    np.testing.assert_allclose(rng_px[inside], t[inside], rtol=1e-4)


def _pixel_at(azimuth: float, theta: float) -> tuple[int, int]:
    """Row and column of the ray at robot azimuth ``azimuth`` and ``theta`` from the nadir."""
    rad = CAMERA.radius_at_angle(theta)
    u = CAMERA.cx - rad * math.sin(azimuth)
    v = CAMERA.cy - rad * math.cos(azimuth)
    return int(round(v)), int(round(u))


@pytest.mark.parametrize("yaw", [0.0, math.pi / 2, -2.0])
def test_layout_of_walls_ahead_and_aside_in_the_robot_frame(room, shader, geometry, yaw):
    # the room is axis-aligned; turn the robot by multiples of 90 deg plus a generic one
    r = _render(room, shader, [4.0, 3.0, yaw], geometry)
    horizon = math.pi / 2 + math.radians(5)
    for azimuth, expected in (
        (0.0, "plane-x"),
        (math.pi, "plane-x"),
        (math.pi / 2, "plane-y"),
        (-math.pi / 2, "plane-y"),
    ):
        v, u = _pixel_at(azimuth, horizon)
        assert r.semantic[v, u] == SEMANTIC.index("vertical")
        if yaw == -2.0:  # a generic yaw: the wall normal in the robot frame is oblique; just a wall
            assert r.layout[v, u] in (LAYOUT.index("plane-x"), LAYOUT.index("plane-y"))
        else:
            assert r.layout[v, u] == LAYOUT.index(expected), (azimuth, yaw)
    v, u = _pixel_at(0.0, math.radians(35))
    assert r.layout[v, u] == LAYOUT.index("plane-z")  # the floor


def test_forward_is_up_and_left_is_left(room, shader, geometry):
    # walls: x = 8 has material 3, y = 6 (the robot's left at yaw 0) material 5
    r = _render(room, shader, [4.0, 3.0, 0.0], geometry)
    v, u = _pixel_at(0.0, math.pi / 2)
    assert v < CAMERA.cy and abs(u - CAMERA.cx) <= 1
    v_left, u_left = _pixel_at(math.pi / 2, math.pi / 2)
    assert u_left < CAMERA.cx
    # the wall ahead and the wall on the left have the colours of their materials
    assert r.rgb[v, u, 1] > r.rgb[v, u, 0]  # material 3 is green
    assert r.rgb[v_left, u_left, 0] > r.rgb[v_left, u_left, 2]  # material 5 is yellow


def test_turning_the_robot_turns_the_image_about_its_centre(room, shader, geometry):
    a = _render(room, shader, [3.5, 2.5, 0.3], geometry)
    b = _render(room, shader, [3.5, 2.5, 0.3 + math.pi / 2], geometry)
    # yaw + 90 deg: the world turns 90 deg clockwise on screen
    a_turned = np.rot90(a.semantic, k=-1)
    both = a.valid & b.valid
    assert (a_turned[both] == b.semantic[both]).mean() > 0.98
    diff = np.abs(np.rot90(a.rgb, k=-1).astype(int) - b.rgb.astype(int))[both]
    assert (diff.max(axis=1) <= 8).mean() > 0.95


def test_ideal_effects_are_gamma_only_and_black_outside_the_rim(geometry):
    n = len(geometry.pixel_index)
    rgb = apply_camera_effects(
        np.full((n, 3), 0.2, np.float32), geometry, CameraEffects.ideal(), np.random.default_rng(0)
    )
    expected = round(255 * 0.2 ** (1 / 2.2))
    assert np.abs(rgb[geometry.valid].astype(int) - expected).max() <= 1
    outside = geometry.radius > geometry.r_max + 1
    assert (rgb[outside] == 0).all()
    blind = geometry.radius < geometry.r_min - 1
    assert rgb[blind].mean() < 0.6 * expected  # the camera's dark reflection


@pytest.mark.parametrize("gamma", [2.2, 1.0, 0.5])
def test_gamma_encoding_rounds_the_power_law_to_8_bits(geometry, gamma):
    # every linear value from below black to above white, gamma only: 255 x^(1 / gamma)
    # rounded, clipped to 0..255 (ties and float rounding may differ by one level)
    n = len(geometry.pixel_index)
    x = np.geomspace(1e-9, 1.2, n).astype(np.float32)
    effects = dataclasses.replace(CameraEffects.ideal(), gamma=gamma, blind_spot=False)
    rgb = apply_camera_effects(np.repeat(x[:, None], 3, axis=1), geometry, effects, np.random.default_rng(0))
    got = rgb.reshape(-1, 3)[geometry.pixel_index]
    expected = np.clip(np.rint(255 * np.clip(x.astype(np.float64), 0, 1) ** (1 / gamma)), 0, 255)
    diff = np.abs(got.astype(int) - expected[:, None].astype(int))
    assert diff.max() <= 1 and (diff > 0).mean() < 1e-3
    assert got[0].max() == 0 and got[-1].min() == 255


def test_world_rays_equal_the_rotation_to_float32_rounding(geometry):
    rng = np.random.default_rng(5)
    for _ in range(5):
        x, y, yaw = rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(-math.pi, math.pi)
        rays = world_rays(np.array([x, y, yaw]), geometry.rays_robot, np.array([0.1, -0.2, HEIGHT]))
        r = geometry.rays_robot.astype(np.float64)
        c, s = math.cos(yaw), math.sin(yaw)
        expected = np.stack([c * r[:, 0] - s * r[:, 1], s * r[:, 0] + c * r[:, 1], r[:, 2]], axis=1)
        np.testing.assert_allclose(rays[:, 3:], expected, rtol=0, atol=3e-7)
        origin = [x + c * 0.1 + s * 0.2, y + s * 0.1 - c * 0.2, HEIGHT]
        np.testing.assert_allclose(rays[:, :3], np.tile(origin, (len(r), 1)), rtol=1e-6)


def test_effects_add_noise_vignetting_and_jpeg(geometry):
    n = len(geometry.pixel_index)
    rad = np.full((n, 3), 0.2, np.float32)
    eff = CameraEffects(
        auto_exposure=False,
        exposure_jitter=0.0,
        white_balance_jitter=0.0,
        blur_sigma_px=0.0,
        jpeg_quality=0,
    )
    a = apply_camera_effects(rad, geometry, eff, np.random.default_rng(0)).astype(float)
    ring_in = geometry.valid & (geometry.radius < geometry.r_min + 5)
    ring_out = geometry.valid & (geometry.radius > geometry.r_max - 5)
    assert a[ring_in].mean() > a[ring_out].mean() + 5  # vignetting darkens the rim
    assert a[ring_in].std() > 0.5  # sensor noise
    b = apply_camera_effects(rad, geometry, eff, np.random.default_rng(1)).astype(float)
    assert np.abs(a - b).mean() > 0.1  # noise depends on the generator
    jpeg = CameraEffects(
        auto_exposure=False,
        exposure_jitter=0.0,
        white_balance_jitter=0.0,
        blur_sigma_px=0.0,
        jpeg_quality=20,
    )
    c = apply_camera_effects(rad, geometry, jpeg, np.random.default_rng(0)).astype(float)
    assert np.abs(c - a).mean() > 0.2


def test_auto_exposure_brings_dim_scenes_up(geometry):
    n = len(geometry.pixel_index)
    eff = CameraEffects(
        exposure_jitter=0.0,
        white_balance_jitter=0.0,
        vignetting=0.0,
        blur_sigma_px=0.0,
        shot_noise=0.0,
        read_noise=0.0,
        jpeg_quality=0,
    )
    dim = apply_camera_effects(
        np.full((n, 3), 0.05, np.float32), geometry, eff, np.random.default_rng(0)
    )
    expected = round(255 * eff.auto_exposure_target ** (1 / eff.gamma))
    assert abs(int(np.median(dim[geometry.valid])) - expected) <= 1


def test_same_generator_same_image(room, shader, geometry):
    a = _render(room, shader, [3.0, 2.0, 1.0], geometry, CameraEffects(), seed=5)
    b = _render(room, shader, [3.0, 2.0, 1.0], geometry, CameraEffects(), seed=5)
    c = _render(room, shader, [3.0, 2.0, 1.0], geometry, CameraEffects(), seed=6)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    assert not np.array_equal(a.rgb, c.rgb)
    np.testing.assert_array_equal(a.semantic, c.semantic)


def test_effects_config_rejects_bad_values():
    with pytest.raises(ValueError, match="vignetting"):
        CameraEffects(vignetting=1.5)
    with pytest.raises(ValueError, match="sharpness"):
        CameraEffects.from_dict({"sharpness": 1.0})
    with pytest.raises(ValueError, match=r"radiance must have shape"):
        apply_camera_effects(
            np.zeros((3, 3), np.float32),
            omni_geometry(CAMERA, HEIGHT),
            CameraEffects(),
            np.random.default_rng(0),
        )


def test_rays_follow_the_image_azimuth_convention_for_any_camera_model():
    from omnideep.geometry.frames import azimuth_of_pixel
    from omnideep.geometry.scaramuzza import ScaramuzzaCamera

    scara = ScaramuzzaCamera(
        ss=(-40.0, 0.0, 0.0125),
        invpol=(),
        cx=47.5,
        cy=47.5,
        width=96,
        height=96,
        r_min=8.0,
        r_max=46.0,
    )
    for cam in (CAMERA, scara):
        g = omni_geometry(cam, HEIGHT)
        v, u = np.divmod(g.pixel_index, cam.width)
        expected = azimuth_of_pixel(
            torch.from_numpy(np.stack([u, v], axis=1).astype(np.float64)), cam.cx, cam.cy
        ).numpy()
        ray_az = np.arctan2(g.rays_robot[:, 1], g.rays_robot[:, 0])
        far = g.radius.ravel()[g.pixel_index] > 3  # azimuth is ill-defined at the centre
        np.testing.assert_allclose(np.angle(np.exp(1j * (ray_az - expected)))[far], 0.0, atol=1e-4)
        # rays look further up the farther the pixel is from the centre
        r = g.radius.ravel()[g.pixel_index]
        inner, outer = r < np.percentile(r, 10), r > np.percentile(r, 90)
        assert g.rays_robot[inner, 2].mean() < g.rays_robot[outer, 2].mean() < 0.5
        assert (g.rays_robot[inner, 2] < -0.5).all()  # near the blind spot: the floor


def test_world_rays_turn_and_place_the_robot_frame_rays():
    rays_robot = np.array([[1, 0, 0], [0, 1, 0], [0, 0, -1]], np.float32)
    rays = world_rays(np.array([2.0, 3.0, math.pi / 2]), rays_robot, np.array([0.5, 0.0, 1.1]))
    assert rays.shape == (3, 6) and rays.dtype == np.float32 and rays.flags.c_contiguous
    np.testing.assert_allclose(rays[:, :3], np.tile([2.0, 3.5, 1.1], (3, 1)), atol=1e-6)
    # yaw 90 deg: robot forward is world +y, robot left is world -x
    np.testing.assert_allclose(rays[:, 3:], [[0, 1, 0], [-1, 0, 0], [0, 0, -1]], atol=1e-6)
    origins, directions = rays_to_world(
        np.array([2.0, 3.0, math.pi / 2]), rays_robot, [0.5, 0, 1.1]
    )
    np.testing.assert_array_equal(origins, rays[:, :3])
    np.testing.assert_array_equal(directions, rays[:, 3:])


def test_random_bytes_are_uniform_and_reproducible():
    a = random_bytes(np.random.default_rng(3), 100_001)
    assert a.shape == (100_001,) and a.dtype == np.uint8
    np.testing.assert_array_equal(a, random_bytes(np.random.default_rng(3), 100_001))
    counts = np.bincount(a, minlength=256)
    assert counts.min() > 0.7 * len(a) / 256 and counts.max() < 1.3 * len(a) / 256
    assert abs(a.mean() - 127.5) < 1.0


def test_ground_truth_layout_per_triangle_equals_per_ray(room, geometry):
    pose = np.array([3.0, 2.5, 0.7])
    hits, _, _ = cast_omni(room, pose, geometry)
    per_ray = omni_ground_truth(hits, float(pose[2]), geometry)
    per_triangle = omni_ground_truth(hits, float(pose[2]), geometry, scene=room)
    for name in per_ray:
        np.testing.assert_array_equal(per_triangle[name], per_ray[name], err_msg=name)
    assert (per_ray["layout"] != IGNORE).sum() == geometry.valid.sum()  # every ray hit the room


def test_effects_accept_radiance_in_any_memory_layout(geometry):
    n = len(geometry.pixel_index)
    planar = np.random.default_rng(0).random((3, n), dtype=np.float32) * 0.5
    rows = np.ascontiguousarray(planar.T)
    eff = CameraEffects()
    a = apply_camera_effects(planar.T, geometry, eff, np.random.default_rng(4))
    b = apply_camera_effects(rows, geometry, eff, np.random.default_rng(4))
    c = apply_camera_effects(rows.astype(np.float64), geometry, eff, np.random.default_rng(4))
    np.testing.assert_array_equal(a, b)
    np.testing.assert_array_equal(a, c)


@pytest.mark.parametrize(
    ("tiny", "seed", "style", "num_poses"),
    [(False, 0, "office", 12), (True, 1, "lab", 10), (True, 4, "hospital", 10)],
)
def test_floor_shortcut_leaves_every_frame_unchanged(tiny, seed, style, num_poses):
    """Frames along tours of a default and of tiny buildings, rendered with and without the
    scene's floor shortcut: the same ground truth, depth and (noise-free) RGB."""
    from omnideep.sim.building import BuildingConfig, generate_building
    from omnideep.sim.scene import Scene
    from omnideep.sim.simulator import (
        RigConfig,
        Simulator,
        TrajectoryConfig,
        frame_rng,
        sequence_trajectory,
    )

    building = generate_building(BuildingConfig.tiny() if tiny else BuildingConfig(), seed=seed, style=style)
    rig = RigConfig(camera_effects=CameraEffects.ideal())
    fast = Simulator(building, rig, nthreads=1)
    full = Simulator(building, rig, nthreads=1)
    full.scene = Scene(building.parts, nthreads=1, floor_shortcut=False)
    assert fast.scene.floor_shortcut and not full.scene.floor_shortcut
    root = np.random.SeedSequence([seed, 7])
    poses = sequence_trajectory(building, TrajectoryConfig(num_frames=num_poses), seed=root).poses
    for k, pose in enumerate(poses):
        a = fast.render(pose, rng=frame_rng(root, k))
        b = full.render(pose, rng=frame_rng(root, k))
        for name in ("omni_semantic", "omni_layout", "omni_instance", "omni_valid", "omni_rgb"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{name} at pose {k}")
        np.testing.assert_allclose(a.omni_range, b.omni_range, rtol=0, atol=1e-4, err_msg=f"pose {k}")
        np.testing.assert_allclose(a.rangecam_depth, b.rangecam_depth, rtol=0, atol=1e-4, err_msg=f"pose {k}")
        np.testing.assert_allclose(a.laser, b.laser, rtol=0, atol=1e-4, err_msg=f"pose {k}")
