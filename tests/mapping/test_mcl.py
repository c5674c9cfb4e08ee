"""Monte Carlo localisation: NCC measurement model, low-variance resampling, clustering,
and the filter on the tiny synthetic world (tracking, global localisation, kidnapping)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from mapping_world import RES, local_view, tiny_world, tour

from omnideep.mapping.mcl import (
    MCLConfig,
    MonteCarloLocalizer,
    effective_sample_size,
    estimate,
    low_variance_resample,
    measurement_model,
    motion_model,
    select_cells,
    uniform_free_poses,
)
from omnideep.mapping.occupancy import GridSpec, OccupancyGrid
from omnideep.sim.odometry import Odometry, OdometryConfig


@pytest.fixture(scope="module")
def world():
    """The tiny world, its map built from perfect views along the tour, the tour, and the
    views (computed once: every filter run below replays them)."""
    spec, free = tiny_world()
    path = tour()
    views = [local_view(spec, free, pose) for pose in path]
    grid = OccupancyGrid(spec)
    for pose, view in zip(path, views, strict=True):
        grid.update(view, pose, RES)
    return spec, free, grid.probabilities(), path, views


def test_measurement_model_is_the_normalised_cross_correlation(world):
    spec, free, occ, path, _ = world
    rng = np.random.default_rng(0)
    points, values = select_cells(local_view(spec, free, path[10]), RES, 64, rng)
    particles = np.array(
        [path[10], path[10] + [0.3, -0.2, 0.4], [2.5, 3.0, -1.0], [-5.0, -5.0, 0.0]]
    )
    weights, rho = measurement_model(
        particles, points, values, occ, spec, sharpness=3.0, outside_free_weight=0.1
    )
    for n, p in enumerate(particles):
        c, s = np.cos(p[2]), np.sin(p[2])
        world_xy = p[:2] + points @ np.array([[c, s], [-s, c]])
        j, i, inside = spec.cell_of(world_xy)
        m = np.where(inside, occ[j, i], 0.5)
        expected = 0.0 if m.std() == 0 else np.corrcoef(m, values)[0, 1]  # eq. 8.5.4
        assert rho[n] == pytest.approx(expected, abs=1e-4)
    assert rho[0] > 0.8 and rho[0] == rho.max()
    assert rho[3] == 0.0  # off the map: a constant expected view
    # ((rho + 1) / 2) ** sharpness, times the penalty off free cells (particle 3 is off the map).
    assert weights[0] == pytest.approx(((rho[0] + 1) / 2) ** 3)
    assert weights[3] == pytest.approx(0.1 * 0.5**3)


def test_select_cells_splits_occupied_and_free():
    local = np.full((20, 20), 0.5)
    local[:5] = 0.9
    local[10:] = 0.05
    points, values = select_cells(local, RES, 40, np.random.default_rng(0))
    assert points.shape == (40, 2)
    assert np.count_nonzero(values > 0.65) == 20 and np.count_nonzero(values < 0.35) == 20
    # Few occupied cells: the rest are free.
    local[:5] = 0.5
    local[0, 0] = 0.9
    _, values = select_cells(local, RES, 40, np.random.default_rng(0))
    assert np.count_nonzero(values > 0.65) == 1 and len(values) == 40


@settings(max_examples=60, deadline=None)
@given(
    weights=st.lists(st.floats(0.0, 10.0), min_size=1, max_size=60).filter(lambda w: sum(w) > 1e-6),
    seed=st.integers(0, 2**31 - 1),
)
def test_low_variance_resampling_keeps_the_expected_count_within_one(weights, seed):
    w = np.asarray(weights)
    idx = low_variance_resample(w, np.random.default_rng(seed))
    counts = np.bincount(idx, minlength=len(w))
    expected = len(w) * w / w.sum()
    assert counts.sum() == len(w)
    assert np.all(np.abs(counts - expected) < 1.0 + 1e-9)
    assert np.all(counts[w == 0] == 0)


def test_low_variance_resampling_rejects_bad_weights():
    with pytest.raises(ValueError, match="finite and >= 0"):
        low_variance_resample(np.array([0.5, -0.1]), np.random.default_rng(0))
    with pytest.raises(ValueError, match="N >= 1"):
        low_variance_resample(np.array([]), np.random.default_rng(0))


def test_effective_sample_size():
    assert effective_sample_size(np.ones(10)) == pytest.approx(10)
    assert effective_sample_size(np.array([0, 0, 3.0])) == pytest.approx(1)


def test_estimate_takes_the_heaviest_cluster():
    rng = np.random.default_rng(0)
    a = np.column_stack(
        [rng.normal(1.0, 0.05, 300), rng.normal(1.0, 0.05, 300), rng.normal(0.5, 0.02, 300)]
    )
    b = np.column_stack(
        [rng.normal(4.0, 0.05, 200), rng.normal(3.0, 0.05, 200), np.full(200, -2.0)]
    )
    spread = uniform_free_poses(np.ones((80, 120), bool), GridSpec(80, 120, RES), 100, rng)
    particles = np.concatenate([a, b, spread])
    est = estimate(particles, np.ones(len(particles)))
    assert np.hypot(*(est.pose[:2] - 1.0)) < 0.05 and est.pose[2] == pytest.approx(0.5, abs=0.02)
    assert 0.5 <= est.fraction <= 0.6 and not est.converged
    # Weights decide, not counts.
    w = np.concatenate([np.ones(300), np.full(200, 10.0), np.ones(100)])
    est = estimate(particles, w)
    assert np.hypot(est.pose[0] - 4.0, est.pose[1] - 3.0) < 0.05 and est.pose[2] == pytest.approx(
        -2.0, abs=0.01
    )
    assert est.converged and est.spread < 0.1


def test_a_followed_cluster_is_kept_until_another_holds_switch_ratio_times_its_weight():
    rng = np.random.default_rng(1)
    a = np.column_stack([rng.normal(1.0, 0.05, 300), rng.normal(1.0, 0.05, 300), np.zeros(300)])
    b = np.column_stack([rng.normal(4.0, 0.05, 300), rng.normal(3.0, 0.05, 300), np.zeros(300)])
    particles = np.concatenate([a, b])
    heavier_b = np.concatenate([np.ones(300), np.full(300, 1.5)])
    # the thesis's rule: the heaviest (b); following a: a, until b holds twice its weight
    assert estimate(particles, heavier_b).pose[0] == pytest.approx(4.0, abs=0.05)
    kept = estimate(particles, heavier_b, previous=np.array([1.02, 0.98]), switch_ratio=2.0)
    assert kept.pose[0] == pytest.approx(1.0, abs=0.05) and kept.fraction == pytest.approx(0.4, abs=0.01)
    much_heavier_b = np.concatenate([np.ones(300), np.full(300, 2.5)])
    moved = estimate(particles, much_heavier_b, previous=np.array([1.02, 0.98]), switch_ratio=2.0)
    assert moved.pose[0] == pytest.approx(4.0, abs=0.05)
    # a followed position where no cluster is falls back to the heaviest
    alone = estimate(particles, heavier_b, previous=np.array([7.0, 7.0]), switch_ratio=2.0)
    assert alone.pose[0] == pytest.approx(4.0, abs=0.05)


def test_the_filter_follows_its_cluster_only_once_converged(world):
    spec, _, occ, path, views = world
    mcl = MonteCarloLocalizer(occ, spec, MCLConfig(num_particles=400), np.random.default_rng(0))
    assert mcl._track is None
    mcl.init_pose(path[0])
    est = mcl.update(np.zeros(3), np.zeros(3), views[0], RES)
    assert est.converged and np.allclose(mcl._track, est.pose)
    mcl.init_global()
    assert mcl._track is None


def test_yaw_mean_is_circular():
    particles = np.array([[1.0, 1.0, np.pi - 0.05], [1.0, 1.0, -np.pi + 0.05]] * 5)
    est = estimate(particles, np.ones(10))
    assert abs(abs(est.pose[2]) - np.pi) < 1e-6


def test_motion_model_follows_the_odometry():
    particles = np.zeros((2000, 3))
    moved = motion_model(
        particles,
        np.zeros(3),
        np.array([1.0, 0.0, 0.0]),
        MCLConfig().motion,
        np.random.default_rng(0),
    )
    assert moved[:, 0].mean() == pytest.approx(1.0, abs=0.01)
    assert 0.0 < moved[:, 0].std() < 0.2
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        motion_model(
            np.zeros(3), np.zeros(3), np.ones(3), MCLConfig().motion, np.random.default_rng(0)
        )


def test_uniform_start_covers_only_free_cells(world):
    spec, free, occ, _, _ = world
    mcl = MonteCarloLocalizer(occ, spec, MCLConfig(num_particles=1500), np.random.default_rng(0))
    j, i, inside = spec.cell_of(mcl.particles[:, :2])
    assert inside.all() and mcl.free[j, i].all()
    assert mcl.particles[:, 2].std() > 1.5  # yaws spread over the circle
    assert not mcl.estimate().converged


def _drive(mcl, path, views, seed, kidnap_at=None):
    """Run the filter along ``path`` (with the local ``views`` seen there) with noisy
    odometry; returns the per-step position errors and convergence flags. With ``kidnap_at``
    the robot is carried from ``path[kidnap_at - 1]`` to ``path[kidnap_at]`` without
    odometry noticing."""
    rng = np.random.default_rng(seed)
    odo = Odometry(OdometryConfig(), path[0])
    prev = odo.estimate.copy()
    errors, converged = [], []
    for k in range(1, len(path)):
        if k == kidnap_at:
            odo = Odometry(OdometryConfig(), path[k])
            odo.estimate = prev.copy()
        curr = odo.update(path[k], rng)
        est = mcl.update(prev, curr, views[k], RES)
        prev = curr
        errors.append(np.hypot(*(est.pose[:2] - path[k][:2])))
        converged.append(est.converged)
    return np.array(errors), np.array(converged)


def test_tracking_from_a_known_start(world):
    spec, _, occ, path, views = world
    mcl = MonteCarloLocalizer(occ, spec, MCLConfig(num_particles=200), np.random.default_rng(1))
    mcl.init_pose(path[0], std_xy=0.1, std_yaw=0.05)
    errors, converged = _drive(mcl, path, views, seed=1)
    assert errors.max() < 0.2 and np.sqrt(np.mean(errors**2)) < 0.08
    # Augmented MCL injects random particles where the likelihood dips (with sharpness 32 a
    # small dip of the correlation is a large one of the weight: a quarter of the particles
    # at times on this tour), and they take weight from the cluster; the flag holds on 0.88
    # of the frames here (1.00 with sharpness 6). That injection is what global convergence
    # and kidnap recovery live on (docs/mapping.md, session 13).
    assert converged[10:].mean() > 0.8


def test_global_localisation_from_a_uniform_start(world):
    """400 particles, ten seeded runs along the 12 m tour: at least eight localise (converged
    within 0.15 m over the last 3 m). The world is nearly symmetric: seeds 1 and 2 first
    settle on the mirrored pose (with uniform injection seed 2 does not), and localise only
    near the tour's end."""
    spec, _, occ, path, views = world
    localised, lost = [], []
    for seed in range(10):
        mcl = MonteCarloLocalizer(
            occ, spec, MCLConfig(num_particles=400), np.random.default_rng(seed)
        )
        errors, converged = _drive(mcl, path, views, seed=100 + seed)
        lost.append(bool(errors[0] > 0.3))
        tail = slice(len(errors) - 60, None)
        localised.append(bool(converged[tail].all() and errors[tail].max() < 0.15))
    assert sum(lost) >= 7, lost  # most start lost (a first estimate can be right by chance)
    assert sum(localised) >= 8, localised


