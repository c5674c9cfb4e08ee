"""pytest-benchmark timings of the warps on a robot-sized frame (one thread).

``make test`` runs these once with timing disabled (a smoke test of the same code path);
``.venv/bin/pytest tests/benchmarks --benchmark-only`` measures them. Targets are judged on
the medians reported there, never asserted as timings.
"""

from __future__ import annotations

import pytest
import torch

from omnideep.geometry.birdseye import BirdsEyeWarp
from omnideep.geometry.panorama import PolarPanoramaWarp
from omnideep.sim.omnicam import default_omni_camera


@pytest.fixture(scope="module")
def camera():
    return default_omni_camera(256)


@pytest.fixture(scope="module")
def omni_image():
    torch.manual_seed(0)
    return torch.rand(1, 3, 256, 256)


@pytest.fixture(autouse=True)
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def test_bench_polar_panorama_256(benchmark, camera, omni_image):
    warp = PolarPanoramaWarp(camera, height=64, width=256, elevation_min=-1.1, elevation_max=0.2)
    with torch.inference_mode():
        out = benchmark(warp, omni_image)
    assert out.shape == (1, 3, 64, 256)
    assert out.abs().sum() > 0


def test_bench_birdseye_256(benchmark, camera, omni_image):
    warp = BirdsEyeWarp(camera, camera_height=1.1, size=(200, 200), resolution=0.04)
    with torch.inference_mode():
        out = benchmark(warp, omni_image)
    assert out.shape == (1, 3, 200, 200)
    assert out.abs().sum() > 0
