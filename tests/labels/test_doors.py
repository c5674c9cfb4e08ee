"""Per-azimuth door targets."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from omnideep.classes import DOOR_STATE, IGNORE
from omnideep.data.labelled import LabelledDataset
from omnideep.labels.doors import DOOR_CLOSED, DOOR_OPEN, column_azimuths, door_azimuth_targets


def _frame_with(template, doors, pose=(0.0, 0.0, 0.0)):
    return dataclasses.replace(template, doors=np.asarray(doors, np.float32), pose=np.asarray(pose, np.float64))


@pytest.fixture(scope="module")
def template(tiny_labelled_dataset):
    return next(iter(LabelledDataset(tiny_labelled_dataset)))[0]


def test_door_ahead_covers_the_columns_between_its_posts(template):
    # A 1 m door 2 m ahead, facing the robot (normal along -x): posts at +-14.04 degrees.
    door = [7, 2.0, 0.0, math.pi, 1.0, 0.0, DOOR_STATE.index("closed")]
    presence, state = door_azimuth_targets(_frame_with(template, [door]), 360)
    az = np.degrees(column_azimuths(360))
    half = math.degrees(math.atan2(0.5, 2.0))
    assert np.array_equal(presence > 0, np.abs(az) <= half)
    assert np.all(state[presence > 0] == DOOR_CLOSED) and np.all(state[presence == 0] == IGNORE)


def test_robot_yaw_moves_the_door_in_azimuth_and_state_open(template):
    door = [7, 0.0, 3.0, -math.pi / 2, 0.9, 1.2, DOOR_STATE.index("ajar")]
    # Facing +y, the door is straight ahead; facing +x it is on the left (azimuth +90 degrees).
    ahead, state = door_azimuth_targets(_frame_with(template, [door], (0, 0, math.pi / 2)), 72)
    left, _ = door_azimuth_targets(_frame_with(template, [door], (0, 0, 0.0)), 72)
    az = np.degrees(column_azimuths(72))
    assert np.all(np.abs(az[ahead > 0]) < 10) and np.all(np.abs(az[left > 0] - 90) < 10)
    assert np.all(state[ahead > 0] == DOOR_OPEN)


def test_door_behind_wraps_across_the_panorama_seam(template):
    door = [7, -2.0, 0.0, 0.0, 1.0, 0.0, 0]
    presence, _ = door_azimuth_targets(_frame_with(template, [door]), 360)
    assert presence[0] == 1 and presence[-1] == 1 and presence[180] == 0


def test_far_doors_and_no_doors(template):
    far = [7, 9.0, 0.0, math.pi, 1.0, 0.0, 0]
    assert door_azimuth_targets(_frame_with(template, [far]), 64)[0].sum() == 0
    assert door_azimuth_targets(_frame_with(template, np.zeros((0, 7))), 64)[0].sum() == 0


def test_visibility_check_drops_doors_the_camera_cannot_see(tiny_labelled_dataset):
    from omnideep.data.labelled import LabelledDataset
    from omnideep.sim.simulator import RigConfig

    data = LabelledDataset(tiny_labelled_dataset)
    rig = RigConfig.from_dict(data.manifest["config"]["rig"])
    seen = unseen = 0
    for frame, _ in data:
        every, _ = door_azimuth_targets(frame, 128)
        visible, _ = door_azimuth_targets(frame, 128, camera=rig.camera, camera_height=rig.camera_height)
        assert np.all(visible <= every)
        seen += int(visible.sum())
        unseen += int(every.sum() - visible.sum())
    assert seen > 0  # tiny tours pass doors in view
    with pytest.raises(ValueError, match="both camera and camera_height"):
        door_azimuth_targets(frame, 8, camera=rig.camera)