def test_kidnapped_robot_recovers_by_random_injection(world):
    """Tracking from a known start, then carried 1.5 m along the tour unseen by odometry: at
    least four of five seeded runs recover (converged within 0.15 m over the last metre)."""
    spec, _, occ, path, views = world
    steps = np.r_[0:120, 150 : len(path)]  # carried 1.5 m along the tour at step 120
    carried, seen = path[steps], [views[k] for k in steps]
    recovered = []
    for seed in range(5):
        mcl = MonteCarloLocalizer(
            occ, spec, MCLConfig(num_particles=400), np.random.default_rng(seed)
        )
        mcl.init_pose(carried[0])
        errors, converged = _drive(mcl, carried, seen, seed=100 + seed, kidnap_at=120)
        # tracked before: within 0.25 m (0.1-0.21 m over these seeds; 0.05-0.11 m without the
        # views behind the robot, whose cells carry the odometry's drift over 1.5 m: on these
        # perfect synthetic views that costs centimetres, on the model's views in the
        # benchmark it halved the runs lost after convergence, docs/mapping.md)
        assert errors[:118].max() < 0.25
        assert errors[119:125].max() > 0.5  # lost right after the kidnapping
        recovered.append(bool(converged[-20:].all() and errors[-20:].max() < 0.15))
    assert sum(recovered) >= 4, recovered


