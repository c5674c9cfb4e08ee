import numpy as np
import pytest
from omnideep.baselines.features.region import OmniGeometry, superpixel_features
from omnideep.baselines.features.superpixels import felzenszwalb_superpixels, superpixel_majority
from omnideep.baselines.interface import load_baseline, save_baseline
from omnideep.baselines.semantic import DEFAULT_METHOD, METHODS, SemanticForest
from omnideep.baselines.semantic.importance import oob_group_importance

from omnideep.classes import IGNORE
from omnideep.data.labelled import LabelledDataset


def _texture_image(seed: int, size: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """Left half fine stripes (class 0), right half smooth noise-free grey (class 1)."""
    rng = np.random.default_rng(seed)
    rgb = np.full((size, size, 3), 128, np.uint8)
    stripes = ((np.arange(size // 2) // 2) % 2 * 120 + 60).astype(np.uint8)
    rgb[:, : size // 2] = stripes[None, :, None]
    rgb[:, size // 2 :] += rng.integers(0, 3, (size, size // 2, 1), dtype=np.uint8)
    target = np.zeros((size, size), np.uint8)
    target[:, size // 2 :] = 1
    return rgb, target


def test_random_forest_on_superpixel_features_separates_two_textures():
    from sklearn.ensemble import RandomForestClassifier

    geo = OmniGeometry(47.5, 47.5, 0.0, 48.0, 40.0)
    xs, ys = [], []
    for seed in range(4):
        rgb, target = _texture_image(seed)
        labels, n = felzenszwalb_superpixels(rgb, k=100)
        x = superpixel_features(rgb, labels, n, geo, groups=("intensity", "texture"))
        y, _ = superpixel_majority(labels, n, target, 2)
        xs.append(x[y != IGNORE])
        ys.append(y[y != IGNORE])
    forest = RandomForestClassifier(n_estimators=20, max_features=4, random_state=0).fit(np.concatenate(xs[:3]), np.concatenate(ys[:3]))
    assert set(np.concatenate(ys[:3]).tolist()) == {0, 1}
    assert (forest.predict(xs[3]) == ys[3]).mean() == 1.0


def test_oob_group_importance_ranks_the_informative_group_first():
    from sklearn.ensemble import RandomForestClassifier

    rng = np.random.default_rng(0)
    y = rng.integers(0, 2, 600)
    x = np.column_stack([y + rng.normal(0, 0.3, 600), rng.normal(0, 1, (600, 3))])
    forest = RandomForestClassifier(n_estimators=30, max_features=2, random_state=0).fit(x, y)
    imp = oob_group_importance(forest, x, y, {"signal": [0], "noise": [1, 2, 3]})
    assert imp["signal"] > 0.2 > abs(imp["noise"])


@pytest.fixture(scope="module")
def fitted(tiny_labelled_dataset):
    model = SemanticForest(n_estimators=15, seed=0)
    model.fit(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=6))
    return model


def test_semantic_forest_fits_ground_truth_and_predicts_posteriors(fitted, tiny_labelled_dataset):
    assert DEFAULT_METHOD == "superpixel_rf" and METHODS[DEFAULT_METHOD] is SemanticForest
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=6)
    frame, targets = next(iter(data))
    out = fitted.predict(frame)
    valid = frame.omni_valid
    assert out["semantic"].shape == valid.shape and out["semantic"].dtype == np.uint8
    assert out["semantic_prob"].shape == (3,) + valid.shape
    np.testing.assert_allclose(out["semantic_prob"][:, valid].sum(axis=0), 1.0, atol=1e-5)
    assert np.all(out["semantic"][~valid] == IGNORE)
    known = targets.semantic != IGNORE
    assert (out["semantic"][known] == targets.semantic[known]).mean() > 0.8  # seen in training
    assert set(fitted.group_importance) == {"location", "colour", "intensity", "shape", "texture"}
    assert 0.5 < fitted.oob_accuracy <= 1.0


def test_semantic_forest_save_load_round_trip_predicts_the_same(fitted, tiny_labelled_dataset, tmp_path):
    path = save_baseline(fitted, tmp_path / "semantic.skops", data={"split": "tiny"})
    model, data_info = load_baseline(path, METHODS)
    assert data_info == {"split": "tiny"} and model.config() == fitted.config()
    frame, _ = next(iter(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)))
    a, b = fitted.predict(frame), model.predict(frame)
    np.testing.assert_array_equal(a["semantic"], b["semantic"])
    np.testing.assert_allclose(a["semantic_prob"], b["semantic_prob"])


def test_semantic_forest_trains_from_self_supervised_rangecam_labels(tiny_labelled_dataset):
    model = SemanticForest(n_estimators=5, importance=False)
    model.fit(LabelledDataset(tiny_labelled_dataset, "rangecam"))
    assert model.forest is not None and set(model.forest.classes_.tolist()) <= {0, 1, 2}
    assert 0 in model.forest.classes_  # the range camera sees the floor in front of the robot


def test_semantic_forest_rejects_bad_config_and_predict_before_fit(tiny_labelled_dataset):
    with pytest.raises(ValueError, match="unknown feature groups"):
        SemanticForest(groups=["colour", "depth"])
    frame, _ = next(iter(LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)))
    with pytest.raises(RuntimeError, match="before fit"):
        SemanticForest().predict(frame)


def test_semantic_forest_moves_to_another_camera(fitted, tiny_labelled_dataset):
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)
    frame, _ = next(iter(data))
    manifest = {"camera": {**data.manifest["camera"], "width": 128, "height": 128, "cx": 63.5, "cy": 63.5,
                           "fx": data.manifest["camera"]["fx"] / 2, "fy": data.manifest["camera"]["fy"] / 2,
                           "r_min": data.manifest["camera"]["r_min"] / 2, "r_max": data.manifest["camera"]["r_max"] / 2}}
    import copy

    moved = copy.deepcopy(fitted)
    moved.use_camera(manifest)
    with pytest.raises(ValueError, match="does not match the model's camera"):
        moved.predict(frame)
    small = copy.deepcopy(frame)
    small.omni_rgb = frame.omni_rgb[::2, ::2].copy()
    small.omni_valid = frame.omni_valid[::2, ::2].copy()
    out = moved.predict(small)
    assert out["semantic"].shape == (128, 128)


def test_semantic_figure_writes_an_image(fitted, tiny_labelled_dataset, tmp_path):
    from omnideep.baselines.semantic.figure import overlay, semantic_figure

    frames = [f for f, _ in LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=1)]
    path = semantic_figure(fitted, frames, tmp_path / "fig.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    blended = overlay(np.zeros((2, 2, 3), np.uint8), np.array([[0, 1], [2, IGNORE]], np.uint8), np.ones((2, 2)))
    np.testing.assert_allclose(blended[0, 0], [0.1, 0.8, 0.1])
    np.testing.assert_allclose(blended[1, 1], [0.0, 0.0, 0.0])  # unlabelled: the image itself
