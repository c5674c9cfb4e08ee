from pathlib import Path

import numpy as np
import pytest
import torch
from omnideep.baselines.interface import load_baseline, save_baseline
from omnideep.baselines.place import METHODS, PlaceCnnFeatures
from omnideep.baselines.place.cnn_features import CnnFeature
from omnideep.baselines.place.protocol import holdout_protocol
from omnideep.baselines.place.tables import protocol_tables
from omnideep.models.perception import PerceptionNet

import omnideep
from omnideep.data.labelled import LabelledDataset

pytestmark = pytest.mark.usefixtures("one_torch_thread")

SIZE = 64
CENTRE = ((SIZE - 1) / 2, (SIZE - 1) / 2)
SHIPPED = Path(omnideep.__file__).parent / "assets" / "perception-small.ckpt"  # the shipped model


def _camera(size: int = SIZE) -> dict:
    s = size / 256
    return {"model": "unified", "width": size, "height": size, "cx": (size - 1) / 2, "cy": (size - 1) / 2,
            "fx": 81.7668 * s, "fy": 81.7668 * s, "xi": 0.85, "k1": 0.0, "k2": 0.0, "r_min": 21.736 * s, "r_max": 126.0 * s}


def _checkpoint(path: Path, camera: dict) -> Path:
    """A checkpoint-like file of a tiny untrained network (what PerceptionModule writes)."""
    torch.manual_seed(0)
    net = PerceptionNet(camera=camera, width=4, panorama_height=16, panorama_width=64, tasks=["place"], fuzzy=False)
    torch.save({"state_dict": {f"net.{k}": v for k, v in net.state_dict().items()}, "net_config": net.config}, path)
    return path




def test_pooled_cnn_features_are_unchanged_by_a_90_degree_turn(tmp_path):
    feature = CnnFeature(_checkpoint(tmp_path / "net.ckpt", _camera()))
    rgb = np.random.default_rng(0).integers(0, 255, (SIZE, SIZE, 3), dtype=np.uint8)
    valid = np.ones((SIZE, SIZE), bool)
    a, b = feature.transform_batch([(rgb, valid), (np.ascontiguousarray(np.rot90(rgb)), valid)])
    other = feature.transform(np.random.default_rng(1).integers(0, 255, (SIZE, SIZE, 3), dtype=np.uint8), valid)
    assert a.shape == (feature.dim,) == (2 * feature.net.encoder.channels[-1],)
    np.testing.assert_allclose(a, b, rtol=1e-4, atol=1e-5)
    assert np.abs(a - other).max() > 1e-3
    with pytest.raises(ValueError, match="images"):
        feature.transform(np.zeros((SIZE + 8, SIZE + 8, 3), np.uint8), np.ones((SIZE + 8, SIZE + 8), bool))


def test_cnn_features_need_an_existing_checkpoint(tmp_path):
    with pytest.raises(ValueError, match="checkpoint=PATH"):
        PlaceCnnFeatures()
    with pytest.raises(FileNotFoundError, match="missing.ckpt"):
        CnnFeature(tmp_path / "missing.ckpt")
    with pytest.raises(ValueError, match="unknown place classifier"):
        PlaceCnnFeatures(checkpoint="x.ckpt", classifier="knn")


@pytest.mark.parametrize("classifier", ["linear", "rbf", "random_forest"])
def test_cnn_feature_classifiers_separate_two_place_looks_under_the_protocol(tmp_path, classifier, two_texture_images):
    ckpt = str(_checkpoint(tmp_path / "net.ckpt", _camera()))
    images, labels = two_texture_images(SIZE, 6)
    make = lambda: PlaceCnnFeatures(checkpoint=ckpt, classifier=classifier, n_estimators=20)  # noqa: E731
    result = holdout_protocol(images, labels, make, CENTRE, repeats=1)
    assert result["overall"] == 1.0 and set(result["per_class"]) == {"room", "doorway"}


def test_protocol_tables_score_learned_features_and_forests(tmp_path, two_texture_images):
    feature = CnnFeature(_checkpoint(tmp_path / "net.ckpt", _camera()))
    images, labels = two_texture_images(SIZE, 4)
    out = protocol_tables(images, labels, CENTRE, features=("colour_rgb",), repeats=1,
                          learned={"cnn": feature.transform_batch}, forest=True)
    res = out["results"]
    assert set(res) == {"colour_rgb:exp_chi2", "colour_rgb:linear", "colour_rgb:random_forest",
                        "cnn:rbf", "cnn:linear", "cnn:random_forest"}
    assert res["cnn:rbf"]["overall"] == 1.0 and "cnn" in out["feature_s_per_image"]


def test_cnn_place_method_round_trips_on_the_dataset_camera(tiny_labelled_dataset, tmp_path):
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth")
    ckpt = _checkpoint(tmp_path / "net.ckpt", _camera())  # trained on another camera: the warp is rebuilt
    model = METHODS["cnn_features_svm"](checkpoint=str(ckpt), classifier="rbf", augment=False)
    model.fit(data)
    model2, _ = load_baseline(save_baseline(model, tmp_path / "cnn.skops"), METHODS)
    assert model2.config() == model.config()
    for frame, _ in list(data)[::4]:
        a, b = model.predict(frame)["place"], model2.predict(frame)["place"]
        assert a.shape == () and int(a) == int(b)


def test_shipped_checkpoint_gives_pooled_features(tiny_labelled_dataset):
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth")
    frame, _ = next(iter(data))
    feature = CnnFeature(SHIPPED, camera=data.manifest["camera"])
    x = feature.transform(np.asarray(frame.omni_rgb), np.asarray(frame.omni_valid, bool))
    assert x.shape == (feature.dim,) and np.isfinite(x).all() and x.std() > 0
