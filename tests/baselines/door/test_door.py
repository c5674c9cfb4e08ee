import numpy as np
import pytest
from omnideep.baselines.door import DEFAULT_METHOD, METHODS, DoorDetector
from omnideep.baselines.door.detector import floor_run
from omnideep.baselines.door.windows import window_hog_pyramids, window_slices
from omnideep.baselines.features.gradient import hog_pyramid
from omnideep.baselines.interface import load_baseline, save_baseline

from omnideep.data.labelled import LabelledDataset


def test_window_hog_pyramids_equal_hog_pyramid_on_each_cut_out_window():
    gray = np.random.default_rng(0).random((16, 40)) * 255
    feats = window_hog_pyramids(gray, window=8, levels=3)
    assert feats.shape == (40, 9 * 21)
    cols = window_slices(40, 8)
    for j in (0, 3, 39):
        np.testing.assert_allclose(feats[j], hog_pyramid(gray[:, cols[j]], levels=3), atol=1e-9)
    assert cols[0, 0] == 36 and cols[0, 4] == 0  # wraps around the azimuth seam


def test_floor_run_measures_unbroken_floor_from_the_bottom():
    bp = np.zeros((10, 3))
    bp[6:, 0] = 1.0  # 4 floor rows at the bottom
    bp[:, 1] = 1.0  # floor all the way up (an open doorway)
    bp[:8, 2] = 1.0  # floor only above a break
    np.testing.assert_allclose(floor_run(bp), [0.4, 1.0, 0.0])


def test_door_detector_fits_scores_and_round_trips(tiny_labelled_dataset, tmp_path):
    from omnideep.evaluation import Scorer

    assert METHODS[DEFAULT_METHOD] is DoorDetector
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth")
    model = DoorDetector(n_estimators=10, panorama_width=128, window=16)
    model.fit(data)
    scorer = Scorer.for_dataset(data, ["door"])
    frames = [f for f, _ in data]
    for f in frames:
        out = model.predict(f)
        assert out["door"].shape == (128,) and out["door_state"].shape == (128,)
        assert np.all((out["door"] >= 0) & (out["door"] <= 1))
        scorer.update(f, out)
    result = scorer.result()["door"]
    assert result["door_columns"] > 0 and result["ap"] > 0.5  # training frames: well above chance
    model2, _ = load_baseline(save_baseline(model, tmp_path / "door.skops"), METHODS)
    np.testing.assert_allclose(model2.predict(frames[0])["door"], model.predict(frames[0])["door"])


def test_door_detector_rejects_bad_windows():
    with pytest.raises(ValueError, match="multiple of 4"):
        DoorDetector(window=10)
