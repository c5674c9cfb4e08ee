"""Metric grids on an arbitrary plane (``plane_grid``), their inverse and the floor as a special case."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from omnideep.geometry.birdseye import (
    PlaneWarp,
    birdseye_grid,
    birdseye_points,
    floor_plane,
    omni_from_birdseye_grid,
    plane_cell_of_points,
    plane_grid,
    plane_points,
    plane_points_of_pixels,
    rigid_transform,
)
from omnideep.geometry.calibration import rotation_matrix
from omnideep.geometry.camera import pixel_grid
from omnideep.geometry.frames import robot_to_omni_camera
from omnideep.geometry.sampling import remap

#: A tilted board about 0.4 m from the viewpoint, below and to the side (camera frame: z down).
ROT = rotation_matrix(torch.tensor([0.5, -0.3, 0.2], dtype=torch.float64))
TRANS = torch.tensor([0.3, -0.15, 0.25], dtype=torch.float64)


def test_cell_centres_follow_the_convention():
    pts = plane_points(size=(3, 4), resolution=0.5, origin=(-1.0, 2.0))
    assert pts.shape == (3, 4, 3)
    assert pts[0, 0].tolist() == [-1.0, 2.0, 0.0]
    assert pts[2, 3].tolist() == [0.5, 3.0, 0.0]  # columns along x, rows along y
    cells = plane_cell_of_points(pts, resolution=0.5, origin=(-1.0, 2.0))
    torch.testing.assert_close(cells, pixel_grid(3, 4, dtype=torch.float64))


def test_plane_grid_projects_the_cell_centres(hyperbolic_camera):
    """Each cell samples the omni pixel of R p + t, computed here point by point."""
    cam = hyperbolic_camera
    size, res, origin = (7, 9), 0.02, (-0.05, -0.03)
    map_uv, valid = plane_grid(
        cam, camera_from_plane=(ROT, TRANS), size=size, resolution=res, origin=origin
    )
    assert map_uv.shape == (*size, 2) and valid.shape == size and valid.any()
    for r, c in [(0, 0), (3, 4), (6, 8), (2, 7)]:
        p = torch.tensor([origin[0] + c * res, origin[1] + r * res, 0.0], dtype=torch.float64)
        uv, ok = cam.project((ROT @ p + TRANS)[None])
        torch.testing.assert_close(map_uv[r, c], uv[0], rtol=0, atol=1e-9)
        assert bool(valid[r, c]) == bool(ok[0])


def test_matrix_and_pair_forms_agree(hyperbolic_camera):
    mat = np.eye(4)
    mat[:3, :3], mat[:3, 3] = ROT.numpy(), TRANS.numpy()
    kwargs = {"size": (5, 6), "resolution": 0.03, "origin": (0.0, -0.1)}
    a, av = plane_grid(hyperbolic_camera, camera_from_plane=mat, **kwargs)
    b, bv = plane_grid(hyperbolic_camera, camera_from_plane=(ROT, TRANS.tolist()), **kwargs)
    c, cv = plane_grid(hyperbolic_camera, camera_from_plane=torch.from_numpy(mat), **kwargs)
    assert torch.equal(a, b) and torch.equal(a, c)
    assert torch.equal(av, bv) and torch.equal(av, cv)


@pytest.mark.parametrize("cam_name", ["hyperbolic_camera", "parabolic_camera", "scaramuzza_camera"])
def test_pixels_back_onto_the_plane_invert_the_grid(cam_name, request):
    """plane_points_of_pixels(plane_grid) returns the cell centres (round trip below 1 um)."""
    cam = request.getfixturevalue(cam_name)
    size, res, origin = (11, 13), 0.01, (-0.06, -0.05)
    map_uv, valid = plane_grid(
        cam, camera_from_plane=(ROT, TRANS), size=size, resolution=res, origin=origin
    )
    pts, ok = plane_points_of_pixels(cam, map_uv, camera_from_plane=(ROT, TRANS))
    expected = plane_points(size=size, resolution=res, origin=origin)
    assert valid.sum() > 50 and torch.equal(ok & valid, valid)
    err = (pts - expected)[valid].norm(dim=-1).max()
    assert float(err) < 1e-6  # metres
    assert torch.all(pts[..., 2] == 0)


def test_rays_that_miss_the_plane_are_invalid(hyperbolic_camera):
    """A plane facing the camera from one side: pixels looking away from it do not meet it."""
    cam = hyperbolic_camera
    # Plane x = 0.3 m in the camera frame: normal along camera x.
    rot = torch.tensor([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]], dtype=torch.float64)
    trans = torch.tensor([0.3, 0.0, 0.0], dtype=torch.float64)
    pixels = pixel_grid(cam.height, cam.width, dtype=torch.float64)
    pts, ok = plane_points_of_pixels(cam, pixels, camera_from_plane=(rot, trans))
    rays = cam.unproject(pixels)
    annulus = cam.valid_pixels(pixels)
    assert torch.equal(ok, annulus & (rays[..., 0] > 1e-6))
    assert ok.any() and (annulus & ~ok).any()
    # Hits lie on the plane: camera-frame x = 0.3 m.
    cam_pts = pts[ok] @ rot.T + trans
    torch.testing.assert_close(cam_pts[:, 0], torch.full_like(cam_pts[:, 0], 0.3))


def test_the_floor_is_the_identity_plane_at_camera_height(scaramuzza_camera):
    """The bird's-eye view is plane_grid on floor_plane: the same cells as the conventions give."""
    cam = scaramuzza_camera
    size, res, height = (20, 30), 0.05, 0.9
    (rot, trans), origin = floor_plane(height, size=size, resolution=res)
    assert torch.equal(rot, torch.eye(3, dtype=torch.float64))
    assert trans.tolist() == [0.0, 0.0, height]
    floor_cam = plane_points(size=size, resolution=res, origin=origin) @ rot.T + trans
    robot_cam = robot_to_omni_camera(birdseye_points(size=size, resolution=res), height)
    torch.testing.assert_close(floor_cam, robot_cam, rtol=0, atol=1e-12)
    a, av = birdseye_grid(cam, camera_height=height, size=size, resolution=res)
    b, bv = plane_grid(
        cam, camera_from_plane=(rot, trans), size=size, resolution=res, origin=origin
    )
    assert torch.equal(a, b) and torch.equal(av, bv)
    inv, inv_valid = omni_from_birdseye_grid(cam, camera_height=height, size=size, resolution=res)
    pixels = pixel_grid(cam.height, cam.width, dtype=torch.float64)
    pts, hit = plane_points_of_pixels(cam, pixels, camera_from_plane=(rot, trans))
    cells = plane_cell_of_points(pts, resolution=res, origin=origin)
    assert torch.equal(inv_valid, inv_valid & hit)
    torch.testing.assert_close(inv[inv_valid], cells[inv_valid], rtol=0, atol=1e-12)


