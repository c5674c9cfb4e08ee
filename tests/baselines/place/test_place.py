import numpy as np
import pytest
from omnideep.baselines.interface import load_baseline, save_baseline
from omnideep.baselines.place import DEFAULT_METHOD, METHODS, PlaceEnsemble, PlaceSVM
from omnideep.baselines.place.augment import augment_omni, rotate_omni
from omnideep.baselines.place.ensemble import kernel_weights, vote
from omnideep.baselines.place.protocol import balanced_subset, holdout_protocol

from omnideep.data.labelled import LabelledDataset

SIZE = 48
CENTRE = ((SIZE - 1) / 2, (SIZE - 1) / 2)




def test_augmentation_makes_six_images_and_rotation_by_90_matches_rot90():
    img = np.random.default_rng(0).integers(0, 255, (SIZE, SIZE, 3), dtype=np.uint8)
    out = augment_omni(img, np.ones((SIZE, SIZE), bool), CENTRE)
    assert len(out) == 6
    np.testing.assert_array_equal(rotate_omni(img, 90.0, CENTRE)[2:-2, 2:-2], np.rot90(img)[2:-2, 2:-2])


def test_balanced_subset_has_equal_class_counts():
    labels = np.array([0] * 10 + [1] * 3 + [3] * 5)
    idx = balanced_subset(labels, seed=0)
    assert np.bincount(labels[idx]).tolist() == [3, 3, 0, 3]


@pytest.mark.parametrize("feature,kernel", [("lbp_riu", "rbf"), ("colour_rgb", "exp_chi2"), ("colour_hsv", "intersection"), ("lbp_hf", "linear")])
def test_single_feature_svm_separates_two_place_looks_under_the_protocol(feature, kernel, two_texture_images):
    images, labels = two_texture_images(SIZE)
    result = holdout_protocol(images, labels, lambda: PlaceSVM(feature=feature, kernel=kernel), CENTRE, repeats=2)
    assert result["overall"] == 1.0 and set(result["per_class"]) == {"room", "doorway"}
    assert result["num_images"] == 16


def test_votes_and_kernel_weights_follow_the_thesis_formulas():
    s1 = np.array([[3.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    s2 = np.array([[0.0, 2.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    s3 = np.array([[0.0, 2.5, 0.0, 0.0], [0.0, 0.0, 5.0, 0.0]])
    assert vote([s1, s2, s3], "majority").tolist() == [1, 1]
    assert vote([s1, s2, s3], "weighted_majority", np.array([0.8, 0.1, 0.1])).tolist() == [0, 1]
    assert vote([s1, s2, s3], "median").tolist() == [1, 1]
    acc = np.array([0.9, 0.8, 0.6])
    np.testing.assert_allclose(kernel_weights(acc, "6.6.15"), acc / 2.3)
    np.testing.assert_allclose(kernel_weights(acc, "6.6.16"), [0.3 / 0.5, 0.2 / 0.5, 0.0])
    np.testing.assert_allclose(kernel_weights(acc, "6.6.17"), (acc / 0.8) ** 4)


@pytest.mark.parametrize("combination", ["majority", "kernel_6.6.15"])
def test_ensembles_combine_members(combination, two_texture_images):
    images, labels = two_texture_images(SIZE)
    make = lambda: PlaceEnsemble(members=["lbp_riu:rbf", "colour_rgb:exp_chi2"], combination=combination, augment=False, folds=2)  # noqa: E731
    assert holdout_protocol(images, labels, make, CENTRE, repeats=1)["overall"] == 1.0


def test_place_methods_save_load_round_trip(tiny_labelled_dataset, tmp_path):
    assert DEFAULT_METHOD in METHODS
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth")
    frames = [f for f, _ in data]
    for name in ("lbp_rbf", "weighted_majority"):
        cls = METHODS[name]
        settings = {"augment": False} if name == "lbp_rbf" else {"augment": False, "members": ["lbp_riu:rbf", "colour_hsv:exp_chi2"], "folds": 2}
        model = cls(**settings)
        model.fit(data)
        model2, _ = load_baseline(save_baseline(model, tmp_path / f"{name}.skops"), METHODS)
        assert model2.method == name
        for f in frames[::5]:
            a, b = model.predict(f)["place"], model2.predict(f)["place"]
            assert a.shape == () and int(a) == int(b) and int(a) in (0, 2)


def test_place_svm_rejects_histogram_kernels_on_gist():
    with pytest.raises(ValueError, match="histogram feature"):
        PlaceSVM(feature="gist", kernel="chi2")
    with pytest.raises(ValueError, match="unknown place feature"):
        PlaceSVM(feature="sift")


def test_protocol_tables_score_every_configuration(two_texture_images):
    from omnideep.baselines.place.tables import protocol_tables

    images, labels = two_texture_images(SIZE, 6)
    out = protocol_tables(images, labels, CENTRE, features=("lbp_riu", "colour_rgb"), repeats=1, num_words=10)
    res = out["results"]
    assert set(res) == {"lbp_riu:rbf", "lbp_riu:linear", "colour_rgb:exp_chi2", "colour_rgb:linear"}
    assert res["colour_rgb:exp_chi2"]["overall"] == 1.0


def _layout_images(n_per_class: int = 6, size: int = 77, seed: int = 0):
    """Class 1 (corridor): stripes; class 3 (open space): scattered discs; random colours in both."""
    rng = np.random.default_rng(seed)
    vv, uu = np.mgrid[:size, :size]
    images, labels = [], []
    for k in range(2 * n_per_class):
        c0, c1 = rng.integers(0, 255, (2, 3))
        if k % 2 == 0:
            on = (uu // int(rng.integers(2, 5))) % 2 == 0
        else:
            on = np.zeros((size, size), bool)
            for _ in range(30):
                v, u, r = rng.integers(0, size, 2).tolist() + [int(rng.integers(2, 6))]
                on |= (vv - v) ** 2 + (uu - u) ** 2 <= r * r
        images.append((np.where(on[..., None], c0, c1).astype(np.uint8), np.ones((size, size), bool)))
        labels.append(1 if k % 2 == 0 else 3)
    return images, np.array(labels)


def test_ssim_bag_of_words_separates_layouts_whatever_their_colours():
    images, labels = _layout_images()
    make = lambda: PlaceSVM(feature="ssim_bow", kernel="rbf", num_words=8, augment=False)  # noqa: E731
    result = holdout_protocol(images, labels, make, (38.0, 38.0), repeats=2)
    assert result["overall"] == 1.0 and set(result["per_class"]) == {"corridor", "open_space"}
    assert METHODS["ssim_rbf"]().feature_name == "ssim_bow"
