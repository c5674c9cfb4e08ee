"""Every free-space method on the tiny dataset: fit, run along sequences, save/load round trip."""

import numpy as np
import pytest
from omnideep.baselines.freespace import DEFAULT_METHOD, METHODS
from omnideep.baselines.freespace.online import (
    CANDIDATES,
    OnlineSelection,
    segment_candidate,
    selection_error,
    split_by_azimuth,
)
from omnideep.baselines.interface import load_baseline, save_baseline
from omnideep.baselines.uncertainty.fuzzy import CLASSIFIERS, FuzzyFreespace

from omnideep.data.labelled import LabelledDataset

SMALL = {"watershed_seeds": 20, "region_repetitions": 4, "pixels_per_frame": 500}


@pytest.fixture(scope="module")
def tiny(tiny_labelled_dataset):
    return LabelledDataset(tiny_labelled_dataset, "groundtruth")


@pytest.fixture(scope="module")
def fitted(tiny):
    model = METHODS["stacked"](**SMALL)
    model.fit(tiny)
    return model


@pytest.fixture(scope="module")
def frames(tiny):
    return [f for f, _ in next(tiny.sequences())]


def test_methods_and_default():
    assert set(METHODS) == {"backprojection", "watershed", "region_growing", "graph", "sonar", "stacked", "bks",
                            "median", "majority", "online", "fuzzy"}
    assert DEFAULT_METHOD == "stacked"


def _state_for(cls, fitted, tiny):
    if cls is OnlineSelection:
        m = cls()
        m.fit(tiny)
        return m
    m = cls(**SMALL)
    m.set_state(fitted.get_state())
    return m


@pytest.mark.parametrize("method", sorted(METHODS))
def test_save_load_round_trip_gives_the_same_predictions(method, fitted, tiny, frames, tmp_path):
    model = _state_for(METHODS[method], fitted, tiny)
    path = save_baseline(model, tmp_path / f"{method}.skops", data={"split": "tiny"})
    loaded, data = load_baseline(path, METHODS)
    assert type(loaded) is type(model) and data == {"split": "tiny"}
    model.reset()
    loaded.reset()
    for frame in frames[:2]:  # state carries over from frame to frame in both
        a, b = model.predict(frame), loaded.predict(frame)
        assert set(a) == set(b)
        for key in a:
            np.testing.assert_array_equal(a[key], b[key], err_msg=f"{method}: {key}")
    fs = a["freespace"]
    assert fs.shape == frames[0].omni_rgb.shape[:2] and fs.dtype == np.uint8 and set(np.unique(fs)) <= {0, 1}


def test_ensemble_seeds_carry_over_and_reset_clears_them(fitted, frames):
    fitted.reset()
    assert fitted.ensemble.seeds is None
    fitted.predict(frames[0])
    assert fitted.ensemble.seeds is not None and fitted.ensemble.seeds.floor.any()
    assert len(fitted.ensemble.memories["obstacle_hs"]) >= 1
    fitted.reset()
    assert fitted.ensemble.seeds is None


def test_ensemble_beats_chance_on_the_tiny_frames(fitted, frames):
    fitted.reset()
    errors = []
    for frame in frames:
        pred = fitted.predict(frame)["freespace"]
        gt = (frame.omni_semantic == 0)
        on = frame.omni_valid & (frame.omni_semantic < 3)
        errors.append(np.mean(pred[on] != gt[on]))
    floor_share = np.mean([(f.omni_semantic[f.omni_valid] == 0).mean() for f in frames])
    assert np.mean(errors) < min(floor_share, 1 - floor_share) - 0.05


