"""Scaramuzza's polynomial model: the real OCamCalib file, fit_inverse, frames and loader errors."""

from __future__ import annotations

import math
from pathlib import Path

import pytest
import torch

from omnideep.geometry.camera import camera_from_dict, pixel_grid
from omnideep.geometry.scaramuzza import ScaramuzzaCamera, load_ocamcalib

ROUND_TRIP_RAD = 1e-4


def _round_trip(cam: ScaramuzzaCamera, pixels: torch.Tensor, ray_angle) -> tuple[float, float]:
    """(max ray angle in rad, max pixel error) of pixel -> ray -> pixel -> ray."""
    rays = cam.unproject(pixels)
    back, ok = cam.project(rays)
    assert ok.all()
    return float(ray_angle(cam.unproject(back), rays).max()), float(
        (back - pixels).norm(dim=-1).max()
    )


@pytest.mark.realdata
def test_real_file_round_trip_with_its_own_invpol(real_ocamcalib, ray_angle):
    """OCamCalib's exported ``invpol`` inverts ``ss`` over the whole 748 x 480 image.

    Measured (every pixel): 8.1e-5 rad and 0.021 px at worst, at the far image corner
    (radius 455 px, past OCamCalib's fitted range); 1.0e-5 rad and 2.1e-3 px within 400 px.
    """
    cam = real_ocamcalib
    assert (cam.width, cam.height) == (748, 480)
    pixels = pixel_grid(cam.height, cam.width, dtype=torch.float64).reshape(-1, 2)
    angle, px = _round_trip(cam, pixels, ray_angle)
    assert angle < ROUND_TRIP_RAD
    assert px < 0.05
    radius = (pixels - torch.tensor([cam.cx, cam.cy], dtype=torch.float64)).norm(dim=-1)
    angle, px = _round_trip(cam, pixels[radius < 400], ray_angle)
    assert angle < 2e-5
    assert px < 5e-3


@pytest.mark.realdata
def test_real_file_round_trip_with_fitted_inverse(real_ocamcalib, ray_angle):
    """``fit_inverse()`` (degree 12, default range: the farthest image corner) is as good.

    Measured: 2.2e-5 rad and 4.5e-3 px at worst over the whole image.
    """
    cam = real_ocamcalib.fit_inverse()
    assert cam.invpol != real_ocamcalib.invpol
    pixels = pixel_grid(cam.height, cam.width, dtype=torch.float64).reshape(-1, 2)
    angle, px = _round_trip(cam, pixels, ray_angle)
    assert angle < ROUND_TRIP_RAD
    assert px < 0.01


@pytest.mark.realdata
def test_real_file_frame_convention(real_ocamcalib):
    """The distortion centre looks along omnideep's optical axis ``+z``, and rays sweep past 90 deg.

    OCamCalib's frame has the scene at negative ``z`` (``a0 < 0``): omnideep maps
    ``(x, y, z) = (y, x, -z)_ocam``, so the centre pixel's ray is ``(0, 0, 1)``.
    """
    cam = real_ocamcalib
    centre = cam.unproject(torch.tensor([[cam.cx, cam.cy]], dtype=torch.float64))
    torch.testing.assert_close(centre, torch.tensor([[0.0, 0.0, 1.0]], dtype=torch.float64))
    # A pixel to the right of the centre has a ray with x > 0; one below it y > 0.
    right = cam.unproject(torch.tensor([[cam.cx + 100.0, cam.cy]], dtype=torch.float64))[0]
    below = cam.unproject(torch.tensor([[cam.cx, cam.cy + 100.0]], dtype=torch.float64))[0]
    assert right[0] > 0.3 and abs(float(right[1])) < 0.1 * float(right[0])
    assert below[1] > 0.3 and abs(float(below[0])) < 0.1 * float(below[1])
    corner = cam.unproject(torch.tensor([[0.0, 0.0]], dtype=torch.float64))[0]
    assert math.degrees(math.acos(float(corner[2]))) > 120  # Fisheye2 is a ~190 deg lens


