"""The unified (Mei) camera model: round trips, the thesis's paraboloid, errors, gradients."""

from __future__ import annotations

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from omnideep.geometry.camera import camera_from_dict, pixel_grid
from omnideep.geometry.catadioptric import UnifiedCamera, paraboloid_camera, unified_project

ROUND_TRIP_RAD = 1e-4  # the bound on project/unproject round trips


def _rays(theta: torch.Tensor, phi: torch.Tensor) -> torch.Tensor:
    """Unit rays at ``theta`` from the optical axis ``+z`` and azimuth ``phi`` around it."""
    s = torch.sin(theta)
    return torch.stack([s * torch.cos(phi), s * torch.sin(phi), torch.cos(theta)], dim=-1)


def _theta_max(xi: float, margin: float) -> float:
    """Largest angle from the axis whose sphere point satisfies ``zs + xi >= margin``."""
    return math.acos(max(-1.0, min(1.0, margin - xi)))


def _camera(xi, fx, aspect, cx, cy, k1=0.0, k2=0.0) -> UnifiedCamera:
    return UnifiedCamera(
        xi=xi, fx=fx, fy=fx * aspect, cx=cx, cy=cy, width=640, height=480, k1=k1, k2=k2
    )


_params = dict(
    xi=st.floats(0.0, 1.0),
    fx=st.floats(50.0, 800.0),
    aspect=st.floats(0.95, 1.05),
    cx=st.floats(200.0, 440.0),
    cy=st.floats(150.0, 330.0),
    seed=st.integers(0, 2**16),
)


