"""Semantic place maps: Bayes updates on free cells near the pose, region growing, accuracy."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from omnideep.classes import IGNORE, PLACE
from omnideep.mapping.occupancy import GridSpec
from omnideep.mapping.semantic_map import (
    SemanticMap,
    SemanticMapConfig,
    region_grow,
    semantic_accuracy,
)

ROOM, CORRIDOR, DOORWAY, OPEN = range(4)


def one_hot(k: int) -> np.ndarray:
    v = np.zeros(len(PLACE))
    v[k] = 1.0
    return v


def test_update_touches_free_cells_within_the_radius_with_gaussian_weight():
    spec = GridSpec(40, 40, 0.1)
    free = np.ones(spec.shape, bool)
    free[:, 25] = False  # a wall at x = 2.5 .. 2.6 m
    cfg = SemanticMapConfig(radius=1.0, sigma=0.5, p_min=0.2, p_max=0.8)
    smap = SemanticMap(spec, cfg)
    smap.update(np.array([2.05, 2.05, 0.0]), one_hot(CORRIDOR), free)
    xx, yy = spec.centers()
    d = np.hypot(xx - 2.05, yy - 2.05)
    assert np.array_equal(smap.visited, (d <= 1.0) & free)
    # Per class: logit(0.5 + (q - 0.5) g(d)), g the Gaussian of the distance.
    g = np.exp(-0.5 * (d / 0.5) ** 2)
    j, i = 20, 23  # 0.3 m east of the robot
    p_c = 0.5 + 0.3 * g[j, i]
    assert smap.log_odds[CORRIDOR, j, i] == pytest.approx(np.log(p_c / (1 - p_c)), rel=1e-5)
    assert smap.log_odds[ROOM, j, i] == pytest.approx(np.log((1 - p_c) / p_c), rel=1e-5)
    assert smap.log_odds[CORRIDOR, 20, 20] > smap.log_odds[CORRIDOR, j, i] > 0  # nearer weighs more
    labels = smap.labels()
    assert np.all(labels[smap.visited] == CORRIDOR) and np.all(labels[~smap.visited] == IGNORE)


def test_bayes_filter_lets_the_repeated_class_win():
    spec = GridSpec(10, 10, 0.1)
    free = np.ones(spec.shape, bool)
    smap = SemanticMap(spec)
    pose = np.array([0.5, 0.5])
    smap.update(pose, one_hot(ROOM), free)
    for _ in range(3):
        smap.update(pose, np.array([0.1, 0.1, 0.7, 0.1]), free)
    assert smap.labels()[5, 5] == DOORWAY
    p = smap.probabilities()
    g = np.exp(-0.5 * (np.hypot(0.05, 0.05) / 0.5) ** 2)  # cell (5, 5) centre is 7 cm away
    lo = lambda q: np.log((0.5 + (q - 0.5) * g) / (0.5 - (q - 0.5) * g))  # noqa: E731
    expected = 1 - 1 / (1 + np.exp(lo(0.2) + 3 * lo(0.7)))  # one-hot 0 is clipped to p_min 0.2
    assert p.shape == (4, 10, 10) and p[DOORWAY, 5, 5] == pytest.approx(expected, rel=1e-5)


def test_region_growing_fills_reachable_free_cells_and_respects_walls():
    free = np.ones((7, 12), bool)
    free[:, 6] = False  # a wall ...
    free[3, 6] = True  # ... with a one-cell door
    free[0, 11] = False
    labels = np.full(free.shape, IGNORE, np.uint8)
    labels[3, 1] = ROOM
    labels[3, 10] = CORRIDOR
    out = region_grow(labels, free)
    assert np.all(out[:, :6][free[:, :6]] == ROOM)  # west room
    assert np.all(out[:, 7:][free[:, 7:]] == CORRIDOR)  # east side
    assert np.all(out[~free] == IGNORE)  # walls stay unlabelled
    # The door cell is 5 steps from both seeds; ties go to the first neighbour (north, south,
    # west, east): from the west.
    assert out[3, 6] in (ROOM, CORRIDOR)
    # Unreachable free cells stay IGNORE.
    free2 = free.copy()
    free2[3, 6] = False
    lab2 = labels.copy()
    lab2[3, 10] = IGNORE
    out2 = region_grow(lab2, free2)
    assert np.all(out2[:, 7:] == IGNORE)


def test_region_growing_follows_free_space_not_straight_lines():
    # A U-shaped corridor: the cell at the bottom right is near the "B" seed as the crow
    # flies (through the wall) but nearer "A" along free space.
    free = np.zeros((9, 9), bool)
    free[0:9, 0:2] = True
    free[7:9, 0:9] = True
    free[0:9, 7:9] = True
    labels = np.full(free.shape, IGNORE, np.uint8)
    labels[0, 0] = ROOM
    labels[0, 8] = CORRIDOR
    out = region_grow(labels, free)
    assert out[8, 0] == ROOM and out[8, 8] == CORRIDOR
    assert out[7, 3] == ROOM and out[7, 5] == CORRIDOR


def test_max_steps_limits_growth():
    free = np.ones((1, 10), bool)
    labels = np.full((1, 10), IGNORE, np.uint8)
    labels[0, 0] = OPEN
    out = region_grow(labels, free, max_steps=3)
    assert out[0].tolist() == [OPEN] * 4 + [IGNORE] * 6


def test_semantic_accuracy_against_the_place_map():
    place_map = np.array(
        [[ROOM, ROOM, DOORWAY, CORRIDOR], [ROOM, ROOM, DOORWAY, CORRIDOR]], np.uint8
    )
    free_map = np.array([[True, True, True, True], [True, False, True, True]])
    building = SimpleNamespace(
        place_map=place_map, free_map=free_map, map_origin=(0.0, 0.0), map_resolution=1.0
    )
    spec = GridSpec(2, 4, 1.0)
    labels = np.array(
        [[ROOM, CORRIDOR, DOORWAY, IGNORE], [ROOM, ROOM, CORRIDOR, CORRIDOR]], np.uint8
    )
    acc = semantic_accuracy(labels, spec, building)
    # Evaluable: 7 free cells; labelled: 6 (cell [0, 3] unlabelled); correct: [0,0], [0,2], [1,0], [1,3].
    assert acc.coverage == pytest.approx(6 / 7)
    assert acc.accuracy == pytest.approx(4 / 6)
    assert acc.per_class["room"] == pytest.approx(2 / 3)
    assert acc.per_class["doorway"] == pytest.approx(1 / 2)
    assert acc.per_class["corridor"] == pytest.approx(1.0)
    assert np.isnan(acc.per_class["open_space"])


def test_bad_input_is_named():
    smap = SemanticMap(GridSpec(5, 5, 0.1))
    with pytest.raises(ValueError, match="class_probs"):
        smap.update(np.zeros(3), np.ones(3), np.ones((5, 5), bool))
    with pytest.raises(ValueError, match="free"):
        smap.update(np.zeros(3), one_hot(0), np.ones((4, 5), bool))
    with pytest.raises(ValueError, match="radius"):
        SemanticMapConfig(radius=0)
