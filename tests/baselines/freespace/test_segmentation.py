"""Seed-based and unsupervised segmentations, line features and the sonar features."""

import cv2
import numpy as np
import pytest
from omnideep.baselines.freespace.lines import LINE_FEATURES, line_features, line_segments
from omnideep.baselines.freespace.omniview import omni_view
from omnideep.baselines.freespace.segmentation import (
    colour_gradient,
    confident_seeds,
    graph_segmentation,
    region_growing_membership,
    watershed_segmentation,
)
from omnideep.baselines.freespace.sonar import sonar_features

from omnideep.sim.simulator import RigConfig


def halves(seed=0):
    """Left half floor-coloured, right half wall-coloured, slight noise; previous-frame
    probabilities that are confident on a few pixels of each half only."""
    rng = np.random.default_rng(seed)
    img = np.zeros((48, 48, 3), np.int64)
    img[:, :24] = (150, 120, 90)
    img[:, 24:] = (60, 90, 200)
    img = np.clip(img + rng.integers(-3, 4, img.shape), 0, 255).astype(np.uint8)
    prob = np.full((48, 48), 0.5, np.float32)
    prob[20:28, 4:10] = 0.95
    prob[20:28, 38:44] = 0.05
    return img, prob, np.ones((48, 48), bool)


def test_watershed_regions_take_their_seed_class():
    img, prob, valid = halves()
    seeds = confident_seeds(prob, valid)
    regions, floor = watershed_segmentation(colour_gradient(img), seeds, valid, np.random.default_rng(0), seeds_per_class=5)
    assert (regions > 0).all()
    assert (floor[:, :22] == 1).mean() > 0.95 and (floor[:, 26:] == 0).mean() > 0.95


def test_region_growing_membership_stays_in_the_seed_colour():
    img, prob, valid = halves()
    seeds = confident_seeds(prob, valid)
    mu = region_growing_membership(img, seeds.floor, valid, np.random.default_rng(0), repetitions=5, tolerance=12)
    assert mu[:, :23].mean() > 0.95 and mu[:, 25:].max() == 0.0
    assert mu.max() <= 1.0
    none = region_growing_membership(img, np.zeros_like(valid), valid, np.random.default_rng(0))
    assert none.max() == 0.0


def test_region_growing_membership_weights_fragmented_classes_up():
    """Eq. 2.3.4: each of two separate same-coloured blobs is reached by about half of the
    growings, but the union / mean size ratio (2) restores full membership."""
    img = np.zeros((40, 40, 3), np.uint8)
    img[5:15, 5:15] = 200
    img[25:35, 25:35] = 200
    seeds = np.zeros((40, 40), bool)
    seeds[8:12, 8:12] = seeds[28:32, 28:32] = True
    mu = region_growing_membership(img, seeds, np.ones((40, 40), bool), np.random.default_rng(3), repetitions=16, tolerance=5)
    assert mu[5:15, 5:15].min() > 0.6 and mu[25:35, 25:35].min() > 0.6
    assert mu[0, 39] == 0


def test_graph_regions_inherit_the_previous_floor_probability():
    img, prob, valid = halves()
    seeds = confident_seeds(prob, valid)
    regions, floor = graph_segmentation(img, seeds, valid, scale=200)
    assert len(np.unique(regions)) >= 2
    assert floor[:, :20].mean() > floor[:, 28:].mean() + 0.3


def test_radial_lines_are_vertical_and_tangential_lines_horizontal():
    img = np.zeros((128, 128, 3), np.uint8)
    cx = cy = 63.5
    cv2.line(img, (64, 40), (64, 10), (255, 255, 255), 2)  # radial, above the centre
    cv2.line(img, (80, 100), (110, 100), (255, 255, 255), 2)  # horizontal at the lower right... mixed
    cv2.line(img, (50, 110), (78, 110), (255, 255, 255), 2)  # tangential, below the centre
    valid = np.ones((128, 128), bool)
    segs = line_segments(img, valid, cx, cy)
    assert len(segs.vertical) >= 1 and len(segs.horizontal) >= 1
    for u0, _, u1, _ in segs.vertical:
        assert abs(u0 - 64) < 4 and abs(u1 - 64) < 4
    yy, xx = np.mgrid[:128, :128]
    radius = np.hypot(xx - cx, yy - cy)
    feats = line_features(segs, radius, cx, cy)
    assert feats.shape == (128, 128, len(LINE_FEATURES))
    # Straight below the centre: behind the tangential line (row 110) but not in front of it.
    assert feats[120, 64, 0] == 1 and feats[100, 64, 0] == 0 and feats[100, 64, 1] == 1
    # Above the centre along the radial line: behind its inner end, at zero distance.
    assert feats[5, 64, 2] == 1 and feats[5, 64, 3] < 1 and feats[45, 64, 2] == 0
    # To the left nothing: far from any vertical line.
    assert feats[64, 5, 3] > 20


def test_sonar_features_front_and_behind_the_reading():
    rig = RigConfig()
    view = omni_view(rig.omni_camera, rig.camera_height)
    feats = sonar_features(np.full(16, 1.5), view, max_range=5.0)
    below = np.isfinite(view.ground_distance)
    near = below & (view.ground_distance < 0.9)
    far = below & (view.ground_distance > 2.5)
    assert feats[..., 1][near].mean() < 0.05 and feats[..., 1][far].mean() > 0.95
    assert (feats[..., 0][below] == 3).all()  # 1.5 m of 5 m in 10 bins
    assert (feats[..., 1][view.above_horizon] == 1).all()
    with pytest.raises(ValueError, match=r"\(16,\)"):
        sonar_features(np.ones(8), view)
