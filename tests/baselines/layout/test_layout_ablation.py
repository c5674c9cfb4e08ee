import numpy as np
import pytest
from omnideep.baselines.layout.ablation import ABLATIONS, layout_test_set, refit_ablation
from omnideep.baselines.layout.layout_forest import LayoutForest

from omnideep.data.labelled import LabelledDataset


def test_refit_ablation_drops_each_orientation_group_and_scores_the_refit(tiny_labelled_dataset):
    data = LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=6)
    model = LayoutForest(n_estimators=5, importance=False)
    x, y = model.stage2_training_set(data)
    groups = model.column_groups()
    assert x.shape == (len(y), sum(len(c) for c in groups.values()))
    xt, counts = layout_test_set(model, LabelledDataset(tiny_labelled_dataset, "groundtruth", max_frames=2))
    assert xt.shape[1] == x.shape[1] and counts.shape == (len(xt), 3) and counts.sum() > 0
    rows = refit_ablation(model, x, y, xt, counts)
    assert list(rows) == list(ABLATIONS)
    full = rows["all features"]["columns"]
    assert full == x.shape[1]
    assert rows["without HOG"]["columns"] == full - len(groups["hog"]) == full - 9
    assert rows["without wall/floor"]["columns"] == full - 3
    assert rows["without oriented lines"]["columns"] == full - 3
    assert rows["without HOG, wall/floor, lines"]["columns"] == full - 15
    for r in rows.values():
        m = np.asarray(r["confusion"])
        assert m.sum() == counts.sum() and r["pixel_accuracy"] == pytest.approx(np.trace(m) / m.sum())
    two = refit_ablation(model, x, y, xt, counts, ablations={"all": ()}, seeds=(0, 1))["all"]
    assert len(two["pixel_accuracy_per_seed"]) == 2 and np.asarray(two["confusion"]).sum() == 2 * counts.sum()
    assert two["pixel_accuracy"] == pytest.approx(np.mean(two["pixel_accuracy_per_seed"]))
    with pytest.raises(ValueError, match="does not have"):
        refit_ablation(model, x, y, xt, counts, ablations={"bad": ("sonar",)})
