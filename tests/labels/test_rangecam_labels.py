"""Range-camera labels on frames of the tiny building rendered by the simulator (noisy PMD
depth), scored against the renderer's ground truth (here only: the labels never read it)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from omnideep.classes import IGNORE, SEMANTIC
from omnideep.labels.labelset import LabelSet
from omnideep.labels.rangecam import (
    RangecamLabelConfig,
    class_boundaries,
    rangecam_labels,
    rangecam_points,
)
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.simulator import (
    RigConfig,
    Simulator,
    TrajectoryConfig,
    frame_rng,
    sequence_trajectory,
)

FLOOR, VERTICAL, CLUTTER = (SEMANTIC.index(n) for n in ("floor", "vertical", "clutter"))


@pytest.fixture(scope="module")
def frames():
    building = generate_building(BuildingConfig.tiny(), seed=0, style="office")
    rig = RigConfig()
    sim = Simulator(building, rig, nthreads=1)
    trajectory = sequence_trajectory(building, TrajectoryConfig(num_frames=12), seed=0)
    out = [sim.render(trajectory.poses[k], rng=frame_rng(0, k), index=k) for k in range(0, 12, 3)]
    return rig, out


def _precision(labels: np.ndarray, truth: np.ndarray, cls: int) -> tuple[float, int]:
    mine = labels == cls
    return float(np.mean(truth[mine] == cls)) if mine.any() else float("nan"), int(mine.sum())


def test_label_precision_against_ground_truth(frames):
    rig, fs = frames
    labels = [rangecam_labels(f, rig) for f in fs]
    sem = np.concatenate([ls.semantic.ravel() for ls in labels])
    gt = np.concatenate([f.omni_semantic.ravel() for f in fs])
    floor, n_floor = _precision(sem, gt, FLOOR)
    vertical, n_vertical = _precision(sem, gt, VERTICAL)
    assert n_floor > 2000 and floor >= 0.98, (floor, n_floor)
    assert n_vertical > 1000 and vertical >= 0.85, (vertical, n_vertical)
    clutter, n_clutter = _precision(sem, gt, CLUTTER)
    # the tiny building's frames see almost no furniture: too few clutter pixels to score,
    # but no more than a sliver may be called clutter
    assert n_clutter < 0.05 * (n_floor + n_vertical), n_clutter
    # labels stay inside the mirror annulus; confidence is 0 exactly where unknown
    for ls, f in zip(labels, fs, strict=True):
        assert isinstance(ls, LabelSet)
        assert np.all(ls.semantic[~f.omni_valid] == IGNORE)
        assert np.all((ls.confidence > 0) == (ls.semantic != IGNORE))
        assert np.all((ls.layout == IGNORE) | (ls.semantic != IGNORE))


def test_labels_read_no_ground_truth(frames):
    rig, fs = frames
    f = fs[0]
    scrambled = dataclasses.replace(
        f,
        omni_semantic=np.zeros_like(f.omni_semantic),
        omni_layout=np.zeros_like(f.omni_layout),
        omni_instance=np.zeros_like(f.omni_instance),
        omni_range=np.zeros_like(f.omni_range),
        pose=np.zeros(3),
    )
    a, b = rangecam_labels(f, rig), rangecam_labels(scrambled, rig)
    np.testing.assert_array_equal(a.semantic, b.semantic)
    np.testing.assert_array_equal(a.confidence, b.confidence)


def test_points_in_the_robot_frame(frames):
    rig, fs = frames
    pts = rangecam_points(fs[0], rig)
    n = len(pts.points)
    assert (
        pts.points.shape == (n, 3) and pts.semantic.shape == (n,) and pts.confidence.shape == (n,)
    )
    floor = pts.semantic == FLOOR
    assert floor.any()
    # floor points lie on the robot frame's floor (noise: a few cm)
    assert abs(float(np.median(pts.points[floor, 2]))) < 0.02
    assert np.all((pts.confidence >= 0) & (pts.confidence <= 1))


def test_config_rejects_unknown_fields_and_bad_shapes(frames):
    rig, fs = frames
    with pytest.raises(ValueError, match="nope"):
        RangecamLabelConfig.from_dict({"nope": 1})
    cfg = RangecamLabelConfig.from_dict({"stride": 3, "planes": {"min_inliers": 80}})
    assert cfg.stride == 3 and cfg.planes.min_inliers == 80
    bad = dataclasses.replace(fs[0], rangecam_depth=np.zeros((10, 10), np.float32))
    with pytest.raises(ValueError, match="rangecam_depth"):
        rangecam_labels(bad, rig)


def test_class_boundaries_mark_only_pixels_between_two_labels():
    labels = np.full((5, 6), IGNORE, np.uint8)
    labels[2, 1] = FLOOR  # alone among unknown pixels: no boundary
    labels[2, 3], labels[2, 4] = FLOOR, VERTICAL  # two classes side by side
    edges = class_boundaries(labels, 1)
    expected = np.zeros_like(edges)
    expected[2, 3] = expected[2, 4] = True
    np.testing.assert_array_equal(edges, expected)
    # a second "unknown" value neither counts nor is marked
    labels[0, 0], labels[1, 1] = 254, FLOOR
    assert not class_boundaries(labels, 1, unknown=(IGNORE, 254))[1, 1]
    assert class_boundaries(labels, 1, unknown=(IGNORE,))[1, 1]


def test_small_clutter_regions_are_left_unknown():
    from omnideep.labels.rangecam import LabelledPoints, labelled_points_to_omni

    rig = RigConfig()
    # a 1 m x 1 m patch of clutter points 1.5 m ahead at 0.5 m height, and one stray point
    g = np.linspace(-0.5, 0.5, 40)
    yy, zz = np.meshgrid(g, 0.5 + 0.5 * g)
    patch = np.stack([np.full(yy.size, 1.5), yy.ravel(), zz.ravel()], axis=1)
    stray = np.array([[0.0, 1.5, 0.4]])
    points = np.concatenate([patch, stray]).astype(np.float32)
    n = len(points)
    labelled = LabelledPoints(
        points=points, semantic=np.full(n, CLUTTER, np.uint8), layout=np.full(n, IGNORE, np.uint8),
        confidence=np.ones(n, np.float32), pixel_index=np.arange(n), plane=np.full(n, -1, np.int32),
    )
    keep = labelled_points_to_omni(labelled, rig, RangecamLabelConfig(clutter_min_px=0, boundary_px=0))
    drop = labelled_points_to_omni(labelled, rig, RangecamLabelConfig(clutter_min_px=16, boundary_px=0))
    from scipy import ndimage

    regions, count = ndimage.label(keep.semantic == CLUTTER, structure=np.ones((3, 3), bool))
    sizes = np.bincount(regions.ravel())[1:]
    assert count == 2 and sizes.min() < 16 <= sizes.max()  # the patch and the stray point
    assert (drop.semantic == CLUTTER).sum() == sizes.max()