def test_synthetic_mirror_round_trip(scaramuzza_camera, ray_angle):
    """A synthetic mirror camera with ``fit_inverse()``: every annulus pixel round-trips."""
    cam = scaramuzza_camera
    pixels = pixel_grid(cam.height, cam.width, dtype=torch.float64).reshape(-1, 2)
    pixels = pixels[cam.valid_pixels(pixels)]
    angle, px = _round_trip(cam, pixels, ray_angle)
    assert angle < ROUND_TRIP_RAD
    assert px < 0.01


def test_synthetic_mirror_sees_above_the_horizon(scaramuzza_camera):
    """The fixture's rim looks just above the horizontal (its panorama band relies on it)."""
    cam = scaramuzza_camera
    rim = cam.unproject(torch.tensor([[cam.cx + cam.r_max - 0.5, cam.cy]], dtype=torch.float64))[0]
    assert float(rim[2]) < 0.0  # z < 0: above the horizon for a downward optical axis


def test_project_needs_invpol():
    cam = ScaramuzzaCamera(ss=(-50.0, 0.0, 1e-3), invpol=(), cx=10.0, cy=10.0, width=20, height=20)
    with pytest.raises(ValueError, match="needs invpol; call fit_inverse"):
        cam.project(torch.tensor([[0.0, 0.0, 1.0]]))


def test_bad_shapes_name_the_argument(scaramuzza_camera):
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., 3\), got \(7,\)"):
        scaramuzza_camera.project(torch.zeros(7))
    with pytest.raises(ValueError, match=r"pixels must have shape \(\.\.\., 2\), got \(3, 4\)"):
        scaramuzza_camera.unproject(torch.zeros(3, 4))


def test_json_round_trip(scaramuzza_camera):
    d = scaramuzza_camera.to_dict()
    assert d["model"] == "scaramuzza"
    assert camera_from_dict(d) == scaramuzza_camera


def _write_calib(path: Path, blocks: list[str]) -> Path:
    path.write_text("".join(f"#block\n\n{b}\n\n" for b in blocks))
    return path


def test_loader_reads_the_ocamcalib_layout(tmp_path):
    path = _write_calib(
        tmp_path / "calib_results.txt",
        ["3 -100.0 0.0 0.001", "3 50.0 20.0 1.0", "240.5 320.25", "1.0 0.0 0.0", "480 640"],
    )
    cam = load_ocamcalib(path)
    assert cam.ss == (-100.0, 0.0, 0.001) and cam.invpol == (50.0, 20.0, 1.0)
    assert (cam.cx, cam.cy) == (320.25, 240.5)  # file has row, column
    assert (cam.width, cam.height) == (640, 480)  # file has height, width


@pytest.mark.parametrize(
    "blocks, match",
    [
        (
            ["3 -100.0 0.0 0.001", "3 50.0 20.0 1.0", "240.5 320.25", "1.0 0.0 0.0"],
            "expected 5 blocks",
        ),
        (
            ["4 -100.0 0.0 0.001", "3 50.0 20.0 1.0", "240.5 320.25", "1.0 0.0 0.0", "480 640"],
            "block 'ss'",
        ),
        (
            ["3 -100.0 0.0 0.001", "3 50.0 20.0 1.0", "240.5", "1.0 0.0 0.0", "480 640"],
            "block 'centre' needs 2",
        ),
        (
            ["3 -100.0 0.0 0.001", "3 50.0 20.0 1.0", "240.5 x", "1.0 0.0 0.0", "480 640"],
            "non-numeric",
        ),
    ],
)
def test_loader_errors_name_the_file_and_block(tmp_path, blocks, match):
    path = _write_calib(tmp_path / "bad_calib.txt", blocks)
    with pytest.raises(ValueError, match=match) as info:
        load_ocamcalib(path)
    assert "bad_calib.txt" in str(info.value)
