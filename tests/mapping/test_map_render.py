"""PNG renderings of occupancy, semantic places and trajectories."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from omnideep.classes import IGNORE
from omnideep.mapping.occupancy import GridSpec
from omnideep.mapping.render import (
    PLACE_COLORS,
    draw_trajectories,
    occupancy_image,
    semantic_image,
    write_png,
)


def test_occupancy_image_grey_levels_and_orientation():
    occ = np.array([[0.0, 1.0], [0.5, 0.25]])  # row 0 is the bottom of the map
    observed = np.array([[True, True], [False, True]])
    img = occupancy_image(occ, observed, scale=3)
    assert img.shape == (6, 6, 3) and img.dtype == np.uint8
    assert img[5, 0].tolist() == [255] * 3  # bottom-left: free, white
    assert img[5, 5].tolist() == [0] * 3  # bottom-right: occupied, black
    assert img[0, 0].tolist() == [160] * 3  # top-left: unknown grey
    assert img[0, 5].tolist() == [191] * 3


def test_semantic_image_colours_places():
    labels = np.array([[0, 1], [2, IGNORE]], np.uint8)  # room, corridor / doorway, none
    img = semantic_image(labels, alpha=1.0)
    assert img[1, 0].tolist() == list(PLACE_COLORS["room"])
    assert img[1, 1].tolist() == list(PLACE_COLORS["corridor"])
    assert img[0, 0].tolist() == list(PLACE_COLORS["doorway"])
    assert img[0, 1].tolist() == [255, 255, 255]
    with pytest.raises(ValueError, match="PLACE"):
        semantic_image(np.array([[7]], np.uint8))


def test_trajectory_overlay_draws_in_map_coordinates():
    spec = GridSpec(20, 30, 0.1, (1.0, 2.0))
    base = occupancy_image(np.zeros(spec.shape), scale=2)
    path = np.array([[1.05, 2.05], [3.95, 2.05]])  # along the bottom row
    out = draw_trajectories(base, spec, [(path, (255, 0, 0))], scale=2)
    assert np.array_equal(base, occupancy_image(np.zeros(spec.shape), scale=2))  # a copy
    changed = np.any(out != base, axis=2)
    rows = np.nonzero(changed)[0]
    assert rows.min() >= 34 and changed[39, 30]  # near the bottom of the 40-pixel image
    with pytest.raises(ValueError, match="image must be"):
        draw_trajectories(base[:-1], spec, {"gt": path}, scale=2)


def test_write_png_round_trips(tmp_path):
    img = semantic_image(np.array([[0, 3]], np.uint8), alpha=1.0, scale=4)
    write_png(tmp_path / "sem.png", img)
    back = cv2.cvtColor(cv2.imread(str(tmp_path / "sem.png")), cv2.COLOR_BGR2RGB)
    assert np.array_equal(back, img)
    with pytest.raises(ValueError, match="uint8"):
        write_png(tmp_path / "x.png", img.astype(np.float32))
