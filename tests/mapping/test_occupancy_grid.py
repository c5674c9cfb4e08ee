"""Log-odds occupancy grid (eqs. 8.3.1-8.3.3), its geometry, and IoU against a floor plan."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from mapping_world import LOCAL_SIZE, RES, local_view, tiny_world, tour

from omnideep.mapping.occupancy import (
    GridSpec,
    OccupancyConfig,
    OccupancyGrid,
    ground_truth_free,
    logit,
    map_iou,
    probability,
    sample_local,
)


def test_logit_and_probability_are_inverse():
    p = np.array([0.01, 0.2, 0.5, 0.9, 0.99])
    np.testing.assert_allclose(probability(logit(p)), p)
    assert logit(0.5) == 0.0


def _one_cell_local(value: float, size=(5, 5)) -> np.ndarray:
    local = np.full(size, 0.5)
    local[size[0] // 2, size[1] // 2] = value  # the cell under the robot
    return local


def test_log_odds_update_is_eq_8_3_2_and_clamps():
    spec = GridSpec(10, 10, 0.1)
    cfg = OccupancyConfig(prior=0.5, p_min=0.05, p_max=0.95, l_min=-3.0, l_max=3.0)
    grid = OccupancyGrid(spec, cfg)
    pose = np.array([0.55, 0.55, 0.0])  # centre of cell (j, i) = (5, 5)
    grid.update(_one_cell_local(0.8), pose, 0.1)
    assert grid.log_odds[5, 5] == pytest.approx(np.log(0.8 / 0.2))
    grid.update(_one_cell_local(0.8), pose, 0.1)
    # Two independent 0.8 readings: p = 0.8^2 / (0.8^2 + 0.2^2) (eq. 8.3.3).
    assert grid.probabilities()[5, 5] == pytest.approx(0.64 / 0.68, rel=1e-6)
    # The other cells only saw "unknown": unchanged and not observed.
    assert np.count_nonzero(grid.observed) == 1 and np.all(
        np.delete(grid.log_odds.ravel(), 55) == 0
    )
    for _ in range(10):
        grid.update(_one_cell_local(0.99), pose, 0.1)
    assert grid.log_odds[5, 5] == pytest.approx(3.0)  # clamped at l_max
    # An inverse-model value of 0 is clipped to p_min, not -inf.
    grid.update(_one_cell_local(0.0), pose, 0.1)
    assert grid.log_odds[5, 5] == pytest.approx(3.0 + logit(0.05))


def test_log_odds_update_subtracts_a_non_uniform_prior():
    spec = GridSpec(4, 4, 0.1)
    grid = OccupancyGrid(spec, OccupancyConfig(prior=0.3))
    assert grid.probabilities()[0, 0] == pytest.approx(0.3)
    grid.update(_one_cell_local(0.8, (1, 1)), np.array([0.15, 0.15, 0.0]), 0.1)
    # l_t = logit(0.8) - logit(0.3) + l_{t-1}, with l_0 = logit(0.3): l_t = logit(0.8).
    assert grid.probabilities()[1, 1] == pytest.approx(0.8)


def test_update_places_robot_frame_cells_at_the_pose():
    spec = GridSpec(40, 40, 0.05)
    grid = OccupancyGrid(spec)
    local = np.full((21, 21), 0.5)
    local[0, 10] = 0.9  # 10 cells ahead of the robot: robot-frame (0.5, 0)
    local[10, 0] = 0.1  # 10 cells to its left: robot-frame (0, 0.5)
    pose = np.array([1.025, 1.025, np.pi / 2])  # facing world +y
    grid.update(local, pose, 0.05)
    p = grid.probabilities()
    ahead = spec.cell_of(np.array([1.025, 1.525]))
    left = spec.cell_of(np.array([0.525, 1.025]))
    assert p[ahead[0], ahead[1]] == pytest.approx(0.9)
    assert p[left[0], left[1]] == pytest.approx(0.12)  # 0.1 clipped to the default p_min
    assert np.count_nonzero(grid.observed) == 2


def test_sample_local_inverts_update():
    spec, free = tiny_world()
    pose = np.array([2.0, 1.7, 0.7])
    occ = np.where(free, 0.1, 0.9)
    local = sample_local(occ, spec, pose, LOCAL_SIZE, RES)
    grid = OccupancyGrid(spec, OccupancyConfig(p_min=0.01, p_max=0.99))
    grid.update(local, pose, RES)
    seen = grid.observed
    assert seen.sum() > 0.5 * np.pi * 1.9**2 / RES**2
    agree = np.mean((grid.probabilities()[seen] > 0.5) == (occ[seen] > 0.5))
    assert agree > 0.97  # nearest-neighbour resampling twice only moves edge cells


def test_map_iou_known_cells_only():
    occ = np.array([[0.1, 0.1, 0.9, 0.5], [0.1, 0.9, 0.9, 0.5]])
    observed = np.array([[True, True, True, False], [True, True, True, False]])
    truth = np.array([[True, True, False, True], [True, True, False, False]])
    iou = map_iou(occ, observed, truth)
    assert iou.free == pytest.approx(3 / 4)  # predicted free {00,01,10}, truth free {00,01,10,11}
    assert iou.occupied == pytest.approx(2 / 3)
    assert iou.mean == pytest.approx(0.5 * (3 / 4 + 2 / 3))
    assert iou.known_fraction == pytest.approx(4 / 5)
    with pytest.raises(ValueError, match="one shape"):
        map_iou(occ, observed[:, :2], truth)


def test_ground_truth_free_resamples_the_building_raster():
    free_map = np.zeros((4, 6), bool)
    free_map[1:3, 1:5] = True
    building = SimpleNamespace(free_map=free_map, map_origin=(0.0, 0.0), map_resolution=0.5)
    spec = GridSpec.covering(-0.5, -0.5, 3.5, 2.5, 0.25)  # finer grid, one metre wider
    gt = ground_truth_free(spec, building)
    j, i, _ = spec.cell_of(np.array([[1.1, 0.6], [0.2, 0.2], [-0.2, 1.0], [3.2, 1.0]]))
    assert gt[j, i].tolist() == [True, False, False, False]
    assert gt.sum() == free_map.sum() * 4


def test_map_of_the_tiny_world_matches_its_floor_plan():
    spec, free = tiny_world()
    grid = OccupancyGrid(spec)
    for pose in tour():
        grid.update(local_view(spec, free, pose), pose, RES)
    iou = map_iou(grid.probabilities(), grid.observed, free)
    assert iou.free > 0.95 and iou.occupied > 0.9 and iou.known_fraction > 0.9


def test_grid_spec_checks():
    with pytest.raises(ValueError, match="rows"):
        GridSpec(0, 3, 0.1)
    spec = GridSpec.covering(1.0, 2.0, 2.0, 2.5, 0.1)
    assert spec.shape == (5, 10) and spec.origin == (1.0, 2.0)
    with pytest.raises(ValueError, match="local grid"):
        OccupancyGrid(spec).update(np.zeros(3), np.zeros(3), 0.1)
    with pytest.raises(ValueError, match="pose"):
        OccupancyGrid(spec).update(np.zeros((3, 3)), np.zeros(2), 0.1)
    with pytest.raises(ValueError, match="probabilities"):
        OccupancyGrid(spec).update(np.full((3, 3), 1.5), np.zeros(3), 0.1)


def test_free_mask_in_log_odds_matches_the_probabilities():
    spec = GridSpec.covering(0.0, 0.0, 2.0, 1.0, 0.05)
    grid = OccupancyGrid(spec)
    rng = np.random.default_rng(0)
    grid.log_odds[:] = rng.normal(size=grid.log_odds.shape)
    grid.observed[:] = rng.random(grid.observed.shape) < 0.7
    for threshold in (0.2, 0.5, 0.65):
        expected = grid.observed & (grid.probabilities() < threshold)
        np.testing.assert_array_equal(grid.free_mask(threshold), expected)
    with pytest.raises(ValueError, match="threshold"):
        grid.free_mask(1.0)


def test_range_gate_lets_a_near_view_override_far_views():
    """Nearest-view fusion: many far 'free' readings of a cell lose to one near 'occupied'
    one, and later far readings leave it alone; plain log-odds lets the far ones win."""
    spec = GridSpec(40, 40, 0.1)
    target = np.array([2.05, 2.05])  # centre of cell (j, i) = (20, 20)
    size = (41, 41)  # local grid of 4 m, 0.1 m cells

    def view(distance: float, value: float) -> tuple[np.ndarray, np.ndarray]:
        local = np.full(size, 0.5)
        local[20 - round(distance / 0.1), 20] = value  # the cell `distance` ahead
        return local, np.array([target[0] - distance, target[1], 0.0])

    plain = OccupancyGrid(spec)
    gated = OccupancyGrid(spec, OccupancyConfig(range_gate=0.3))
    for grid in (plain, gated):
        for _ in range(5):
            grid.update(*view(1.8, 0.2), 0.1)  # far: free
        grid.update(*view(0.3, 0.9), 0.1)  # near: occupied
        for _ in range(5):
            grid.update(*view(1.8, 0.2), 0.1)  # far again: free
    assert plain.probabilities()[20, 20] < 0.5
    assert gated.probabilities()[20, 20] == pytest.approx(0.9, abs=1e-5)
    assert gated.nearest[20, 20] == pytest.approx(0.3, abs=1e-6)
    # views within the gate of the nearest one still add up
    gated.update(*view(0.5, 0.9), 0.1)
    assert gated.probabilities()[20, 20] > 0.98
    with pytest.raises(ValueError, match="range_gate"):
        OccupancyConfig(range_gate=-1.0)