@pytest.mark.parametrize("classifier", CLASSIFIERS)
def test_fuzzy_outputs_conflict_and_ignorance(classifier, fitted, frames):
    model = FuzzyFreespace(classifier=classifier, **SMALL)
    model.set_state(fitted.get_state())
    model.reset()
    out = model.predict(frames[0])
    for key in ("freespace", "freespace_prob", "conflict", "ignorance", "preference"):
        assert out[key].shape == frames[0].omni_rgb.shape[:2]
    valid = frames[0].omni_valid
    assert out["conflict"][valid].min() >= 0 and out["ignorance"][valid].max() <= 1
    if classifier in ("watershed", "graph"):
        regions = model.last.watershed_regions if classifier == "watershed" else model.last.graph_regions
        r = regions[valid]
        # One decision and one ignorance per region.
        for rid in np.unique(r)[:20]:
            assert np.unique(out["ignorance"][valid][r == rid]).size == 1
    with pytest.raises(ValueError, match="unknown classifier"):
        FuzzyFreespace(classifier="nope")


def test_selection_error_weighs_false_positives_twice():
    labels = np.array([1, 1, 0, 0])
    mask = np.ones(4, bool)
    assert selection_error(np.array([True, True, True, False]), labels, mask) == pytest.approx(2 * 0.5 / 3)
    assert selection_error(np.array([True, False, False, False]), labels, mask) == pytest.approx(0.5 / 3)


def test_split_by_azimuth_halves_the_labelled_pixels_across_the_wrap():
    az = np.array([3.0, 3.1, -3.1, -3.0, 0.0])
    labelled = np.array([True, True, True, True, False])
    a, b = split_by_azimuth(labelled, az)
    assert a.sum() == 2 and b.sum() == 2 and not (a & b).any() and not a[4] and not b[4]
    assert set(np.flatnonzero(a)) in ({0, 1}, {2, 3})


def _two_colour_context():
    from omnideep.baselines.freespace.histogram import colour_bins, colour_histogram
    from omnideep.baselines.freespace.segmentation import colour_gradient

    rng = np.random.default_rng(0)
    img = np.zeros((40, 40, 3), np.int64)
    img[:, :20] = (150, 120, 90)
    img[:, 20:] = (60, 90, 200)
    img = np.clip(img + rng.integers(-3, 4, img.shape), 0, 255).astype(np.uint8)
    valid = np.ones((40, 40), bool)
    above = np.zeros((40, 40), bool)
    above[:3, 20:] = True
    ctx = {"valid": valid, "above": above, "gradient": colour_gradient(img), "smooth": img}
    for s in ("hs", "rg"):
        ctx[f"cells_{s}"] = colour_bins(img, s)
        ctx[f"hist_{s}"] = colour_histogram(ctx[f"cells_{s}"], valid)
    labels = np.full((40, 40), 255, np.uint8)
    labels[30:36, 5:15] = 1
    labels[30:36, 25:35] = 0
    return ctx, labels


@pytest.mark.parametrize("name", CANDIDATES)
def test_every_candidate_segments_a_two_colour_scene(name):
    ctx, labels = _two_colour_context()
    train = labels != 255
    floor = segment_candidate(name, ctx, labels, train, np.random.default_rng(0), seed_fraction=0.05, tolerance=12)
    assert floor[:, :18].mean() > 0.9 and floor[:, 22:].mean() < 0.1


def test_online_selects_and_reselects_every_fifth_frame(tiny, frames):
    model = OnlineSelection(reselect_every=5, region_repetitions=3, candidates=["hs-FO", "rg-FO", "watershed"])
    model.fit(tiny)
    model.reset()
    errors_seen = []
    for frame in frames[:6]:
        model.predict(frame)
        errors_seen.append(dict(model.errors))
    assert model.selected in ("hs-FO", "rg-FO", "watershed")
    # The selection is the candidate with the lowest two-fold validation error (eq. 2.4.1).
    assert set(model.errors) == {"hs-FO", "rg-FO", "watershed"}
    assert model.errors[model.selected] == min(model.errors.values())
    # Validation ran at frames 0 and 5 only: the error table is unchanged in between.
    assert all(e == errors_seen[0] for e in errors_seen[1:5])
    with pytest.raises(ValueError, match="unknown candidates"):
        OnlineSelection(candidates=["nope"])


