"""World faults on a tiny building: a person stepping in front of the robot, a door closing."""

from __future__ import annotations

import math

import numpy as np
import pytest
from runtime_helpers import tiny_run_config

from omnideep.classes import DOOR_STATE
from omnideep.runtime.faults import FaultConfig, WorldFaults, footprint_distance
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.simulator import RigConfig, Simulator


@pytest.fixture(scope="module")
def tiny():
    building = generate_building(BuildingConfig.tiny(), seed=3, style="office")
    return building


def _open_door_pose(building, back: float = 1.5):
    """A free pose ``back`` metres in front of an open door, facing it, and the door's row."""
    for k, (_, x, y, yaw, _, _, state) in enumerate(np.asarray(building.doors, np.float64)):
        if int(state) == DOOR_STATE.index("closed"):
            continue
        for sign in (1.0, -1.0):
            px, py = x - sign * back * math.cos(yaw), y - sign * back * math.sin(yaw)
            if building.is_free(np.array([[px, py]]), 0.3)[0]:
                return np.array([px, py, math.atan2(y - py, x - px)]), k
    raise AssertionError("the tiny building has no open door with free floor in front")


def test_unknown_fault_is_rejected_by_name():
    with pytest.raises(ValueError, match="earthquake"):
        FaultConfig.from_dict({"earthquake": 1})
    with pytest.raises(ValueError, match="person_frames"):
        FaultConfig(person_frames=0)


def test_footprint_distance_is_zero_inside_and_euclidean_outside():
    from omnideep.sim.furniture import Footprint

    fp = Footprint(1.0, 2.0, 0.5, 0.2, math.pi / 2)  # 1.0 m along y, 0.4 m along x
    assert footprint_distance(np.array([1.0, 2.4]), fp) == 0.0
    assert footprint_distance(np.array([1.5, 2.0]), fp) == pytest.approx(0.3)
    assert footprint_distance(np.array([1.0, 3.0]), fp) == pytest.approx(0.5)


def test_closing_a_door_changes_the_scene_the_doors_and_the_collision_check(tiny):
    sim = Simulator(tiny, RigConfig(), nthreads=1)
    pose, k = _open_door_pose(tiny)
    faults = WorldFaults(FaultConfig(close_door_at_frame=3), tiny, sim)
    before = sim.render(pose, rng=np.random.default_rng(0))
    assert faults.step(2, pose) == []
    events = faults.step(3, pose)
    assert (
        events
        and events[0]["fault"] == "door_closed"
        and events[0]["door"] == int(tiny.doors[k, 0])
    )
    assert int(sim.doors[k, 6]) == DOOR_STATE.index("closed")
    door_xy = tiny.doors[k, 1:3].astype(np.float64)
    assert not faults.is_free(door_xy, 0.26) and faults.is_free(pose[:2], 0.26)
    after = sim.render(pose, rng=np.random.default_rng(0))
    # The laser beam straight at the door now stops at the leaf, ~1.5 m ahead.
    mid = len(after.laser) // 2
    assert after.laser[mid] < before.laser[mid] - 0.2
    assert after.laser[mid] == pytest.approx(1.5 - RigConfig().laser.mount_x, abs=0.1)


def test_a_person_steps_in_front_and_leaves(tiny):
    sim = Simulator(tiny, RigConfig(), nthreads=1)
    pose, _ = _open_door_pose(tiny)
    base = sim.scene
    faults = WorldFaults(
        FaultConfig(person_at_frame=4, person_distance=1.0, person_frames=5), tiny, sim
    )
    events = faults.step(4, pose)
    assert [e["fault"] for e in events] == ["person_in_front"]
    ahead = pose[:2] + 1.0 * np.array([math.cos(pose[2]), math.sin(pose[2])])
    assert not faults.is_free(ahead, 0.26) and sim.scene is not base
    frame = sim.render(pose, rng=np.random.default_rng(0))
    mid = len(frame.laser) // 2
    assert frame.laser[mid - 8 : mid + 9].min() < 1.0  # the scan sees the person's legs
    assert faults.step(8, pose) == []
    assert [e["fault"] for e in faults.step(9, pose)] == ["person_gone"]
    assert faults.is_free(ahead, 0.26) and sim.scene is base


def test_the_loop_stops_short_of_a_person_in_front_and_reports_it(tmp_path):
    from omnideep.runtime.job import run_job

    config = tiny_run_config(
        max_steps=30, localisation_steps=0,
        faults={"person_at_frame": 6, "person_distance": 1.0, "person_frames": 12},
    )
    metrics = run_job(config, tmp_path)
    person = [e for e in metrics["events"] if e.get("fault") == "person_in_front"]
    assert len(person) == 1 and person[0]["step"] == 6
    assert metrics["collisions"] == 0 and metrics["contact_frames"] == 0
    assert metrics["steps"] > 6  # the loop kept running after the person appeared
    assert [e["fault"] for e in metrics["faults"]][:1] == ["person_in_front"]


def test_a_door_closed_mid_mission_fails_the_traversal_without_contact(tiny):
    from omnideep.mapping.occupancy import OccupancyGrid
    from omnideep.mapping.semantic_map import SemanticMap
    from omnideep.navigation.ground_truth import GroundTruthPerception
    from omnideep.navigation.missions import navigator
    from omnideep.runtime.loop import World, map_spec, run_mission

    rig = RigConfig()
    world = World(tiny, Simulator(tiny, rig, nthreads=1), np.random.default_rng(0))
    pose, k = _open_door_pose(tiny)
    spec = map_spec(tiny, 0.05)
    out = run_mission(
        world,
        GroundTruthPerception(tiny, rig.camera, rig.camera_height),
        navigator("traverse the doorway"),
        start=pose,
        occupancy=OccupancyGrid(spec),
        laser_map=OccupancyGrid(spec),
        semantic=SemanticMap(spec),
        rig=rig,
        rate_hz=5.0,
        max_steps=40,
        faults={"close_door_at_frame": 2},
    )
    closed = [e for e in out.events if e.get("fault") == "door_closed"]
    assert closed and closed[0]["step"] == 2 and closed[0]["door"] == int(tiny.doors[k, 0])
    assert out.collisions == 0
    (result,) = out.behaviors
    assert not result["success"] and "closed" in result["message"]
    # The robot stopped in front of the door: never beyond the door line.
    door = tiny.doors[k, 1:3].astype(np.float64)
    assert min(np.hypot(*(p[:2] - door)) for p in out.trajectory) > 0.26