def test_guided_injection_lands_near_the_robot_more_often_than_uniform(world):
    """After one measurement at the tour's 40th pose, poses injected from 8 candidates each
    (drawn by likelihood) lie within 0.3 m and 0.3 rad of it over 2.5 times as often as
    uniform ones."""
    spec, _, occ, path, views = world
    truth, view = path[40], views[40]

    def near_fraction(candidates: int) -> float:
        cfg = MCLConfig(num_particles=2000, injection_candidates=candidates)
        mcl = MonteCarloLocalizer(occ, spec, cfg, np.random.default_rng(3))
        mcl.init_global()
        mcl.update(np.zeros(3), np.zeros(3), view, RES)  # the first update always measures
        poses = mcl._injected_poses(4000)
        d = np.hypot(*(poses[:, :2] - truth[:2]).T)
        dyaw = np.abs(np.angle(np.exp(1j * (poses[:, 2] - truth[2]))))
        return float(np.mean((d < 0.3) & (dyaw < 0.3)))

    uniform, guided = near_fraction(1), near_fraction(8)
    assert guided > 2.5 * uniform, (uniform, guided)
    with pytest.raises(ValueError, match="injection_candidates"):
        MCLConfig(injection_candidates=0)


def test_without_injection_a_kidnapped_robot_stays_lost(world):
    spec, _, occ, path, views = world
    steps = np.r_[0:120, 150 : len(path)]
    carried, seen = path[steps], [views[k] for k in steps]
    cfg = MCLConfig(num_particles=400, alpha_fast=0.0, alpha_slow=0.0)
    mcl = MonteCarloLocalizer(occ, spec, cfg, np.random.default_rng(0))
    mcl.init_pose(carried[0])
    errors, _ = _drive(mcl, carried, seen, seed=100, kidnap_at=120)
    assert errors[-20:].min() > 0.3


