"""The simulator: the rig config, a full Frame per pose, sequences, determinism, and the real world."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from omnideep.classes import IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.frame import FRAME_ARRAYS
from omnideep.geometry.catadioptric import UnifiedCamera
from omnideep.sim.odometry import OdometryConfig
from omnideep.sim.robot import pose_between, wrap_angle
from omnideep.sim.simulator import (
    RigConfig,
    Simulator,
    TrajectoryConfig,
    frame_rng,
    sequence_odometry,
    sequence_trajectory,
    simulate_sequence,
)

SMALL = {"omni_camera": dict(UnifiedCamera(xi=0.85, fx=30.0, fy=30.0, cx=47.5, cy=47.5, width=96, height=96, r_min=8.0, r_max=46.0).to_dict()),
         "rangecam": {"preset": "pmd", "width": 40, "height": 40}}


@pytest.fixture(scope="module")
def rig() -> RigConfig:
    return RigConfig.from_dict(SMALL)


def test_default_rig():
    rig = RigConfig()
    cam = rig.camera
    assert isinstance(cam, UnifiedCamera) and (cam.width, cam.height) == (256, 256)
    assert 0.8 <= cam.xi <= 0.9 and 1.0 <= rig.camera_height <= 1.2
    fov = math.degrees(cam.angle_from_axis(cam.r_max) - cam.angle_from_axis(cam.r_min))
    assert fov == pytest.approx(75.0, abs=0.1)
    assert (rig.rangecam.width, rig.rangecam.height, rig.rangecam.hfov_deg) == (204, 204, 40.0)
    assert rig.rangecam.tilt_deg > 0  # towards the floor
    assert rig.laser.num_beams == 181 and rig.laser.max_range == 8.0


def test_rig_dict_round_trip_and_errors():
    rig = RigConfig.from_dict({"camera_height": 1.05, "rangecam": {"preset": "kinect"}, "laser": {"noise_std": 0.02}})
    assert rig.rangecam.width == 320 and rig.laser.noise_std == 0.02
    assert RigConfig.from_dict(rig.to_dict()) == rig
    with pytest.raises(ValueError, match=r"rig\.laser: unknown field\(s\) \['beams'\]"):
        RigConfig.from_dict({"laser": {"beams": 3}})
    with pytest.raises(ValueError, match="lidar"):
        RigConfig.from_dict({"lidar": {}})
    with pytest.raises(ValueError, match="rig.omni_camera"):
        RigConfig.from_dict({"omni_camera": {"model": "fisheye"}})


def test_render_fills_every_frame_field(grid_world, shader, rig):
    sim = Simulator(grid_world, rig, shader=shader, nthreads=1)
    pose = np.array([3.0, 1.0, 0.3])
    timings: dict[str, float] = {}
    f = sim.render(pose, odometry=np.array([0.1, 0.2, 0.3]), time=1.2, index=6, sequence=2, rng=np.random.default_rng(0), timings=timings)
    arrays = f.arrays()
    assert set(FRAME_ARRAYS) <= set(arrays)
    assert f.omni_rgb.shape == (96, 96, 3) and f.omni_rgb.dtype == np.uint8
    for name, dtype in (("omni_range", np.float32), ("omni_semantic", np.uint8), ("omni_layout", np.uint8), ("omni_instance", np.int32), ("omni_valid", np.bool_)):
        assert arrays[name].shape == (96, 96) and arrays[name].dtype == dtype, name
    assert f.rangecam_depth.shape == (40, 40) and f.rangecam_depth.dtype == np.float32
    assert f.laser.shape == (181,) and f.sonar.shape == (16,)
    np.testing.assert_array_equal(f.pose, pose)
    np.testing.assert_array_equal(f.odometry, [0.1, 0.2, 0.3])
    np.testing.assert_array_equal(f.doors, grid_world.doors)
    assert f.place == PLACE.index("corridor") and (f.time, f.index, f.sequence) == (1.2, 6, 2)
    sem = f.omni_semantic[f.omni_valid]
    assert {SEMANTIC.index("floor"), SEMANTIC.index("vertical")} <= set(np.unique(sem).tolist())
    assert set(np.unique(f.omni_layout).tolist()) <= {0, 1, 2, IGNORE} and LAYOUT.index("plane-z") in f.omni_layout
    assert (f.rangecam_depth > 0).mean() > 0.5 and 0 < f.laser.min() < f.laser.max() <= 8.0
    assert {"omni_cast", "omni_shade", "omni_effects", "rangecam", "laser_sonar"} <= set(timings)


def test_sequences_are_deterministic_and_frames_regenerate_alone(grid_world, shader, rig):
    cfg = TrajectoryConfig(num_frames=6)
    sim = Simulator(grid_world, rig, shader=shader, nthreads=1)
    a = list(simulate_sequence(grid_world, rig, cfg, seed=11, sequence=1, simulator=sim))
    b = list(simulate_sequence(grid_world, rig, cfg, seed=11, sequence=1, simulator=sim))
    assert len(a) == 6
    for fa, fb in zip(a, b, strict=True):
        for name, arr in fa.arrays().items():
            np.testing.assert_array_equal(arr, fb.arrays()[name], err_msg=name)
    # frame 4 alone: the trajectory and the odometry chain replay without rendering
    traj = sequence_trajectory(grid_world, cfg, seed=11, sequence=1)
    odo = sequence_odometry(traj, rig.odometry, seed=11, sequence=1)
    alone = sim.render(traj.poses[4], odometry=odo[4], time=traj.times[4], index=4, sequence=1, rng=frame_rng(11, 4, sequence=1))
    for name, arr in alone.arrays().items():
        np.testing.assert_array_equal(arr, a[4].arrays()[name], err_msg=name)
    other = list(simulate_sequence(grid_world, rig, cfg, seed=12, sequence=1, simulator=sim))
    assert not np.array_equal(other[0].pose, a[0].pose)


def test_odometry_starts_at_the_origin_and_is_exact_without_noise(grid_world, shader, rig):
    exact = dataclasses.replace(rig, odometry=OdometryConfig(0.0, 0.0, 0.0, 0.0))
    frames = list(simulate_sequence(grid_world, exact, TrajectoryConfig(num_frames=5), seed=3, simulator=Simulator(grid_world, exact, shader=shader)))
    np.testing.assert_array_equal(frames[0].odometry, np.zeros(3))
    for f in frames:
        expected = pose_between(frames[0].pose, f.pose)
        np.testing.assert_allclose(f.odometry[:2], expected[:2], atol=1e-9)
        assert abs(wrap_angle(f.odometry[2] - expected[2])) < 1e-9
    noisy = list(simulate_sequence(grid_world, rig, TrajectoryConfig(num_frames=5), seed=3, simulator=Simulator(grid_world, rig, shader=shader)))
    assert not np.allclose(noisy[-1].odometry, frames[-1].odometry)


def test_seed_sequences_are_accepted(grid_world, shader, rig):
    root = np.random.SeedSequence([1, 2, 3])
    cfg = TrajectoryConfig(num_frames=2)
    sim = Simulator(grid_world, rig, shader=shader)
    a = list(simulate_sequence(grid_world, rig, cfg, seed=root, simulator=sim, frame_seed=lambda k: np.random.SeedSequence([9, k])))
    b = list(simulate_sequence(grid_world, rig, cfg, seed=np.random.SeedSequence([1, 2, 3]), simulator=sim, frame_seed=lambda k: np.random.SeedSequence([9, k])))
    np.testing.assert_array_equal(a[1].omni_rgb, b[1].omni_rgb)


# --------------------------------------------------------------------------------------
# the world helper's buildings and appearance
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def tiny_building():
    from omnideep.sim.appearance import TRAIN_STYLES
    from omnideep.sim.building import BuildingConfig, generate_building

    return generate_building(BuildingConfig.tiny(), seed=5, style=TRAIN_STYLES[0])


def test_frames_of_a_generated_building(tiny_building, rig):
    frames = list(simulate_sequence(tiny_building, rig, TrajectoryConfig(num_frames=3), seed=0))
    assert len(frames) == 3
    for f in frames:
        assert tiny_building.is_free(f.pose[None, :2], TrajectoryConfig().robot_radius)[0]
        assert f.place == int(tiny_building.place_at(f.pose[None, :2])[0]) and f.place < len(PLACE)
        np.testing.assert_array_equal(f.doors, np.asarray(tiny_building.doors, np.float32).reshape(-1, 7))
        sem = np.unique(f.omni_semantic[f.omni_valid]).tolist()
        assert SEMANTIC.index("floor") in sem and SEMANTIC.index("vertical") in sem
        rgb = f.omni_rgb[f.omni_valid].astype(float)
        assert 20 < rgb.mean() < 235 and rgb.std() > 5  # lit, textured, not saturated
        beyond_rim = np.hypot(*(np.mgrid[0:96, 0:96] - 47.5)) > 46.0 + 8  # clear of JPEG ringing
        assert f.omni_rgb[beyond_rim].mean() < 1.0  # black up to JPEG ringing
        assert (f.rangecam_depth > 0).any() and (f.laser < rig.laser.max_range).any()
    again = list(simulate_sequence(tiny_building, rig, TrajectoryConfig(num_frames=3), seed=0))
    for fa, fb in zip(frames, again, strict=True):
        for name, arr in fa.arrays().items():
            np.testing.assert_array_equal(arr, fb.arrays()[name], err_msg=name)


def test_tour_of_a_default_building_is_collision_free_and_visits_every_place():
    from omnideep.sim.building import BuildingConfig, generate_building

    building = generate_building(BuildingConfig(), seed=1, style="office")
    cfg = TrajectoryConfig(num_frames=2500, rotation_probability=0.2)
    traj = sequence_trajectory(building, cfg, seed=4)
    assert building.is_free(traj.poses[:, :2], cfg.robot_radius).all()
    assert set(np.unique(building.place_at(traj.poses[:, :2])).tolist()) == set(range(len(PLACE)))
    assert traj.rotating.any() and (~traj.rotating).mean() > 0.5
