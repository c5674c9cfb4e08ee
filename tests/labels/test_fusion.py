"""Fusion of labelled points from several frames into one omni label mask."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pytest

from omnideep.classes import IGNORE, LAYOUT, SEMANTIC
from omnideep.labels.fusion import FusionConfig, accumulate, fuse_rotation, fuse_views
from omnideep.labels.projection import project_to_omni
from omnideep.labels.rangecam import rangecam_labels
from omnideep.sim.building import BuildingConfig, generate_building
from omnideep.sim.robot import pose_between
from omnideep.sim.simulator import RigConfig, simulate_sequence
from omnideep.sim.trajectory import TrajectoryConfig

FLOOR, VERTICAL, CLUTTER = (SEMANTIC.index(c) for c in ("floor", "vertical", "clutter"))
PX, PY, PZ = (LAYOUT.index(c) for c in ("plane-x", "plane-y", "plane-z"))


@dataclass
class Cloud:
    points: np.ndarray
    semantic: np.ndarray
    layout: np.ndarray
    confidence: np.ndarray


def _cloud(points, semantic, layout, confidence):
    n = len(points)
    return Cloud(
        np.asarray(points, np.float32).reshape(n, 3),
        np.asarray(semantic, np.uint8).reshape(n),
        np.asarray(layout, np.uint8).reshape(n),
        np.asarray(confidence, np.float32).reshape(n),
    )


def _pixel(rig, point_robot):
    pix, valid = project_to_omni(
        np.asarray(point_robot, float)[None, :], rig.camera, rig.camera_height
    )
    assert valid[0]
    return int(round(pix[0, 1])), int(round(pix[0, 0]))  # (row, col)


@pytest.fixture(scope="module")
def rig():
    return RigConfig()


def test_fusion_puts_points_of_a_moved_view_at_the_expected_pixels(rig):
    # A view turned by +90 deg and shifted: its points, seen from the target frame.
    pose = np.array([0.3, -0.2, math.pi / 2])
    local = np.array(
        [[1.5, 0.0, 0.0], [0.0, -1.2, 0.8]]
    )  # a floor point ahead, a wall point on the right
    cloud = _cloud(local, [FLOOR, VERTICAL], [PZ, PX], [0.9, 0.8])
    fused = fuse_views([cloud], pose[None, :], rig, FusionConfig(radius_px=0.75))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    expected = local @ rot.T + np.array(
        [pose[0], pose[1], 0.0]
    )  # (1.5, 0) -> (0.3, 1.3, 0): to the left
    r0, c0 = _pixel(rig, expected[0])
    r1, c1 = _pixel(rig, expected[1])
    assert fused.semantic[r0, c0] == FLOOR and fused.layout[r0, c0] == PZ
    assert fused.confidence[r0, c0] == pytest.approx(0.9)
    # The wall's normal along the view's x axis lies along the target's y axis after a 90 deg turn.
    assert fused.semantic[r1, c1] == VERTICAL and fused.layout[r1, c1] == PY
    # Only the pixels around the two points are labelled (the splat reaches < 1 px).
    rows, cols = np.nonzero(fused.semantic != IGNORE)
    near = np.minimum(
        np.maximum(abs(rows - r0), abs(cols - c0)), np.maximum(abs(rows - r1), abs(cols - c1))
    )
    assert near.max() <= 1
    # The floor point lies to the robot's left: the image's left half (docs/CONVENTIONS.md).
    assert c0 < rig.camera.width / 2 - 5


def test_voting_confidence_is_share_times_agreement(rig):
    point = np.array([[1.2, 0.4, 0.0]])
    views = [
        _cloud(point, [FLOOR], [PZ], [0.9]),
        _cloud(point, [FLOOR], [PZ], [0.7]),
        _cloud(point, [CLUTTER], [IGNORE], [0.4]),
    ]
    fused = fuse_views(views, np.zeros((3, 3)), rig, FusionConfig(radius_px=0.75))
    r, c = _pixel(rig, point[0])
    share, agreement = (0.9 + 0.7) / (0.9 + 0.7 + 0.4), (0.9 + 0.7) / 2
    assert fused.semantic[r, c] == FLOOR and fused.layout[r, c] == PZ
    assert fused.confidence[r, c] == pytest.approx(share * agreement, rel=1e-5)
    strict = fuse_views(
        views, np.zeros((3, 3)), rig, FusionConfig(radius_px=0.75, min_confidence=0.7)
    )
    assert strict.semantic[r, c] == IGNORE and strict.confidence[r, c] == 0


def test_single_view_fusion_reproduces_the_view(rig):
    rng = np.random.default_rng(0)
    pts = np.c_[rng.uniform(-3, 3, (300, 2)), np.zeros(300)]
    cloud = _cloud(pts, rng.integers(0, 3, 300), np.full(300, PZ), rng.uniform(0.2, 1.0, 300))
    fused = fuse_views([cloud], np.zeros((1, 3)), rig)
    again = fuse_views([cloud, cloud], np.zeros((2, 3)), rig)
    np.testing.assert_array_equal(fused.semantic, again.semantic)
    np.testing.assert_allclose(fused.confidence, again.confidence, rtol=1e-6)


def test_a_nearer_surface_of_another_view_hides_a_far_one(rig):
    eye = np.array([0.0, 0.0, rig.camera_height])
    near = np.array([1.0, 0.3, 0.5])
    far = eye + 2.2 * (near - eye)  # on the same ray from the omni viewpoint, farther
    views = [_cloud(near[None], [VERTICAL], [PX], [0.6]), _cloud(far[None], [FLOOR], [PZ], [0.9])]
    fused = fuse_views(views, np.zeros((2, 3)), rig, FusionConfig(radius_px=0.75))
    r, c = _pixel(rig, near)
    assert _pixel(rig, far) == (r, c)
    assert fused.semantic[r, c] == VERTICAL
    assert fused.confidence[r, c] == pytest.approx(0.6)


def test_accumulate_reprojects_earlier_points_into_the_current_frame(rig):
    # The robot drives 0.5 m forward per frame; a floor mark 2 m ahead of frame 0.
    poses = np.array([[0.0, 0.0, 0.0], [0.5, 0.0, 0.0], [1.0, 0.0, 0.1]])
    mark = np.array([[2.0, 0.0, 0.0]])
    clouds = {0: _cloud(mark, [FLOOR], [PZ], [1.0])}
    empty = _cloud(np.zeros((0, 3)), [], [], [])

    @dataclass
    class F:
        index: int

    out = accumulate(
        [F(0), F(1), F(2)],
        rig,
        points_fn=lambda f, _rig: clouds.get(f.index, empty),
        poses=poses,
        config=FusionConfig(radius_px=0.75, window=2),
    )
    assert len(out) == 3
    in_1 = pose_between(poses[1], np.array([2.0, 0.0, 0.0]))  # the mark in frame 1
    r, c = _pixel(rig, [in_1[0], in_1[1], 0.0])
    assert out[1].semantic[r, c] == FLOOR
    rows, cols = np.nonzero(out[1].semantic != IGNORE)
    assert len(rows) >= 1 and np.abs(rows - r).max() <= 1 and np.abs(cols - c).max() <= 1
    assert np.all(out[2].semantic == IGNORE)  # frame 0 has left the window of 2


def test_fusion_rejects_mismatched_poses(rig):
    with pytest.raises(ValueError, match=r"poses must have shape \(1, 3\)"):
        fuse_views([_cloud(np.zeros((1, 3)), [0], [0], [1.0])], np.zeros((2, 3)), rig)


# --------------------------------------------------------------------------------------
# a simulated 360 deg rotation in the tiny building (range-camera labels, laser registration)
# --------------------------------------------------------------------------------------


def _coverage_and_precision(labels, frame):
    known = (labels.semantic != IGNORE) & frame.omni_valid
    floor = known & (labels.semantic == FLOOR)
    coverage = known.sum() / frame.omni_valid.sum()
    precision = (floor & (frame.omni_semantic == FLOOR)).sum() / max(
        1, floor.sum()
    )  # ground truth: test only
    return float(coverage), float(precision), int(floor.sum())


@pytest.fixture(scope="module")
def rotation(rig):
    building = generate_building(BuildingConfig.tiny(), seed=0, style="office")
    frames = list(
        simulate_sequence(building, rig, TrajectoryConfig(kind="rotation", num_frames=54), seed=0)
    )
    return frames


def test_fused_rotation_covers_the_view_and_keeps_floor_precision(rig, rotation):
    frames = rotation
    single = _coverage_and_precision(rangecam_labels(frames[0], rig), frames[0])
    fused_labels = fuse_rotation(frames, rig)
    fused = _coverage_and_precision(fused_labels, frames[0])
    # Floor precision of the per-frame range-camera labels over the sequence (the fusion's input).
    tp = fp = 0
    for f in frames[::4]:
        lab = rangecam_labels(f, rig).semantic
        floor = (lab == FLOOR) & f.omni_valid
        tp += int((floor & (f.omni_semantic == FLOOR)).sum())
        fp += int((floor & (f.omni_semantic != FLOOR)).sum())
    per_frame = tp / (tp + fp)
    print(
        f"coverage single {single[0]:.3f} fused {fused[0]:.3f}; floor precision single {single[1]:.3f} "
        f"fused {fused[1]:.3f} per-frame pooled {per_frame:.3f}; fused floor px {fused[2]}"
    )
    assert fused[0] > 5 * single[0]
    assert fused[2] > 5 * single[2]
    # Fusion keeps the per-frame labels' floor precision (registration adds no visible error).
    assert fused[1] >= per_frame - 0.01
    assert fused[1] >= 0.97
    assert fused_labels.confidence[fused_labels.semantic == IGNORE].max() == 0
