"""The main job end to end on a tiny building (ground-truth perception: the loop, not the models)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import yaml
from runtime_helpers import tiny_run_config

from omnideep.runtime.config import RunConfig, load_run_config
from omnideep.sim.building import BuildingConfig


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    from omnideep.runtime.job import run_job

    out = tmp_path_factory.mktemp("run")
    return out, run_job(tiny_run_config(), out)


def test_metrics_have_every_field_the_issue_names(tiny_run):
    out, metrics = tiny_run
    on_disk = json.loads((out / "metrics.json").read_text())
    for key in ("mission_success", "collisions", "map_iou", "laser_map_iou", "semantic_map_accuracy",
                "loc_converged_after_m", "loc_rmse_m", "loop_hz"):
        assert key in on_disk
    assert 0.0 <= metrics["mission_success"] <= 1.0
    assert metrics["steps"] >= 1 and metrics["distance_m"] > 0.3  # it drove
    assert 0.0 < metrics["map_iou"] <= 1.0
    assert metrics["loop_hz"] > 0


def test_localisation_drives_the_missions_path_on_mapped_floor(tiny_run):
    from omnideep.mapping.mcap_log import read_mcap

    out, metrics = tiny_run
    assert metrics["localisation_drive"] == "path"
    topics = read_mcap(out / "run.mcap")

    def xy(topic):
        return np.array([[m["pose"]["position"]["x"], m["pose"]["position"]["y"]] for _, _, m in topics[topic]])

    truth = xy("/localisation/truth")
    mission = xy("/pose")
    assert len(truth) == 12
    # every pose of the drive lies within a pursuit's reach of the mission's path
    gap = np.hypot(*(truth[:, None, :] - mission[None, :, :]).transpose(2, 0, 1)).min(axis=1)
    assert gap.max() < 0.5


def test_nav2_map_and_mcap_load(tiny_run):
    import cv2

    from omnideep.mapping.mcap_log import read_mcap

    out, _ = tiny_run
    meta = yaml.safe_load((out / "map.yaml").read_text())
    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate"):
        assert key in meta
    image = cv2.imread(str(out / meta["image"]), cv2.IMREAD_UNCHANGED)
    assert image is not None and image.ndim == 2
    topics = read_mcap(out / "run.mcap")
    for topic in ("/camera/omni", "/pose", "/odom", "/cmd", "/map"):
        assert topic in topics and len(topics[topic]) >= 1


def test_dropped_frames_stop_the_robot(tmp_path):
    from omnideep.runtime.job import run_job

    metrics = run_job(tiny_run_config(max_steps=12, localisation_steps=0, faults={"drop_frames": [4, 5]}), tmp_path)
    assert [e["step"] for e in metrics["events"] if e.get("fault") == "dropped_frame"] == [4, 5]
    stops = [e for e in metrics["events"] if e.get("status") == "stopped"]
    assert stops and all(e["step"] in (4, 5) for e in stops)


def test_run_config_rejects_unknown_fields_and_faults(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("seed: 1\nparticle: 10\n")
    with pytest.raises(ValueError, match="particle"):
        load_run_config(bad)
    with pytest.raises(ValueError, match="unknown fault"):
        RunConfig(faults={"earthquake": 3})


def test_run_config_sets_navigation_parameters_and_names_a_bad_one(tmp_path):
    nav = tmp_path / "nav.yaml"
    nav.write_text("navigation:\n  arbiter:\n    footprint_margin: null\n  wall_distance: 1.0\n")
    config = load_run_config(nav)
    assert config.navigation.arbiter.footprint_margin is None
    assert config.navigation.wall_distance == 1.0
    assert config.navigation.arbiter.place_window == 5  # the rest keep their defaults
    nav.write_text("navigation:\n  arbiter:\n    footprint: 0.1\n")
    with pytest.raises(ValueError, match=r"navigation\.arbiter.*footprint"):
        load_run_config(nav)


def test_run_config_sets_localisation_parameters_with_one_particle_count(tmp_path):
    path = tmp_path / "mcl.yaml"
    path.write_text("particles: 800\nmcl:\n  switch_ratio: 1.0\n")
    config = load_run_config(path)
    assert config.mcl.switch_ratio == 1.0 and config.particles == 800
    path.write_text("particles: 800\nmcl:\n  num_particles: 500\n")
    with pytest.raises(ValueError, match=r"mcl\.num_particles \(500\) differs from particles \(800\)"):
        load_run_config(path)


def test_run_config_sets_the_maps_floor_threshold_and_free_evidence(tmp_path):
    path = tmp_path / "map.yaml"
    path.write_text("map_free_threshold: 0.6\nmap_p_min: 0.3\nmap_max_range: 1.2\nmap_range_gate: null\n")
    config = load_run_config(path)
    inverse, occupancy = config.map_inverse_sensor(), config.map_occupancy()
    assert (inverse.free_threshold, inverse.max_range) == (0.6, 1.2)
    assert (occupancy.p_min, occupancy.range_gate) == (0.3, None)
    # The behaviors' own threshold is another field, untouched.
    assert config.free_threshold == RunConfig().free_threshold
    # A weak floor answer (0.65) is floor for the map at 0.6, an obstacle at the default 0.7.
    from omnideep.mapping.inverse_sensor import inverse_sensor_birdseye

    free = np.full((21, 21), 0.65, np.float32)
    assert inverse_sensor_birdseye(free, 0.05, config=inverse)[10, 12] < 0.5
    assert inverse_sensor_birdseye(free, 0.05, config=RunConfig().map_inverse_sensor())[10, 12] >= 0.5
    path.write_text("map_p_min: 0.6\n")
    with pytest.raises(ValueError, match="map_p_min"):
        load_run_config(path)


def test_repository_default_config_loads(repo_root):
    config = load_run_config(repo_root / "configs" / "run" / "default.yaml")
    from omnideep.navigation.language import parse_mission

    assert len(parse_mission(config.mission)) >= 3
    assert config.particles == 1500


def test_start_pose_is_free_and_faces_along_the_corridor():
    from omnideep.runtime.loop import start_pose
    from omnideep.sim.building import generate_building

    b = generate_building(BuildingConfig.tiny(), seed=3, style="office")
    pose = start_pose(b, np.random.default_rng(0))
    assert b.is_free(pose[None, :2], 0.26)[0]
    assert b.place_at(pose[None, :2])[0] == 1  # corridor


@pytest.mark.parametrize("seed", [3, 11, 17])
def test_start_pose_faces_down_a_branching_corridor(seed):
    """Default-size buildings whose corridors branch (T or L shaped): the principal axis of
    all corridor waypoints is diagonal there, and facing along it left under 2 m of corridor
    ahead of these three; facing along the corridor the robot stands in leaves 4 m or more."""
    import math

    from omnideep.runtime.loop import start_pose
    from omnideep.sim.building import generate_building

    b = generate_building(BuildingConfig(), seed=seed, style="office")
    x, y, heading = start_pose(b, np.random.default_rng(0))
    d = np.arange(0.0, 4.0, 0.05)
    places = b.place_at(np.array([x, y]) + d[:, None] * np.array([math.cos(heading), math.sin(heading)]))
    assert (places == 1).all(), f"seed {seed}: the corridor ends {d[np.argmax(places != 1)]:.2f} m ahead"


def test_odometry_spike_is_reported_and_the_robot_stops(tmp_path):
    from omnideep.runtime.job import run_job

    metrics = run_job(tiny_run_config(max_steps=10, localisation_steps=0, faults={"odometry_spike": 5}), tmp_path)
    assert any(e.get("fault") == "odometry_spike" and e["step"] == 5 for e in metrics["events"])
    stops = [e for e in metrics["events"] if e.get("status") == "stopped"]
    assert stops and "odometry" in stops[0]["message"] and stops[0]["step"] in (5, 6)


def test_summary_compares_each_figure_with_its_target():
    from omnideep.runtime.benchmark import summarise

    def run(success, loc, kid=None):
        return {"mission_success": success, "collisions": 0, "map_iou": 0.9, "laser_map_iou": 0.8,
                "semantic_map_accuracy": 0.7, "loc_converged_after_m": loc, "loc_rmse_m": 0.1,
                "loc_kidnapped": kid, "loop_hz": 12.0, "mcl_update_ms": {"median": 8.0}}

    runs = [run(1.0, 3.0), run(0.5, None, {"recovered": True}), run(1.0, 7.0, {"recovered": False})]
    runs[1]["behaviors"] = [{"success": True, "retried": ["stuck"]}, {"success": False, "retried": ["lost"]},
                            {"success": False, "retried": []}]
    s = summarise(runs)
    assert s["figures"]["behaviors_retried"] == 2 and s["figures"]["behaviors_succeeded_on_retry"] == 1
    assert s["buildings"] == 3 and s["kidnap_trials"] == 2
    assert s["figures"]["mission_success"] == pytest.approx(2.5 / 3)
    assert s["figures"]["loc_converged_within_5m_fraction"] == pytest.approx(1 / 3)
    assert s["targets"]["mission_success"]["met"] is False
    assert s["targets"]["map_iou"]["met"] is True and s["targets"]["collisions"]["met"] is True
    assert s["targets"]["kidnap_recovered_fraction"]["value"] == 0.5


def test_a_robot_held_against_an_obstacle_stops_and_counts_one_collision():
    """... and the loop hands the arbiter each frame's sonar ring (the footprint guard's)."""
    from omnideep.mapping.occupancy import OccupancyGrid
    from omnideep.mapping.semantic_map import SemanticMap
    from omnideep.navigation.command import Command
    from omnideep.navigation.ground_truth import GroundTruthPerception
    from omnideep.runtime.loop import World, map_spec, run_mission, start_pose
    from omnideep.sim.building import generate_building
    from omnideep.sim.simulator import RigConfig, Simulator

    class Forward:  # always full speed ahead: it must hit the corridor's end wall
        mission, results, finished = [], [], False
        sonar = []

        def step(self, percept, now=None):
            from omnideep.navigation.arbitration import Report

            self.sonar.append(percept.sonar)

            return Command(0.5, 0.0), Report(now or 0.0, 0, "forward", "", "running", "", None, Command(0.5, 0.0))

    b = generate_building(BuildingConfig.tiny(), seed=3, style="office")
    rig = RigConfig()
    world = World(b, Simulator(b, rig, nthreads=1), np.random.default_rng(0))
    spec = map_spec(b, 0.05)
    out = run_mission(
        world, GroundTruthPerception(b, rig.camera, rig.camera_height), Forward(), start=start_pose(b, np.random.default_rng(0)),
        occupancy=OccupancyGrid(spec), laser_map=OccupancyGrid(spec), semantic=SemanticMap(spec), rig=rig,
        rate_hz=5.0, max_steps=200, bumper_frames=4,
    )
    assert out.collisions == 1 and out.contact_frames == 4
    assert out.events[-1]["status"] == "stuck" and out.steps < 200
    ahead = np.array([s[3:5].min() for s in Forward.sonar])  # the front pair, +-10 deg
    assert ahead[-1] < 0.3 < ahead[0]  # the wall came near


def test_localisation_start_lies_where_the_map_is_known():
    from omnideep.runtime.loop import World, start_pose_random
    from omnideep.sim.building import generate_building

    b = generate_building(BuildingConfig.tiny(), seed=3, style="office")
    world = World(b, None, np.random.default_rng(0))
    wp = np.asarray(b.waypoints, np.float64)
    x_mid = float(np.median(wp[:, 0]))

    def mapped(xy):  # "the map knows" only the western half
        return xy[:, 0] < x_mid

    for _ in range(20):
        assert start_pose_random(world, mapped)[0] < x_mid
    # A map that knows nothing falls back to any waypoint.
    assert start_pose_random(world, lambda xy: np.zeros(len(xy), bool)) is not None


def test_repository_faults_config_loads(repo_root):
    config = load_run_config(repo_root / "configs" / "run" / "faults.yaml")
    assert config.faults["person_at_frame"] >= 0 and config.faults["close_door_at_frame"] >= 0


def test_bench_run_command_writes_the_summary_with_the_retry_counts(tmp_path, capsys):
    import json

    from omnideep.cli import main

    config = tmp_path / "tiny.yaml"
    config.write_text(yaml.safe_dump({
        "building": {"corridor_length": [7.0, 8.5], "room_width": [3.2, 4.0], "room_depth": [3.2, 4.0],
                     "second_side_prob": 0.0, "junction_prob": 0.0, "hall_prob": 0.0},
        "mission": "follow the corridor until the end", "max_steps": 30, "localisation_steps": 0,
        "particles": 200,
    }))
    out = tmp_path / "summary.json"
    code = main(["bench", "run", "--config", str(config), "--buildings", "1", "--first-seed", "3",
                 "--perception", "groundtruth", "--out", str(tmp_path / "runs"), "--json", str(out)])
    assert code == 0
    summary = json.loads(out.read_text())
    assert summary["buildings"] == 1 and summary["runs"][0]["building_seed"] == 3
    assert summary["figures"]["behaviors_retried"] >= 0
    assert "behaviors retried" in capsys.readouterr().out


def test_a_heading_turned_half_round_is_not_converged():
    """A robot standing still whose estimate is 0.3 m off with the heading turned by pi for
    the first 8 frames, then exact: with the heading criterion (0.5 rad) the run converges
    at frame 8 and the RMSE after it is 0; by position alone (``converged_yaw_within = pi``)
    it converges at frame 0 and the 8 frames 0.3 m off count."""
    from omnideep.mapping.mcl import PoseEstimate
    from omnideep.navigation.avoidance import ObstacleAvoidance
    from omnideep.navigation.ground_truth import GroundTruthPerception
    from omnideep.runtime.loop import World, localise, start_pose
    from omnideep.runtime.path_drive import RouteReplay
    from omnideep.sim.building import generate_building
    from omnideep.sim.robot import wrap_angle
    from omnideep.sim.simulator import RigConfig, Simulator

    b = generate_building(BuildingConfig.tiny(), seed=3, style="office")
    rig = RigConfig()
    start = start_pose(b, np.random.default_rng(0))

    class Flipped:
        def init_global(self):
            self.frame = 0

        def update(self, odo_prev, odo_curr, local, resolution):
            off = self.frame < 8
            self.frame += 1
            pose = start + ([0.3, 0.0, np.pi] if off else [0.0, 0.0, 0.0])
            return PoseEstimate(np.array([pose[0], pose[1], wrap_angle(pose[2])]), 1.0, 0.0, True)

    def rmse(yaw_within: float) -> float | None:
        world = World(b, Simulator(b, rig, nthreads=1), np.random.default_rng(0))
        out = localise(
            world, GroundTruthPerception(b, rig.camera, rig.camera_height), Flipped(),
            ObstacleAvoidance(), start=start, rig=rig, rate_hz=5.0, steps=20, speed=0.0,
            converged_within=0.5, converged_frames=5, converged_yaw_within=yaw_within,
            drive=RouteReplay(start[None, :], 20),
        )
        assert out.converged_after_m == 0.0  # the robot stands still
        return out.rmse_m

    assert rmse(0.5) == pytest.approx(0.0, abs=1e-9)
    assert rmse(np.pi) == pytest.approx(0.3 * np.sqrt(8 / 20), abs=1e-6)