def test_joint_rejection_table_drops_the_most_doubtful_samples():
    from omnideep.baselines.freespace.report import joint_rejection_table

    errors = np.array([1, 1, 0, 0, 0, 0, 0, 0, 0, 0], bool)
    conflict = np.array([0.9, 0, 0, 0, 0, 0, 0, 0, 0, 0.1])  # flags the first error
    ignorance = np.array([0, 0.9, 0, 0, 0, 0, 0, 0, 0.1, 0])  # flags the second error
    table = joint_rejection_table(errors, conflict, ignorance, rates=(0.0, 0.1))
    assert table["conflict 0"]["ignorance 0"] == pytest.approx(0.2)
    assert table["conflict 0.1"]["ignorance 0"] == pytest.approx(1 / 9)
    assert table["conflict 0"]["ignorance 0.1"] == pytest.approx(1 / 9)
    assert table["conflict 0.1"]["ignorance 0.1"] == 0.0


def test_figure_of_experts_combiners_and_preference_maps(fitted, tiny_labelled_dataset, tmp_path):
    from omnideep.baselines.freespace.figure import write_freespace_figure

    path = save_baseline(fitted, tmp_path / "stacked.skops")
    out = write_freespace_figure(path, tiny_labelled_dataset, [1, 3], tmp_path / "fig.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(ValueError, match="beyond"):
        write_freespace_figure(path, tiny_labelled_dataset, [99], tmp_path / "x.png")


def test_use_camera_moves_a_fitted_ensemble_to_another_camera(fitted, frames):
    import copy

    from omnideep.sim.simulator import RigConfig

    rig = RigConfig()
    camera = dict(rig.omni_camera)
    camera.update(width=200, height=200, cx=99.5, cy=99.5, r_max=98.0, fx=camera["fx"] * 200 / camera["width"],
                  fy=camera["fy"] * 200 / camera["height"], r_min=camera["r_min"] * 200 / camera["width"])
    manifest = {"camera": camera, "config": {"rig": {"camera_height": rig.camera_height}}}
    model = METHODS["stacked"](**SMALL)
    model.set_state(copy.deepcopy(fitted.get_state()))
    model.use_camera(manifest)
    small = copy.copy(frames[0])
    small.omni_rgb = np.ascontiguousarray(frames[0].omni_rgb[28:228, 28:228])
    out = model.predict(small)
    assert out["freespace"].shape == (200, 200)
    with pytest.raises(ValueError, match="does not match"):
        model.predict(frames[0])


def test_reference_floor_band_lies_ahead_on_the_floor_and_joins_the_seeds(fitted, frames):
    ens = fitted.ensemble
    band = ens.reference_floor()
    view = ens.view
    assert band.sum() > 50
    assert np.abs(view.azimuth[band]).max() <= np.radians(30) + 1e-9
    assert view.ground_distance[band].min() >= 0.45 and view.ground_distance[band].max() <= 0.9
    assert np.mean([(f.omni_semantic[band] == 0).mean() for f in frames]) > 0.8
    fitted.reset()
    fitted.predict(frames[0])
    seeds = ens._with_reference(ens.seeds)
    assert seeds.floor[band].all() and not seeds.obstacle[band].any()


def test_report_joint_table_margins_are_the_scorer_rejection_curves(fitted, tiny_labelled_dataset):
    from omnideep.baselines.freespace.report import score_ensemble

    few = LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=3)
    entry = score_ensemble(fitted.ensemble, few, "tiny", samples_per_frame=500)
    assert entry["frames"] == 3 and set(entry["joint"]) == {"pixel-wise", "region-wise"}
    for table, variant in (("pixel-wise", "pixel"), ("region-wise", "C_ws")):
        joint, curves = entry["joint"][table], entry["fuzzy"][variant]["rejection"]
        for rate in ("0", "0.1", "0.2"):  # same samples, same tie rule: equal, not close
            assert joint[f"conflict {rate}"]["ignorance 0"] == pytest.approx(curves["conflict"][f"error_at_{rate}"], abs=1e-12)
            assert joint["conflict 0"][f"ignorance {rate}"] == pytest.approx(curves["ignorance"][f"error_at_{rate}"], abs=1e-12)
        assert 0 < entry["ties"][table]["conflict"] <= 1
