"""Histogram backprojection and the colour-model memory (thesis eqs. 2.3.1-2.3.3)."""

import numpy as np
import pytest
from omnideep.baselines.freespace.histogram import (
    ModelMemory,
    backproject,
    colour_bins,
    colour_histogram,
    intersection,
)

FLOOR_RGB = (150, 120, 90)  # brownish floor
WALL_RGB = (60, 90, 200)  # blue wall


def two_colour_image(noise: int = 4, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = np.zeros((40, 40, 3), np.int64)
    img[:20] = FLOOR_RGB
    img[20:] = WALL_RGB
    return np.clip(img + rng.integers(-noise, noise + 1, img.shape), 0, 255).astype(np.uint8)


@pytest.mark.parametrize("space", ["hs", "rg"])
def test_backprojection_scores_floor_pixel_above_obstacle_pixel(space):
    train = two_colour_image(seed=1)
    floor_mask = np.zeros((40, 40), bool)
    floor_mask[:20] = True
    model = colour_histogram(colour_bins(train, space), floor_mask)
    test = two_colour_image(seed=2)
    cells = colour_bins(test, space)
    b = backproject(model, colour_histogram(cells, np.ones((40, 40), bool)), cells)
    assert b.min() >= 0 and b.max() <= 1
    assert b[:20].mean() > 0.9 and b[20:].mean() < 0.1


def test_colour_bins_range_and_shape_errors():
    img = two_colour_image()
    cells = colour_bins(img, "hs", bins=32)
    assert cells.min() >= 0 and cells.max() < 32 * 32
    with pytest.raises(ValueError, match="uint8"):
        colour_bins(img.astype(np.float32), "hs")
    with pytest.raises(ValueError, match="unknown colour space"):
        colour_bins(img, "lab")


def test_intersection_of_identical_and_disjoint_histograms():
    a = np.zeros((4, 4))
    a[0, 0] = 1
    b = np.zeros((4, 4))
    b[3, 3] = 1
    assert intersection(a, a) == pytest.approx(1.0)
    assert intersection(a, b) == 0.0


def _hist(cell: int, other: int | None = None, share: float = 0.0) -> np.ndarray:
    h = np.zeros(16)
    h[cell] = 1 - share
    if other is not None:
        h[other] += share
    return h.reshape(4, 4)


def test_memory_ema_update_new_model_capacity_and_expiry():
    mem = ModelMemory(2, alpha=0.6, new_model_below=0.4, max_unused=30)
    first = _hist(0)
    mem.observe(first)
    similar = _hist(0, 1, share=0.3)  # intersection 0.7 >= 0.4: EMA update
    assert mem.observe(similar) == 0 and len(mem) == 1
    np.testing.assert_allclose(mem.models[0], 0.6 * similar + 0.4 * first)
    assert mem.observe(_hist(5)) == 1 and len(mem) == 2  # intersection 0: a new model
    mem.observe(_hist(9))  # capacity 2: replaces the oldest (the first model)
    assert len(mem) == 2
    assert intersection(mem.models[0], _hist(5)) == pytest.approx(1.0)
    # The model of cell 5 was last matched before the replacement frame; once none of the 30
    # most recent frames matched it, it is dropped.
    for _ in range(28):
        mem.observe(_hist(9))
    assert len(mem) == 2
    mem.observe(_hist(9))
    assert len(mem) == 1 and intersection(mem.models[0], _hist(9)) == pytest.approx(1.0)


def test_memory_backprojects_best_model_and_round_trips_state():
    mem = ModelMemory(5)
    mem.observe(_hist(0))
    mem.observe(_hist(5))
    cells = np.array([[0, 5, 9]])
    frame = _hist(0, 5, share=0.5)
    np.testing.assert_allclose(mem.backproject(frame, cells), [[1.0, 1.0, 0.0]])
    other = ModelMemory(5)
    other.set_state(mem.get_state())
    np.testing.assert_allclose(other.backproject(frame, cells), mem.backproject(frame, cells))
