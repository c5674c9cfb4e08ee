"""Maps of a simulated tiny building against its floor plan (Building.free_map, place_map):
the laser inverse model with the simulated LMS-200, and the vision inverse model through
the bird's-eye warp of ground-truth floor masks (which also pins the bird's-eye axes)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from omnideep.classes import PLACE, SEMANTIC
from omnideep.geometry.birdseye import BirdsEyeWarp
from omnideep.mapping.inverse_sensor import inverse_sensor_birdseye, inverse_sensor_laser
from omnideep.mapping.occupancy import GridSpec, OccupancyGrid, ground_truth_free, map_iou
from omnideep.mapping.semantic_map import SemanticMap, semantic_accuracy
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.laser import laser_azimuths
from omnideep.sim.simulator import Simulator

RES = 0.05


@pytest.fixture(scope="module")
def tiny():
    building = generate_building(BuildingConfig.tiny(), seed=0, style="office")
    sim = Simulator(building, nthreads=1)
    spec = GridSpec.of_building(building, margin=0.5)
    poses = np.array([[w[0], w[1], yaw] for w in building.waypoints for yaw in (0.0, 2.0, -2.2)])
    rng = np.random.default_rng(0)
    frames = [sim.render(p, rng=rng) for p in poses]
    return building, sim, spec, poses, frames


def test_laser_map_and_semantic_map_of_a_tiny_building(tiny):
    building, sim, spec, poses, frames = tiny
    laser = sim.rig.laser
    az = laser_azimuths(laser)
    grid = OccupancyGrid(spec)
    for pose, frame in zip(poses, frames, strict=True):
        local = inverse_sensor_laser(
            frame.laser,
            az,
            size=(200, 200),
            resolution=RES,
            max_range=laser.max_range,
            mount_x=laser.mount_x,
        )
        grid.update(local, pose, RES)
    iou = map_iou(grid.probabilities(), grid.observed, ground_truth_free(spec, building))
    assert iou.free > 0.9 and iou.occupied > 0.7 and iou.known_fraction > 0.9
    # Semantic map from the true place at each waypoint, then region growing.
    free = grid.free_mask()
    smap = SemanticMap(spec)
    for pose, frame in zip(poses, frames, strict=True):
        smap.update(pose, np.eye(len(PLACE))[frame.place], free)
    near = semantic_accuracy(smap.labels(), spec, building)
    grown = semantic_accuracy(smap.expanded(free), spec, building)
    assert near.accuracy > 0.85 and grown.coverage > 0.95 > near.coverage
    assert grown.accuracy > 0.8


def test_vision_map_from_birdseye_floor_masks(tiny):
    building, sim, spec, poses, frames = tiny
    bev = BirdsEyeWarp(
        sim.rig.camera, camera_height=sim.rig.camera_height, size=(120, 120), resolution=RES
    )
    valid = bev.valid.numpy().astype(bool)
    floor_id = SEMANTIC.index("floor")
    truth = ground_truth_free(spec, building)

    def build(turn: float) -> float:
        grid = OccupancyGrid(spec)
        for pose, frame in zip(poses, frames, strict=True):
            # Ground-truth perception: the floor mask, and the pixels that have a label.
            seen = frame.omni_valid & (frame.omni_semantic != 255)
            masks = np.stack([frame.omni_semantic == floor_id, seen]).astype(np.float32)
            with torch.no_grad():
                free_prob, sight = bev(torch.from_numpy(masks)[None])[0].numpy()
            local = inverse_sensor_birdseye(free_prob, RES, valid=valid & (sight > 0.99))
            grid.update(local, pose + [0.0, 0.0, turn], RES)
        return map_iou(grid.probabilities(), grid.observed, truth)

    right = build(0.0)
    assert right.free > 0.9 and right.occupied > 0.75
    # A local grid turned by half a circle (a wrong axis) does not fit the floor plan.
    assert build(np.pi).free < right.free - 0.1
