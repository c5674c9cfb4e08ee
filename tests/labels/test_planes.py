"""Iterative RANSAC recovers known planes from noisy synthetic clouds with outliers, and the
classifier labels floor, walls and a box top as the thesis's classes (2.4.2)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from omnideep.classes import IGNORE, LAYOUT, SEMANTIC
from omnideep.labels.planes import PlaneConfig, classify_planes, fit_planes

FLOOR, VERTICAL, CLUTTER = (SEMANTIC.index(n) for n in ("floor", "vertical", "clutter"))
SENSOR = np.array([0.1, 0.0, 0.95])
NOISE = 0.005  # metres


def _grid(rng, n, origin, u, v):
    a, b = rng.random((2, n))
    return np.asarray(origin) + a[:, None] * np.asarray(u) + b[:, None] * np.asarray(v)


def _scene(seed: int = 0, outlier_fraction: float = 0.25):
    """Floor z=0, wall x=3 (normal -x), wall y=1.5 (normal -y), box top z=0.5, with noise and
    uniform outliers. Returns points, per-point true plane id (-1 outlier) and the true planes
    as (normal towards the sensor, offset)."""
    rng = np.random.default_rng(seed)
    parts = [
        _grid(rng, 3000, (0.3, -1.5, 0.0), (2.7, 0, 0), (0, 3.0, 0)),  # floor
        _grid(rng, 1500, (3.0, -1.5, 0.0), (0, 3.0, 0), (0, 0, 1.2)),  # wall ahead
        _grid(rng, 1200, (0.3, 1.5, 0.0), (2.7, 0, 0), (0, 0, 1.2)),  # wall left
        _grid(rng, 500, (1.2, -0.9, 0.5), (0.6, 0, 0), (0, 0.6, 0)),  # box top
    ]
    truth = [
        (np.array([0.0, 0.0, 1.0]), 0.0),
        (np.array([-1.0, 0.0, 0.0]), 3.0),
        (np.array([0.0, -1.0, 0.0]), 1.5),
        (np.array([0.0, 0.0, 1.0]), -0.5),
    ]
    points = np.concatenate(parts)
    points += rng.normal(0.0, NOISE, points.shape)
    label = np.concatenate([np.full(len(p), k) for k, p in enumerate(parts)])
    n_out = int(outlier_fraction / (1 - outlier_fraction) * len(points))
    outliers = rng.uniform((0.3, -1.5, 0.0), (3.0, 1.5, 1.2), (n_out, 3))
    points = np.concatenate([points, outliers])
    label = np.concatenate([label, np.full(n_out, -1)])
    order = rng.permutation(len(points))
    return points[order], label[order], truth


CONFIG = PlaneConfig(distance_threshold=0.02, min_inliers=150, num_hypotheses=300)


@pytest.mark.parametrize("outlier_fraction", [0.2, 0.3])
def test_ransac_recovers_floor_walls_and_box(outlier_fraction):
    points, label, truth = _scene(seed=1, outlier_fraction=outlier_fraction)
    planes = fit_planes(points, CONFIG, viewpoint=SENSOR)
    assert len(planes) == len(truth), [len(p.inliers) for p in planes]
    for k, (normal, offset) in enumerate(truth):
        # the recovered plane holding most of true plane k's points
        votes = [np.sum(label[p.inliers] == k) for p in planes]
        plane = planes[int(np.argmax(votes))]
        angle = math.degrees(math.acos(min(1.0, float(plane.normal @ normal))))
        assert angle < 1.0, (k, plane.normal, normal)
        # offset: the fitted plane passes within 1 cm of the true plane's points (the offset
        # at the robot-frame origin would amplify a sub-degree tilt by the lever arm)
        centre = points[label == k].mean(axis=0)
        centre_on_truth = centre - (centre @ normal + offset) * normal
        assert abs(plane.distance(centre_on_truth[None])[0]) < 0.01, (k, plane.offset, offset)
        assert abs(plane.offset - offset) < 0.03, (k, plane.offset, offset)
        mine = label[plane.inliers] == k
        # inliers: the plane's own points (outliers inside the 2 cm slab and points of the
        # meeting planes at the seams are all a plane can take)
        assert mine.mean() > 0.93, (k, mine.mean())
        assert mine.sum() / np.sum(label == k) > 0.9, (k, mine.sum(), np.sum(label == k))


def test_planes_are_disjoint_and_deterministic():
    points, _, _ = _scene(seed=2)
    a = fit_planes(points, CONFIG, viewpoint=SENSOR)
    b = fit_planes(points, CONFIG, viewpoint=SENSOR)
    everything = np.concatenate([p.inliers for p in a])
    assert len(everything) == len(np.unique(everything))
    assert len(a) == len(b)
    for p, q in zip(a, b, strict=True):
        np.testing.assert_array_equal(p.inliers, q.inliers)
        np.testing.assert_array_equal(p.normal, q.normal)


def test_stops_below_min_inliers():
    rng = np.random.default_rng(0)
    noise_only = rng.uniform(-1, 1, (400, 3))
    assert fit_planes(noise_only, PlaneConfig(distance_threshold=0.01, min_inliers=150)) == []


def test_classify_floor_walls_box_and_layout():
    points, label, _ = _scene(seed=3)
    planes = fit_planes(points, CONFIG, viewpoint=SENSOR)
    out = classify_planes(planes, points, CONFIG, viewpoint=SENSOR)
    expected_semantic = {0: FLOOR, 1: VERTICAL, 2: VERTICAL, 3: CLUTTER}
    expected_layout = {0: "plane-z", 1: "plane-x", 2: "plane-y", 3: "plane-z"}
    for k in range(4):
        mine = label == k
        assert np.mean(out.semantic[mine] == expected_semantic[k]) > 0.9, k
        assert np.mean(out.layout[mine] == LAYOUT.index(expected_layout[k])) > 0.9, k
        assert np.all(out.confidence[mine & (out.semantic != IGNORE)] > 0)
    # outliers off every plane: clutter or unknown, never floor or vertical, no layout
    off = out.plane < 0
    assert np.all(np.isin(out.semantic[off], [CLUTTER, IGNORE]))
    assert np.all(out.layout[off] == IGNORE)
    assert np.all(out.confidence[out.semantic == IGNORE] == 0)


def test_bad_shapes_and_config_fields():
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        fit_planes(np.zeros((10, 2)))
    with pytest.raises(ValueError, match="min_inliers"):
        PlaneConfig(min_inliers=1)
    with pytest.raises(ValueError, match="bogus"):
        PlaneConfig.from_dict({"bogus": 1})
