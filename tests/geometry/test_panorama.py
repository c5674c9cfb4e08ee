"""Omni <-> polar panorama: conventions, golden grid, round trip, any camera model, gradients."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.ndimage import binary_erosion

from omnideep.geometry.camera import camera_from_dict, pixel_grid
from omnideep.geometry.panorama import (
    PanoramaToOmniWarp,
    PolarPanoramaWarp,
    omni_from_panorama_grid,
    panorama_angles,
    panorama_grid,
    panorama_pixel_of_angles,
)
from omnideep.geometry.sampling import remap

GOLDEN = Path(__file__).parent / "golden" / "warp_grids.json"
BAND = dict(elevation_min=math.radians(-50.0), elevation_max=math.radians(8.0))


def smooth_image(height: int, width: int, channels: int = 2) -> torch.Tensor:
    """``(1, C, H, W)`` sum of sinusoids with wavelengths of 19-31 px, values in [0.05, 0.95]."""
    uv = pixel_grid(height, width, dtype=torch.float64)
    u, v = uv[..., 0], uv[..., 1]
    chans = [
        0.5
        + 0.25 * torch.sin(2 * math.pi * u / 23 + 0.3 + c) * torch.cos(2 * math.pi * v / 19 - c)
        + 0.2 * torch.cos(2 * math.pi * (u + v) / 31 + 2 * c)
        for c in range(channels)
    ]
    return torch.stack(chans)[None].float()


def test_angles_follow_the_conventions():
    az, el = panorama_angles(height=4, width=8, elevation_min=-1.0, elevation_max=0.2)
    torch.testing.assert_close(
        az[0], math.pi - 2 * math.pi * (torch.arange(8.0, dtype=torch.float64) + 0.5) / 8
    )
    torch.testing.assert_close(
        el[:, 0], 0.2 - 1.2 * (torch.arange(4.0, dtype=torch.float64) + 0.5) / 4
    )
    back = panorama_pixel_of_angles(
        az, el, height=4, width=8, elevation_min=-1.0, elevation_max=0.2
    )
    torch.testing.assert_close(back, pixel_grid(4, 8, dtype=torch.float64))
    # Azimuth wraps: pi and -pi are the same place, the left edge of the panorama.
    edge = panorama_pixel_of_angles(
        torch.tensor([math.pi, -math.pi + 1e-12]),
        torch.tensor([0.0, 0.0]),
        height=4,
        width=8,
        elevation_min=-1.0,
        elevation_max=0.2,
    )
    torch.testing.assert_close(edge[:, 0], torch.tensor([-0.5, -0.5]))


def test_forward_is_the_centre_column_and_left_is_left(hyperbolic_camera):
    """Forward (azimuth 0) is between the two centre columns and looks up in the omni image; the
    robot's left (azimuth +pi/2) is a quarter from the left edge and looks left in the omni image."""
    cam = hyperbolic_camera
    w = 64
    map_uv, valid = panorama_grid(cam, height=8, width=w, **BAND)
    assert valid.all()
    rel = map_uv - torch.tensor([cam.cx, cam.cy], dtype=torch.float64)
    mid = 0.5 * (rel[:, w // 2 - 1] + rel[:, w // 2])  # azimuth 0 exactly
    assert (mid[:, 1] < -10).all() and (mid[:, 0].abs() < 1e-6).all()  # straight up
    left = 0.5 * (rel[:, w // 4 - 1] + rel[:, w // 4])  # azimuth +pi/2
    assert (left[:, 0] < -10).all() and (left[:, 1].abs() < 1e-6).all()  # straight left
    right = 0.5 * (rel[:, 3 * w // 4 - 1] + rel[:, 3 * w // 4])  # azimuth -pi/2
    assert (right[:, 0] > 10).all()
    behind = rel[:, 0]  # the left edge looks backwards: image down
    assert (behind[:, 1] > 10).all()
    # Top row = highest elevation = farthest from the omni centre (the nadir is at the centre).
    radius = rel.norm(dim=-1)
    assert (radius[:-1] > radius[1:]).all()


def test_golden_grid():
    """A fixed camera's panorama grid matches values computed independently from the conventions."""
    golden = json.loads(GOLDEN.read_text())
    cam = camera_from_dict(golden["camera"])
    spec = golden["panorama"]
    map_uv, valid = panorama_grid(
        cam,
        height=spec["height"],
        width=spec["width"],
        elevation_min=spec["elevation_min"],
        elevation_max=spec["elevation_max"],
    )
    az, el = panorama_angles(
        height=spec["height"],
        width=spec["width"],
        elevation_min=spec["elevation_min"],
        elevation_max=spec["elevation_max"],
    )
    for cell in spec["cells"]:
        i, j = cell["row"], cell["col"]
        assert float(az[i, j]) == pytest.approx(cell["azimuth"], abs=1e-8)
        assert float(el[i, j]) == pytest.approx(cell["elevation"], abs=1e-8)
        assert map_uv[i, j].tolist() == pytest.approx(cell["uv"], abs=1e-5), (i, j)
        assert bool(valid[i, j]) == cell["valid"], (i, j)


def _round_trip_error(cam, *, height: int, width: int, erode: int = 2) -> tuple[float, int]:
    """Max abs error of omni -> panorama -> omni on the eroded valid region, and its pixel count."""
    image = smooth_image(cam.height, cam.width)
    image = image * cam.valid_pixels(pixel_grid(cam.height, cam.width)).float()
    forward = PolarPanoramaWarp(cam, height=height, width=width, **BAND)
    inverse = PanoramaToOmniWarp(cam, height=height, width=width, **BAND)
    back = inverse(forward(image))
    interior = binary_erosion(inverse.valid.numpy(), iterations=erode)
    interior = torch.from_numpy(interior)
    return float((back - image)[..., interior].abs().max()), int(interior.sum())


@pytest.mark.parametrize(
    "camera_fixture, bound",
    [
        # Measured max abs error (image values in [0.05, 0.95]): 0.0089, 0.0055, 0.0058
        # (0.019, 0.011, 0.012 with a 48 x 384 panorama).
        ("hyperbolic_camera", 0.012),
        ("parabolic_camera", 0.008),
        ("scaramuzza_camera", 0.008),
    ],
)
def test_warp_then_inverse_reproduces_the_interior(request, camera_fixture, bound):
    """omni -> panorama (2x oversampled in azimuth) -> omni gives back a smooth image on the valid
    region eroded by 2 px (away from the band edges and the annulus), seam behind the robot included."""
    cam = request.getfixturevalue(camera_fixture)
    error, count = _round_trip_error(cam, height=96, width=768)
    assert count > 0.5 * math.pi * (cam.r_max**2 - cam.r_min**2) * 0.8
    assert error < bound


def test_round_trip_error_shrinks_with_panorama_resolution(hyperbolic_camera):
    """The error is interpolation error, not a convention mismatch: halving the cell size cuts it."""
    coarse, _ = _round_trip_error(hyperbolic_camera, height=48, width=384)
    fine, _ = _round_trip_error(hyperbolic_camera, height=96, width=768)
    assert fine < 0.7 * coarse


def test_inverse_grid_inverts_the_forward_grid(scaramuzza_camera):
    """Composing the two grids is the identity on panorama cells (tight: no image resampling)."""
    cam = scaramuzza_camera
    map_uv, valid = panorama_grid(cam, height=32, width=128, **BAND)
    inv_uv, _ = omni_from_panorama_grid(cam, height=32, width=128, **BAND)
    # Sample the inverse map (in panorama pixels) at each cell's omni position.
    sampled = remap(inv_uv.permute(2, 0, 1)[None], map_uv[None])[0].permute(1, 2, 0)
    # Bilinear interpolation of a smooth map: exact up to its curvature; skip the azimuth seam.
    keep = valid.clone()
    keep[:, :2] = False
    keep[:, -2:] = False
    err = (sampled - pixel_grid(32, 128, dtype=torch.float64))[keep].abs().max()
    assert err < 0.01  # measured 0.0052 panorama px


@pytest.mark.realdata
def test_real_calibration_panorama(real_ocamcalib):
    """The real OCamCalib camera (the Fisheye2 lens, 748 x 480) warps too.

    Its image circle is cut by the top and bottom image edges at about 71 deg from the axis
    (elevation -19 deg in omnideep's frame): a band below that is complete, one above it is
    valid only where the rays land inside the image.
    """
    cam = real_ocamcalib
    low = PolarPanoramaWarp(cam, height=32, width=256, elevation_min=-1.4, elevation_max=-0.4)
    assert low.valid.all()
    high = PolarPanoramaWarp(cam, height=32, width=256, elevation_min=-0.2, elevation_max=0.3)
    assert 0.2 < high.valid.float().mean() < 0.8
    assert cam.valid_pixels(high.map_uv[high.valid]).all()
    out = low(torch.rand(1, 1, cam.height, cam.width))
    assert out.shape == (1, 1, 32, 256)


def test_modules_hold_persistent_buffers(hyperbolic_camera):
    warp = PolarPanoramaWarp(hyperbolic_camera, height=8, width=32, **BAND)
    assert set(warp.state_dict()) == {"grid", "valid"}
    assert warp.map_uv.shape == (8, 32, 2) and warp.map_uv.dtype == torch.float32
    assert warp.valid.shape == (8, 32) and warp.valid.dtype == torch.bool
    inverse = PanoramaToOmniWarp(hyperbolic_camera, height=8, width=32, **BAND)
    assert inverse.map_uv.shape == (128, 128, 2) and inverse.input_size == (8, 32)
    assert inverse.wrap_columns
    # Blind spot and corners have no panorama source.
    assert not inverse.valid[64, 64] and not inverse.valid[0, 0]


def test_bad_input_shape_names_the_module_and_sizes(hyperbolic_camera):
    warp = PolarPanoramaWarp(hyperbolic_camera, height=8, width=32, **BAND)
    with pytest.raises(
        ValueError,
        match=r"PolarPanoramaWarp input must have shape \(B, C, 128, 128\), got \(1, 3, 64, 64\)",
    ):
        warp(torch.zeros(1, 3, 64, 64))
    with pytest.raises(
        ValueError,
        match=r"PolarPanoramaWarp input must have shape \(B, C, 128, 128\), got \(3, 128, 128\)",
    ):
        warp(torch.zeros(3, 128, 128))
    inverse = PanoramaToOmniWarp(hyperbolic_camera, height=8, width=32, **BAND)
    with pytest.raises(
        ValueError,
        match=r"PanoramaToOmniWarp input must have shape \(B, C, 8, 32\), got \(2, 1, 32, 8\)",
    ):
        inverse(torch.zeros(2, 1, 32, 8))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(height=0, width=8, **BAND), "panorama height must be a positive int, got 0"),
        (dict(height=8, width=8.0, **BAND), "panorama width must be a positive int, got 8.0"),
        (
            dict(height=8, width=8, elevation_min=0.3, elevation_max=0.2),
            "elevation_min=0.3, elevation_max=0.2",
        ),
        (dict(height=8, width=8, elevation_min=-2.0, elevation_max=0.2), "-pi/2 <= elevation_min"),
    ],
)
def test_bad_arguments_are_named(hyperbolic_camera, kwargs, match):
    with pytest.raises(ValueError, match=match):
        panorama_grid(hyperbolic_camera, **kwargs)


def test_gradients_reach_the_image_and_the_camera(hyperbolic_camera):
    """The warp is differentiable in the image, and the grid in the camera's parameters."""
    image = smooth_image(128, 128, channels=1).requires_grad_()
    warp = PolarPanoramaWarp(hyperbolic_camera, height=16, width=64, **BAND)
    warp(image).square().sum().backward()
    assert image.grad is not None and image.grad.abs().sum() > 0

    xi = torch.tensor(0.8, dtype=torch.float64, requires_grad=True)
    fx = torch.tensor(36.0, dtype=torch.float64, requires_grad=True)
    cam = replace(hyperbolic_camera, xi=xi, fx=fx)
    map_uv, valid = panorama_grid(cam, height=16, width=64, **BAND)
    out = remap(smooth_image(128, 128, channels=1).double(), map_uv, valid)
    out.sum().backward()
    for p in (xi, fx):
        assert p.grad is not None and torch.isfinite(p.grad) and p.grad.abs() > 0


def test_panorama_of_a_constant_image_is_constant_inside(parabolic_camera):
    """No seam or band artefacts: a constant omni image gives a constant panorama on valid cells
    whose bilinear footprint is inside the annulus."""
    cam = parabolic_camera
    image = torch.full((1, 1, 128, 128), 0.7)
    warp = PolarPanoramaWarp(cam, height=32, width=256, **BAND)
    out = warp(image)[0, 0]
    radius = (warp.map_uv - torch.tensor([cam.cx, cam.cy])).norm(dim=-1)
    inside = warp.valid & (radius < cam.r_max - 1.5)
    assert inside.sum() > 0.9 * warp.valid.sum()
    assert np.allclose(out[inside].numpy(), 0.7, atol=1e-6)
