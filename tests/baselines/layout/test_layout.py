import math

import numpy as np
import pytest
from omnideep.baselines.interface import load_baseline, save_baseline
from omnideep.baselines.layout import DEFAULT_METHOD, METHODS, LayoutForest
from omnideep.baselines.layout.orientation import (
    BirdsEye,
    dominant_directions,
    fill_circular,
    radial_extension,
    segment_classes,
)

from omnideep.classes import IGNORE
from omnideep.data.labelled import LabelledDataset

CAMERA = {"model": "unified", "width": 256, "height": 256, "cx": 127.5, "cy": 127.5, "fx": 81.7668, "fy": 81.7668,
          "xi": 0.85, "k1": 0.0, "k2": 0.0, "r_min": 21.7, "r_max": 126.0}


def test_dominant_directions_find_the_orthogonal_pair_and_reject_oblique_segments():
    # Bird's-eye segments (col0, row0, col1, row1): a rotated Manhattan pair at 20 degrees plus one at 65.
    def seg(angle_deg, length=30.0, c=64.0, r=64.0):
        a = math.radians(angle_deg)
        return [c, r, c + length * math.cos(a), r + length * math.sin(a)]

    segs = np.array([seg(20), seg(20, 20), seg(110), seg(110, 25), seg(200, 15), seg(65, 10)])
    alpha, inliers = dominant_directions(segs, tolerance_deg=3)
    assert inliers.tolist() == [True, True, True, True, True, False]
    folded = math.degrees(alpha) % 90
    assert min(abs(folded - 20), abs(folded - 70)) < 1.0  # 20 deg in image axes = 70 deg in robot axes, same pair


def test_segment_classes_follow_the_wall_normal_in_the_robot_frame():
    # A row-parallel segment in the bird's-eye view runs left-right (robot y): the wall faces
    # the robot's x axis (plane-x); a column-parallel one runs forward (robot x): plane-y.
    segs = np.array([[10.0, 5.0, 50.0, 5.0], [5.0, 10.0, 5.0, 50.0]])
    assert segment_classes(segs, 0.0).tolist() == [0, 1]


def test_radial_extension_keeps_the_nearest_wall_and_fill_wraps_around():
    be = BirdsEye(CAMERA, 1.1, size=(64, 64), resolution=0.1)
    # Wall ahead (rows small = forward): a near plane-x segment and a far plane-y one at the same azimuths.
    segs = np.array([[24.0, 20.0, 40.0, 20.0], [24.0, 5.0, 40.0, 5.0]])
    out = radial_extension(segs, np.array([0, 1]), be, bins=36)
    ahead = out[18]  # azimuth 0 is bin 18 of 36
    assert ahead == 0 and (out == 1).sum() == 0
    filled = fill_circular(np.array([-1, 1, -1, -1, -1, 0, -1, -1]))
    assert filled.tolist() == [1, 1, 1, 1, 0, 0, 0, 1]  # bin 0 is nearer bin 1 than bin 5 (wraps)


@pytest.fixture(scope="module")
def fitted(tiny_labelled_dataset):
    model = LayoutForest(n_estimators=10)
    model.fit(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=6))
    return model


def test_layout_cascade_fits_and_predicts_three_orientations(fitted, tiny_labelled_dataset, tmp_path):
    assert METHODS[DEFAULT_METHOD] is LayoutForest
    frame, targets = next(iter(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)))
    out = fitted.predict(frame)
    known = targets.layout != IGNORE
    assert out["layout"].shape == frame.omni_valid.shape and out["layout_prob"].shape[0] == 3
    assert (out["layout"][known] == targets.layout[known]).mean() > 0.7  # a training frame
    assert {"lines", "boundary", "hog", "floor"} <= set(fitted.group_importance)
    model2, _ = load_baseline(save_baseline(fitted, tmp_path / "layout.skops"), METHODS)
    np.testing.assert_array_equal(model2.predict(frame)["layout"], out["layout"])


def test_layout_ablation_without_orientation_groups(tiny_labelled_dataset):
    model = LayoutForest(n_estimators=5, groups=["location", "colour"], importance=False)
    model.fit(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=4))
    assert model.forest.n_features_in_ == 6 + 48 + 1  # location + colour + P(plane-z)
    with pytest.raises(ValueError, match="unknown feature groups"):
        LayoutForest(groups=["lines", "depth"])


def test_layout_figure_uses_the_layout_targets(fitted, tiny_labelled_dataset, tmp_path):
    from omnideep.baselines.semantic.figure import semantic_figure

    frames = [f for f, _ in LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)]
    assert semantic_figure(fitted, frames, tmp_path / "layout.jpg").read_bytes()[:2] == b"\xff\xd8"
