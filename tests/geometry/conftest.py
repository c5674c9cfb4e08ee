"""Small cameras shared by the geometry tests, and the real OCamCalib file where present."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from omnideep.geometry.catadioptric import UnifiedCamera, paraboloid_camera
from omnideep.geometry.scaramuzza import ScaramuzzaCamera, load_ocamcalib

CALIB_RESULTS = Path("ocamcalib-omni") / "calib" / "calib_results.txt"


def _ray_angle(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    cross = torch.linalg.cross(a, b, dim=-1).norm(dim=-1)
    return torch.atan2(cross, (a * b).sum(-1))


@pytest.fixture(scope="session")
def ray_angle():
    """``ray_angle(a, b)``: angle in radians between rays ``(..., 3)`` (atan2 form, exact near 0)."""
    return _ray_angle


@pytest.fixture
def hyperbolic_camera() -> UnifiedCamera:
    """A 128 x 128 hyperbolic-mirror camera with mild distortion; horizon near radius 46 px."""
    return UnifiedCamera(
        xi=0.8,
        fx=36.0,
        fy=36.5,
        cx=64.2,
        cy=63.1,
        width=128,
        height=128,
        r_min=12.0,
        r_max=60.0,
        k1=0.02,
    )


@pytest.fixture
def parabolic_camera() -> UnifiedCamera:
    """The thesis's one-parameter paraboloid, h = 40 px, on a 128 x 128 image."""
    return paraboloid_camera(40.0, 63.5, 64.0, 128, 128, r_min=10.0, r_max=60.0)


@pytest.fixture
def scaramuzza_camera() -> ScaramuzzaCamera:
    """A synthetic OCamCalib-style mirror camera (160 x 128) with its inverse polynomial fitted."""
    cam = ScaramuzzaCamera(
        ss=(-45.0, 0.0, 1.2e-2, 3.0e-5),
        invpol=(),
        cx=80.3,
        cy=63.8,
        width=160,
        height=128,
        c=1.0,
        d=0.01,
        e=-0.01,
        r_min=10.0,
        r_max=62.0,
    )
    return cam.fit_inverse()


@pytest.fixture
def real_ocamcalib(realdata: Path) -> ScaramuzzaCamera:
    """The real OCamCalib export (Fisheye2 set, 748 x 480); skipped where the file is absent."""
    path = realdata / CALIB_RESULTS
    if not path.is_file():
        pytest.skip(f"real OCamCalib file {path} is absent")
    return load_ocamcalib(path)