@settings(max_examples=60, deadline=None)
@given(**_params)
def test_round_trip_without_distortion_over_the_valid_sphere(
    ray_angle, xi, fx, aspect, cx, cy, seed
):
    """Every ray with ``zs + xi >= 0.05`` survives project -> unproject (float64)."""
    cam = _camera(xi, fx, aspect, cx, cy)
    g = torch.Generator().manual_seed(seed)
    theta = torch.rand(2000, generator=g, dtype=torch.float64) * _theta_max(xi, 0.05)
    phi = (torch.rand(2000, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    rays = _rays(theta, phi)
    pixels, ok = unified_project(rays, cam.xi, cam.fx, cam.fy, cam.cx, cam.cy)
    assert ok.all()
    assert ray_angle(cam.unproject(pixels), rays).max() < ROUND_TRIP_RAD


@settings(max_examples=60, deadline=None)
@given(**_params, k1=st.floats(-0.1, 0.1), k2=st.floats(-0.05, 0.05))
def test_round_trip_with_mild_distortion(ray_angle, xi, fx, aspect, cx, cy, seed, k1, k2):
    """With ``|k1| <= 0.1, |k2| <= 0.05`` the fixed-point undistortion inverts the model on the
    unit disc of the normalised plane (``|m| <= 1``, where it is a contraction)."""
    cam = _camera(xi, fx, aspect, cx, cy, k1, k2)
    g = torch.Generator().manual_seed(seed)
    theta_disc = math.pi / 4 + math.asin(xi / math.sqrt(2.0))  # |m| = 1 there
    theta = torch.rand(2000, generator=g, dtype=torch.float64) * theta_disc * 0.999
    phi = (torch.rand(2000, generator=g, dtype=torch.float64) * 2 - 1) * math.pi
    rays = _rays(theta, phi)
    pixels, _ = unified_project(rays, cam.xi, cam.fx, cam.fy, cam.cx, cam.cy, cam.k1, cam.k2)
    assert ray_angle(cam.unproject(pixels), rays).max() < ROUND_TRIP_RAD


def test_round_trip_in_float32(hyperbolic_camera, ray_angle):
    """The warps build grids in float64, but float32 pixels must round-trip as well."""
    pixels = pixel_grid(128, 128).reshape(-1, 2)
    pixels = pixels[hyperbolic_camera.valid_pixels(pixels)]
    rays = hyperbolic_camera.unproject(pixels)
    assert rays.dtype == torch.float32
    back, ok = hyperbolic_camera.project(rays)
    assert ok.float().mean() > 0.99  # a few rim pixels may round outside the annulus
    assert (back - pixels).abs().max() < 1e-3
    assert ray_angle(hyperbolic_camera.unproject(back), rays).max() < ROUND_TRIP_RAD


def test_paraboloid_radius_is_h_tan_half_theta():
    """Eqs. 5.3.5-5.3.6: a ray at ``theta`` from the axis lands at ``h tan(theta / 2)``; at 90 deg at ``h``."""
    h = 123.0
    cam = paraboloid_camera(h, 320.0, 240.0, 640, 480)
    theta = torch.linspace(0.0, math.radians(150), 301, dtype=torch.float64)
    phi = torch.linspace(-math.pi, math.pi, 301, dtype=torch.float64)
    pixels, ok = cam.project(_rays(theta, phi) * 3.7)  # scale must not matter
    radius = (pixels - torch.tensor([320.0, 240.0], dtype=torch.float64)).norm(dim=-1)
    rho = h / (1.0 + torch.cos(theta))  # eq. 5.3.5
    torch.testing.assert_close(radius, rho * torch.sin(theta), rtol=0, atol=1e-9)  # eq. 5.3.6
    torch.testing.assert_close(radius, h * torch.tan(theta / 2), rtol=0, atol=1e-9)
    assert cam.radius_at_angle(math.pi / 2) == pytest.approx(h, abs=1e-9)
    assert cam.angle_from_axis(h) == pytest.approx(math.pi / 2, abs=1e-12)
    # The azimuth is kept: eq. 5.3.6 puts the pixel at (rho sin(theta)) (cos phi, sin phi).
    expected = torch.stack([torch.cos(phi), torch.sin(phi)], -1) * radius.unsqueeze(-1)
    torch.testing.assert_close(pixels - torch.tensor([320.0, 240.0], dtype=torch.float64), expected)


def test_valid_region_is_the_annulus(hyperbolic_camera):
    cam = hyperbolic_camera
    centre = torch.tensor([cam.cx, cam.cy])
    pts = centre + torch.tensor([[0.0, 5.0], [0.0, 30.0], [59.0, 0.0], [-61.0, 0.0], [0.0, -70.0]])
    assert cam.valid_pixels(pts).tolist() == [False, True, True, False, False]
    # project agrees: rays of annulus pixels are valid, the blind spot's are not.
    _, ok = cam.project(cam.unproject(pts))
    assert ok.tolist() == [False, True, True, False, False]


def test_points_behind_the_sphere_are_invalid():
    """With ``xi = 0.5`` a ray straight back (``zs = -1 < -xi``) and the origin have no image."""
    points = torch.tensor([[0.0, 0.0, -1.0], [0.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    _, ok = unified_project(points, 0.5, 100.0, 100.0, 0.0, 0.0)
    assert ok.tolist() == [False, False, True]


@pytest.mark.parametrize(
    "call, match",
    [
        (
            lambda c: c.project(torch.zeros(4, 2)),
            r"points must have shape \(\.\.\., 3\), got \(4, 2\)",
        ),
        (
            lambda c: c.unproject(torch.zeros(5, 3)),
            r"pixels must have shape \(\.\.\., 2\), got \(5, 3\)",
        ),
        (
            lambda c: c.valid_pixels(torch.zeros(2, 2, 1)),
            r"pixels must have shape \(\.\.\., 2\), got \(2, 2, 1\)",
        ),
    ],
)
def test_bad_shapes_name_the_argument(hyperbolic_camera, call, match):
    with pytest.raises(ValueError, match=match):
        call(hyperbolic_camera)


def test_bad_parameters_are_rejected():
    with pytest.raises(ValueError, match="fx and fy must be > 0"):
        UnifiedCamera(xi=1.0, fx=0.0, fy=1.0, cx=0.0, cy=0.0, width=4, height=4)
    with pytest.raises(ValueError, match="xi must be >= 0"):
        UnifiedCamera(xi=-0.1, fx=1.0, fy=1.0, cx=0.0, cy=0.0, width=4, height=4)
    with pytest.raises(ValueError, match="r_min < r_max"):
        UnifiedCamera(xi=1.0, fx=1.0, fy=1.0, cx=0.0, cy=0.0, width=4, height=4, r_min=5, r_max=5)


def test_json_round_trip(hyperbolic_camera):
    d = hyperbolic_camera.to_dict()
    assert d["model"] == "unified"
    assert camera_from_dict(d) == hyperbolic_camera
    with pytest.raises(ValueError, match="unknown field"):
        camera_from_dict({**d, "gamma": 1.0})


def test_projection_is_differentiable_in_the_parameters():
    """Calibration differentiates through tensor parameters; the gradient matches finite differences."""
    rays = _rays(
        torch.tensor([0.3, 1.2, 1.8], dtype=torch.float64),
        torch.tensor([0.1, 2.0, -1.0], dtype=torch.float64),
    )
    params = torch.tensor(
        [0.8, 300.0, 310.0, 320.0, 240.0, 0.01, -0.002], dtype=torch.float64, requires_grad=True
    )

    def f(p):
        return unified_project(rays, *p.unbind())[0].sum()

    assert torch.autograd.gradcheck(f, (params,))