def test_a_dropped_frame_only_predicts(world):
    spec, _, occ, path, views = world
    mcl = MonteCarloLocalizer(occ, spec, MCLConfig(num_particles=100), np.random.default_rng(0))
    mcl.init_pose(path[0])
    before = mcl.weights.copy()
    mcl.update(np.zeros(3), np.array([0.3, 0.0, 0.0]), None, RES)
    assert not mcl.measured and np.array_equal(mcl.weights, before)


def test_config_rejects_bad_values():
    with pytest.raises(ValueError, match="num_particles"):
        MCLConfig(num_particles=0)
    with pytest.raises(ValueError, match="unknown"):
        MCLConfig.from_dict({"particles": 10})
    cfg = MCLConfig.from_dict({"motion": {"alpha1": 0.1}})
    assert cfg.motion.alpha1 == 0.1 and cfg.num_particles == 1500


def test_earlier_views_join_the_measurement_in_the_current_frame(world):
    """With ``history_views``, a measurement matches the current view's cells plus
    ``history_cells`` of each kept earlier view, moved into the current robot frame by the
    odometry (a point at ``p`` in the earlier frame is at ``R(-dyaw) (p - t)`` now)."""
    spec, _, occ, path, views = world
    cfg = MCLConfig(num_particles=50, num_cells=32, history_views=1, history_spacing=0.1, history_cells=16)
    mcl = MonteCarloLocalizer(occ, spec, cfg, np.random.default_rng(0))
    mcl.init_pose(path[0])
    odo_a, odo_b = np.zeros(3), np.array([0.5, 0.2, 0.3])
    mcl.update(odo_a, odo_a, views[0], RES)  # the first update measures and keeps this view
    kept_points, kept_values = mcl._views[0][1:]
    assert len(mcl._last_measurement[0]) == 32 and len(kept_points) == 16
    mcl.update(odo_a, odo_b, views[5], RES)
    points, values = mcl._last_measurement
    assert len(points) == 32 + 16
    c, s = np.cos(-0.3), np.sin(-0.3)
    moved = (kept_points - odo_b[:2]) @ np.array([[c, s], [-s, c]])
    np.testing.assert_allclose(points[32:], moved, atol=1e-9)
    np.testing.assert_array_equal(values[32:], kept_values)
    # the view at b is kept now (0.54 m >= history_spacing) and, history_views being 1, replaces a
    assert len(mcl._views) == 1 and np.array_equal(mcl._views[0][0], odo_b)
    mcl.init_global()
    assert mcl._views == []

