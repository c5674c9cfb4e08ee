"""Closed loop in the simulator: ground-truth perception (the omni semantic ground truth
warped to the bird's-eye view, the building's doors and places) drives the Pioneer along a
tiny world's corridor and into a room, with faults injected on the way."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import PLACE
from omnideep.geometry.catadioptric import UnifiedCamera
from omnideep.navigation.ground_truth import GroundTruthPerception
from omnideep.navigation.missions import navigator
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.odometry import Odometry, OdometryConfig
from omnideep.sim.robot import PIONEER_RADIUS, unicycle_step
from omnideep.sim.simulator import RigConfig, Simulator

# A 128 x 128 omni camera with the default rig's field of view (fast to render).
SMALL_RIG = {
    "omni_camera": dict(
        UnifiedCamera(
            xi=0.85,
            fx=39.9,
            fy=39.9,
            cx=63.5,
            cy=63.5,
            width=128,
            height=128,
            r_min=10.7,
            r_max=61.3,
        ).to_dict()
    ),
    "rangecam": {"preset": "pmd", "width": 20, "height": 20},
}


@pytest.fixture(scope="module")
def world():
    building = generate_building(BuildingConfig.tiny(), seed=0, style="office")
    rig = RigConfig.from_dict(SMALL_RIG)
    sim = Simulator(building, rig, nthreads=1)
    gt = GroundTruthPerception(
        building, rig.camera, rig.camera_height, size=(80, 80), resolution=0.075
    )
    return building, sim, gt


def run(world, mission: str, *, drop=(), spike=(), frames=300):
    building, sim, gt = world
    corridor = building.waypoints[building.waypoints[:, 2] == PLACE.index("corridor")]
    start = corridor[np.argmin(corridor[:, 0])]
    pose = np.array([start[0], start[1], 0.0])
    odometry = Odometry(OdometryConfig(), pose)
    arbiter = navigator(mission)
    rng = np.random.default_rng(0)
    touched = False
    reports = []
    for k in range(frames):
        odom = odometry.update(pose, rng)
        if k in spike:
            odom = odom + np.array([0.8, -0.5, 0.6])
        frame = sim.render(pose, odometry=odom, time=0.2 * k, index=k, rng=np.random.default_rng(k))
        percept = gt.percept(frame)
        if k in drop:
            percept = type(percept)(time=percept.time, odometry=percept.odometry)  # no perception
        command, report = arbiter.step(percept)
        reports.append(report)
        if arbiter.finished:
            break
        for _ in range(4):  # 20 Hz integration of the 5 Hz command
            pose = unicycle_step(pose, command.v, command.w, 0.05)
            touched |= not bool(building.is_free(pose[None, :2], PIONEER_RADIUS)[0])
    return arbiter, pose, touched, reports


def test_ground_truth_percept_shapes(world):
    building, sim, gt = world
    frame = sim.render(np.array([2.0, 1.3, 0.0]), rng=np.random.default_rng(0))
    p = gt.percept(frame)
    assert p.free.shape == (80, 80) and np.isnan(p.free).any() and np.nanmax(p.free) == 1.0
    assert p.place_name == "corridor" and p.door_prob.shape == (256,) and p.door_prob.max() == 1.0


def test_corridor_and_second_room_on_the_left_without_collision(world):
    building, _, _ = world
    arbiter, pose, touched, reports = run(
        world,
        "follow the corridor and enter the second room on the left",
        drop=(15, 16),
        spike=(25,),
    )
    assert [r.status for r in arbiter.results] == ["succeeded"], arbiter.results
    assert not touched
    # It ended in the room behind the second door on the corridor.
    assert building.place_at(pose[None, :2])[0] == PLACE.index("room")
    doors = building.doors
    normal = np.stack([np.cos(doors[:, 3]), np.sin(doors[:, 3])], axis=1)
    sides = np.concatenate([doors[:, 1:3] + 0.7 * normal, doors[:, 1:3] - 0.7 * normal])
    on_corridor = (building.place_at(sides) == PLACE.index("corridor")).reshape(2, -1).any(axis=0)
    corridor_doors = doors[on_corridor]
    second = corridor_doors[np.argsort(corridor_doors[:, 1])][1]
    assert abs(pose[0] - second[1]) < 0.6 and pose[1] > second[2]
    # The injected faults stopped the robot and were reported.
    assert reports[15].status == "stopped" and "dropped frame" in reports[15].message
    assert reports[15].command.v == 0.0
    assert reports[25].status == "stopped" and "odometry spike" in reports[25].message