def test_plane_warp_samples_the_grid(hyperbolic_camera):
    cam = hyperbolic_camera
    kwargs = {"size": (9, 12), "resolution": 0.02, "origin": (-0.1, -0.08)}
    warp = PlaneWarp(cam, camera_from_plane=(ROT, TRANS), **kwargs)
    map_uv, valid = plane_grid(cam, camera_from_plane=(ROT, TRANS), **kwargs)
    image = torch.rand(2, 3, cam.height, cam.width, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(warp(image), remap(image, map_uv, valid), rtol=0, atol=1e-5)
    assert warp.output_size == (9, 12)


def test_bad_poses_and_grids_are_rejected(hyperbolic_camera):
    cam = hyperbolic_camera
    ok = {"size": (4, 4), "resolution": 0.01}
    with pytest.raises(ValueError, match=r"rotation matrix.*\|R\^T R - I\|"):
        plane_grid(cam, camera_from_plane=(2 * ROT, TRANS), **ok)
    reflection = torch.diag(torch.tensor([1.0, 1.0, -1.0], dtype=torch.float64))
    with pytest.raises(ValueError, match="det R"):
        plane_grid(cam, camera_from_plane=(reflection, TRANS), **ok)
    with pytest.raises(ValueError, match=r"\(4, 4\) matrix .* got shape \(3, 4\)"):
        plane_grid(cam, camera_from_plane=np.zeros((3, 4)), **ok)
    bad_row = np.eye(4)
    bad_row[3, 0] = 1.0
    with pytest.raises(ValueError, match="last row"):
        plane_grid(cam, camera_from_plane=bad_row, **ok)
    with pytest.raises(ValueError, match=r"shapes \(3, 3\) and \(3,\), got \(3, 3\) and \(2,\)"):
        plane_grid(cam, camera_from_plane=(ROT, [0.0, 1.0]), **ok)
    with pytest.raises(ValueError, match="non-finite"):
        plane_grid(cam, camera_from_plane=(ROT, [0.0, math.nan, 1.0]), **ok)
    with pytest.raises(ValueError, match="origin"):
        plane_grid(cam, camera_from_plane=(ROT, TRANS), origin=(0.0,), **ok)
    with pytest.raises(ValueError, match="resolution"):
        plane_grid(cam, camera_from_plane=(ROT, TRANS), size=(4, 4), resolution=0.0)
    with pytest.raises(ValueError, match="size"):
        plane_grid(cam, camera_from_plane=(ROT, TRANS), size=(4, 0), resolution=0.01)
    with pytest.raises(ValueError, match="lies on the plane"):
        plane_points_of_pixels(
            cam, torch.zeros(1, 2, dtype=torch.float64), camera_from_plane=(ROT, torch.zeros(3))
        )
    with pytest.raises(ValueError, match=r"pixels must have shape \(\.\.\., 2\)"):
        plane_points_of_pixels(cam, torch.zeros(3, 3), camera_from_plane=(ROT, TRANS))
    with pytest.raises(ValueError, match=r"points must have shape"):
        plane_cell_of_points(torch.zeros(3, 4), resolution=0.01)


def test_rigid_transform_returns_float64_rotation_and_translation():
    rot, trans = rigid_transform((ROT.float(), TRANS.float()))
    assert rot.dtype == trans.dtype == torch.float64
    assert rot.shape == (3, 3) and trans.shape == (3,)


def test_plane_grid_is_differentiable_in_the_pose(hyperbolic_camera):
    """Gradients reach the plane's translation (e.g. to fit a pose through the warp)."""
    trans = TRANS.clone().requires_grad_(True)
    map_uv, valid = plane_grid(
        hyperbolic_camera, camera_from_plane=(ROT, trans), size=(3, 3), resolution=0.02
    )
    map_uv[valid].sum().backward()
    assert (
        trans.grad is not None and torch.isfinite(trans.grad).all() and trans.grad.abs().sum() > 0
    )
