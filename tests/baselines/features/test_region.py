import numpy as np
import pytest
from omnideep.baselines.features.region import (
    FEATURE_GROUPS,
    OmniGeometry,
    feature_names,
    shape_features,
    superpixel_features,
)
from omnideep.baselines.features.stats import region_quantiles
from omnideep.baselines.features.superpixels import (
    broadcast_regions,
    felzenszwalb_superpixels,
    superpixel_majority,
)

NAMES = feature_names()["shape"]


def _two_tone(size: int = 64) -> np.ndarray:
    rgb = np.zeros((size, size, 3), np.uint8)
    rgb[:, : size // 2] = (200, 30, 30)
    rgb[:, size // 2 :] = (30, 30, 200)
    return rgb


def test_felzenszwalb_respects_the_colour_edge_and_skips_invalid_pixels():
    valid = np.ones((64, 64), bool)
    valid[:8] = False
    labels, n = felzenszwalb_superpixels(_two_tone(), valid, sigma=0.5, k=100)
    assert np.all(labels[:8] == -1) and labels[8:].min() == 0 and labels.max() == n - 1
    left, right = set(np.unique(labels[8:, :32])), set(np.unique(labels[8:, 32:]))
    assert left.isdisjoint(right)  # no superpixel crosses the colour edge


def test_superpixel_majority_needs_enough_labelled_pixels():
    labels = np.zeros((10, 10), np.int32)
    labels[:, 5:] = 1
    target = np.full((10, 10), 255, np.uint8)
    target[:, :5] = 2  # superpixel 0 fully labelled clutter
    target[0, 5:] = 0  # superpixel 1: 10 % labelled floor
    y, share = superpixel_majority(labels, 2, target, 3, min_fraction=0.3)
    assert y.tolist() == [2, 255]
    assert share[0] == pytest.approx(1.0)
    painted = broadcast_regions(np.array([7, 9]), labels, fill=-1)
    assert painted[0, 0] == 7 and painted[0, 9] == 9


def test_shape_features_tell_discs_from_squares_and_count_holes():
    yy, xx = np.mgrid[-20:21, -20:21]
    disc = xx**2 + yy**2 <= 400
    square = np.ones((36, 36), bool)
    ring = disc & (xx**2 + yy**2 > 100)
    fd, fs, fr = shape_features(disc), shape_features(square), shape_features(ring)
    circ = NAMES.index("circularity")
    assert fd[circ] > fs[circ]
    assert fs[NAMES.index("rectangularity")] == pytest.approx(1.0)
    assert fd[NAMES.index("eccentricity")] < 0.2
    assert fr[NAMES.index("euler")] == 0 and fd[NAMES.index("euler")] == 1
    l_shape = np.zeros((30, 30), bool)
    l_shape[:, :10] = True
    l_shape[20:, :] = True
    assert shape_features(l_shape)[NAMES.index("solidity")] < 0.85 < fs[NAMES.index("solidity")]
    assert fd[NAMES.index("hu1")] == pytest.approx(shape_features(np.rot90(np.pad(disc, 3)))[NAMES.index("hu1")], rel=1e-6)


def test_region_quantiles_are_per_region():
    v = np.array([1.0, 2.0, 3.0, 4.0, 10.0, 20.0])
    lab = np.array([0, 0, 0, 0, 1, 1])
    q = region_quantiles(v, lab, 2, (0.0, 1.0))
    assert q[0, 0].tolist() == [1.0, 4.0] and q[1, 0].tolist() == [10.0, 20.0]


def test_superpixel_features_columns_and_location():
    size = 64
    geo = OmniGeometry(cx=31.5, cy=31.5, r_min=4.0, r_max=31.0, r_horizon=24.0)
    rgb = np.zeros((size, size, 3), np.uint8)
    rgb[...] = (40, 160, 40)
    yy, xx = np.mgrid[0:size, 0:size]
    rgb[np.hypot(xx - 31.5, yy - 31.5) > 18] = (180, 180, 180)
    labels, n = felzenszwalb_superpixels(rgb)
    x = superpixel_features(rgb, labels, n, geo)
    widths = {g: len(v) for g, v in feature_names().items()}
    assert x.shape == (n, sum(widths[g] for g in FEATURE_GROUPS)) and np.isfinite(x).all()
    inner = labels[32, 32]
    outer = labels[2, 2]
    assert x[inner, 0] < x[outer, 0]  # r_mean
    only = superpixel_features(rgb, labels, n, geo, groups=("location", "texture"))
    assert only.shape == (n, widths["location"] + widths["texture"])
    with pytest.raises(ValueError, match="unknown feature groups"):
        superpixel_features(rgb, labels, n, geo, groups=("colour", "depth"))
