"""pytest-benchmark timing of one Monte Carlo localisation update with 1500 particles.

Target (issue 7): the MCL update alone <= 20 ms. ``make test`` runs this once with timing
disabled; ``.venv/bin/pytest tests/benchmarks/test_mcl_bench.py --benchmark-only`` measures
it. The map is building-sized (30 x 20 m at 5 cm) and the local grid a 128 x 128 bird's-eye
view; every benchmarked update runs the full measurement step and resamples.
"""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.mapping.inverse_sensor import inverse_sensor_birdseye, local_grid_points
from omnideep.mapping.mcl import MCLConfig, MonteCarloLocalizer
from omnideep.mapping.occupancy import GridSpec

RES = 0.05


@pytest.fixture(scope="module")
def setup():
    rng = np.random.default_rng(0)
    spec = GridSpec.covering(0.0, 0.0, 30.0, 20.0, RES)
    occ = np.full(spec.shape, 0.5, np.float32)
    occ[20:-20, 20:-20] = 0.1
    for _ in range(60):  # walls and furniture
        j, i = rng.integers(20, spec.rows - 40), rng.integers(20, spec.cols - 40)
        occ[j : j + rng.integers(4, 40), i : i + rng.integers(4, 40)] = 0.95
    x, y = local_grid_points((128, 128), RES)
    free_prob = (np.hypot(x, y) < 2.0).astype(np.float32) * 0.95
    local = inverse_sensor_birdseye(free_prob, RES, valid=np.hypot(x, y) < 3.0)
    cfg = MCLConfig(
        num_particles=1500, update_min_distance=0.0, update_min_angle=0.0, resample_threshold=1.0
    )
    mcl = MonteCarloLocalizer(occ, spec, cfg, rng)
    return mcl, local


def test_bench_mcl_update_1500_particles(benchmark, setup):
    mcl, local = setup
    state = {"odom": np.zeros(3)}

    def step():
        prev = state["odom"]
        curr = prev + np.array([0.05, 0.0, 0.01])
        state["odom"] = curr
        return mcl.update(prev, curr, local, RES)

    est = benchmark(step)
    assert mcl.measured and len(mcl.particles) == 1500
    assert np.isfinite(est.pose).all()
