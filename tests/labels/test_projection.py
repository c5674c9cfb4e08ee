"""Depth back-projection, projection of robot-frame points into the omni image (conventions:
ahead is image up, left is image left) and dense splatting with a z-buffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from omnideep.classes import IGNORE
from omnideep.geometry.frames import robot_to_omni_camera
from omnideep.labels.pointcloud import depth_to_points
from omnideep.labels.projection import omni_range, project_to_omni, splat
from omnideep.sim.rangecam import RangeCameraConfig
from omnideep.sim.simulator import RigConfig

RIG = RigConfig()


def test_depth_of_the_floor_back_projects_onto_the_floor():
    rc = RangeCameraConfig.pmd()
    K, T = rc.camera_matrix, rc.robot_from_camera
    v, u = np.mgrid[0 : rc.height, 0 : rc.width].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    rays_robot = rays @ T[:3, :3].T  # z-depth-1 rays in the robot frame
    depth = -T[2, 3] / rays_robot[..., 2]  # where each ray meets z = 0
    depth[depth < 0] = 0.0  # rays above the horizon: no return
    depth[5, 7] = 0.0  # a dropout
    points, index = depth_to_points(depth, K, T)
    assert len(points) == np.count_nonzero(depth > 0) and 5 * rc.width + 7 not in index
    np.testing.assert_allclose(points[:, 2], 0.0, atol=1e-4)
    # the principal point's ray, 2 m deep: straight ahead along the tilted optical axis
    d = np.zeros((rc.height, rc.width), np.float32)
    d[int(K[1, 2]), int(K[0, 2])] = 2.0  # (h-1)/2 is a pixel centre for odd sizes only
    p, _ = depth_to_points(d, K, T)
    expected = (
        T[:3, :3] @ np.linalg.inv(K) @ np.array([int(K[0, 2]), int(K[1, 2]), 1.0]) * 2 + T[:3, 3]
    )
    np.testing.assert_allclose(p[0], expected, atol=1e-5)


def test_depth_to_points_shape_errors():
    with pytest.raises(ValueError, match=r"\(3, 3\)"):
        depth_to_points(np.ones((4, 4)), np.eye(2), np.eye(4))
    with pytest.raises(ValueError, match=r"\(h, w\)"):
        depth_to_points(np.ones(4), np.eye(3), np.eye(4))


def test_projection_matches_the_camera_and_the_conventions():
    camera, h = RIG.camera, RIG.camera_height
    points = np.array([[2.0, 0.0, 0.0], [0.0, 2.0, 0.0], [-2.0, 0.0, 0.5], [1.5, -1.0, 0.3]])
    pixels, valid = project_to_omni(points, camera, h)
    ref, ref_valid = camera.project(robot_to_omni_camera(torch.from_numpy(points), h))
    np.testing.assert_allclose(pixels, ref.numpy(), atol=1e-9)
    np.testing.assert_array_equal(valid, ref_valid.numpy())
    assert valid.all()
    cx, cy = camera.cx, camera.cy
    ahead, left, behind = pixels[0], pixels[1], pixels[2]
    assert ahead[1] < cy - 10 and abs(ahead[0] - cx) < 1e-6  # ahead -> image up
    assert left[0] < cx - 10 and abs(left[1] - cy) < 1e-6  # left -> image left
    assert behind[1] > cy + 10
    # a point right under the camera lies in the blind spot: not valid
    _, v = project_to_omni(np.array([[0.0, 0.0, 0.0]]), camera, h)
    assert not v[0]
    np.testing.assert_allclose(omni_range(points[:1], h), [np.hypot(2.0, h)])


def test_splat_covers_the_radius_and_leaves_the_rest_unknown():
    labels, conf = splat(
        np.array([[5.0, 5.0]]), np.array([1]), np.array([0.7]), (12, 12), radius_px=1.5
    )
    vv, uu = np.mgrid[0:12, 0:12]
    inside = (uu - 5) ** 2 + (vv - 5) ** 2 <= 1.5**2
    assert np.all(labels[inside] == 1) and np.all(labels[~inside] == IGNORE)
    np.testing.assert_allclose(conf[inside], 0.7)
    assert np.all(conf[~inside] == 0)


def test_splat_zbuffer_nearer_points_win():
    # a far floor point exactly on pixel (4, 4) and a near obstacle point half a pixel off:
    # by image distance the floor would win, the z-buffer gives the pixel to the obstacle
    pixels = np.array([[4.0, 4.0], [4.4, 4.0]])
    values = np.array([[0, 2], [2, 0]])
    labels, _ = splat(
        pixels, values, np.ones(2), (9, 9), radius_px=1.0, ranges=np.array([5.0, 1.0])
    )
    assert tuple(labels[4, 4]) == (2, 0)
    without, _ = splat(pixels, values, np.ones(2), (9, 9), radius_px=1.0)
    assert tuple(without[4, 4]) == (0, 2)
    # the same surface (ranges within the tolerance): the nearest in the image wins
    same, _ = splat(pixels, values, np.ones(2), (9, 9), radius_px=1.0, ranges=np.array([2.0, 2.02]))
    assert tuple(same[4, 4]) == (0, 2)


def test_splat_shape_errors():
    with pytest.raises(ValueError, match="confidence"):
        splat(np.zeros((3, 2)), np.zeros(3, np.uint8), np.zeros(2), (4, 4))
    with pytest.raises(ValueError, match="pixels"):
        splat(np.zeros((3, 3)), np.zeros(3, np.uint8), np.zeros(3), (4, 4))
