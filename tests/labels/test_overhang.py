"""Floor under a table top is floor but not free: the overhang labels of the omni-depth source."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from omnideep.classes import IGNORE, SEMANTIC
from omnideep.geometry.frames import annulus_rays
from omnideep.labels.omnidepth import OmniDepthConfig, omnidepth_labels, range_points
from omnideep.labels.overhang import footprint_mask, obstacle_points
from omnideep.sim.simulator import RigConfig

RIG = RigConfig()
CAMERA, HEIGHT = RIG.camera, RIG.camera_height
FLOOR = SEMANTIC.index("floor")
TABLE = (1.0, 1.8, -0.4, 0.4, 0.72)  # x0, x1, y0, y1 (metres, robot frame), top height


def _floor_and_table_range() -> np.ndarray:
    """Exact ranges of the floor and a table top (a thin horizontal slab, no legs) ahead."""
    rays, ok = annulus_rays(CAMERA)
    x0, x1, y0, y1, top = TABLE
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = HEIGHT / -rays[..., 2]
        t_top = (HEIGHT - top) / -rays[..., 2]
        hit = rays * t_top[..., None]
    t_floor = np.where(ok & (rays[..., 2] < 0) & (t_floor < 10), t_floor, np.inf)
    on_top = ok & (rays[..., 2] < 0) & (hit[..., 0] >= x0) & (hit[..., 0] <= x1) & (hit[..., 1] >= y0) & (hit[..., 1] <= y1)
    t = np.where(on_top, np.minimum(t_top, t_floor), t_floor)
    return np.where(np.isfinite(t), t, 0.0).astype(np.float32)


def _under(xy: np.ndarray, margin: float) -> np.ndarray:
    x0, x1, y0, y1, _ = TABLE
    return (xy[..., 0] >= x0 - margin) & (xy[..., 0] <= x1 + margin) & (xy[..., 1] >= y0 - margin) & (xy[..., 1] <= y1 + margin)


def test_floor_seen_under_a_table_top_is_floor_but_not_free():
    r = _floor_and_table_range()
    labels = omnidepth_labels(SimpleNamespace(omni_range=r), CAMERA, HEIGHT, OmniDepthConfig.exact())
    points, _ = range_points(r, CAMERA, HEIGHT)
    floor = labels.semantic == FLOOR
    inside = floor & _under(points, -0.05)  # floor well under the top
    outside = floor & ~_under(points, 0.15)  # floor clear of it
    assert inside.sum() > 100  # the camera does see floor under the table
    assert labels.overhang is not None
    assert labels.overhang[inside].all()
    assert not labels.overhang[outside].any()
    assert (labels.freespace[inside] == 0).all() and (labels.freespace[outside] == 1).all()
    assert (labels.semantic[inside] == FLOOR).all()  # semantically still floor


def test_overhang_labels_switch_off_with_a_zero_cell():
    r = _floor_and_table_range()
    config = OmniDepthConfig(noise_std_m=0.0, noise_rel=0.0, overhang_cell_m=0.0)
    labels = omnidepth_labels(SimpleNamespace(omni_range=r), CAMERA, HEIGHT, config)
    points, _ = range_points(r, CAMERA, HEIGHT)
    inside = (labels.semantic == FLOOR) & _under(points, -0.05)
    assert labels.overhang is None and (labels.freespace[inside] == 1).all()


def test_obstacle_points_keep_only_what_the_robot_would_touch():
    points = np.zeros((1, 6, 3), np.float32)
    # floor noise, a table top, above the robot, floor, a wall pixel, an unlabelled pixel at
    # the wall's foot; the wall stands 3 m ahead, the rest 1 m ahead
    points[0, :, 0] = [1.0, 1.0, 1.0, 1.0, 3.0, 2.97]
    points[0, :, 2] = [0.05, 0.72, 1.5, 0.5, 0.72, 0.3]
    floor = np.array([[False, False, False, True, False, False]])
    wall = np.array([[False, False, False, False, True, False]])
    got = obstacle_points(points, np.ones((1, 6), bool), floor, wall, min_height=0.1, max_height=1.2)
    assert got.tolist() == [[False, True, False, False, False, False]]


def test_footprint_mask_marks_floor_within_the_grown_footprint_only():  # cells of 5 cm
    # a row of floor points 0..2 m ahead and one obstacle point over x = 1.02 m
    xs = np.arange(0.0, 2.0, 0.01, dtype=np.float32)
    points = np.zeros((1, len(xs) + 1, 3), np.float32)
    points[0, :-1, 0] = xs
    points[0, -1] = (1.02, 0.0, 0.72)
    floor = np.zeros((1, len(xs) + 1), bool)
    floor[0, :-1] = True
    obstacle = ~floor
    got = footprint_mask(points, floor, obstacle, cell=0.05, dilate_cells=1)[0, :-1]
    np.testing.assert_array_equal(xs[got], xs[(xs >= 0.95) & (xs < 1.10)])  # cells 19..21
    assert not footprint_mask(points, floor, obstacle, cell=0.05, dilate_cells=0)[0, :-1][xs < 1.0].any()


def test_footprint_mask_rejects_mismatched_shapes():
    with pytest.raises(ValueError, match=r"points \(2, 3, 3\), query \(2, 2\)"):
        footprint_mask(np.zeros((2, 3, 3)), np.zeros((2, 2), bool), np.zeros((2, 2), bool))


def test_label_set_rejects_an_overhang_of_another_shape():
    from omnideep.labels.labelset import LabelSet

    with pytest.raises(ValueError, match=r"overhang \(3, 3\)"):
        LabelSet(
            np.full((2, 2), IGNORE, np.uint8), np.full((2, 2), IGNORE, np.uint8), np.zeros((2, 2), np.float32),
            np.zeros((3, 3), bool),
        )


def test_training_targets_take_the_overhang_from_the_label_shard(tmp_path):
    from omnideep.data.labelled import targets_from_labels
    from omnideep.labels.dataset import _encode_label_shard, label_sets, read_label_shard
    from omnideep.labels.labelset import LabelSet

    semantic = np.full((2, 3), FLOOR, np.uint8)
    overhang = np.array([[False, True, False], [False, False, False]])
    labels = LabelSet(semantic, np.zeros((2, 3), np.uint8), np.ones((2, 3), np.float32), overhang)
    blob, _ = _encode_label_shard([labels])
    (tmp_path / "s.npz").write_bytes(blob)
    (back,) = label_sets(read_label_shard(tmp_path / "s.npz"))
    targets = targets_from_labels(back, np.ones((2, 3), bool))
    assert targets.freespace.tolist() == [[1, 0, 1], [1, 1, 1]]
    assert (targets.semantic == FLOOR).all()
