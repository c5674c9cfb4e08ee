"""Azimuth rotation of omni batches: image, pixel labels, valid mask and door bins turn together."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from omnideep.datamodules.augment import OmniAugment, rotate_batch, rotate_layout
from omnideep.datamodules.omni import collate_samples, frame_sample

from omnideep.classes import IGNORE, LAYOUT
from omnideep.data.labelled import groundtruth_targets
from omnideep.labels.doors import door_azimuth_targets

NUM_BINS = 64


pytestmark = pytest.mark.usefixtures("one_torch_thread")


@pytest.fixture(scope="module")
def turned_frames(repo_root):
    """One tiny-building frame and the same place rendered after the robot turned right by a
    quarter turn and by an eighth of a turn (yaw - 90 deg, yaw - 45 deg)."""
    from omnideep.data.config import load_config
    from omnideep.data.generate import SplitWorld, plan_dataset

    config = load_config(repo_root / "configs" / "data" / "tiny.yaml")
    world = SplitWorld(config, nthreads=1)
    sequence = plan_dataset(config).sequences[0]
    frame = next(world.frames(sequence, 2, 3))
    _, sim = world._get(sequence.building)
    rng = np.random.default_rng(0)
    turned = {}
    for k in (NUM_BINS // 4, NUM_BINS // 8):
        pose = frame.pose.copy()
        pose[2] -= k * 2 * math.pi / NUM_BINS
        turned[k] = sim.render(pose, rng=rng)
    return frame, turned


def _batch(frame):
    return collate_samples([frame_sample(frame, groundtruth_targets(frame), num_bins=NUM_BINS)])


def _center(frame):
    h, w = frame.omni_valid.shape
    return ((w - 1) / 2, (h - 1) / 2)


@pytest.mark.parametrize("quarter", [True, False])
def test_rotating_the_image_matches_the_robot_turning(turned_frames, quarter):
    frame, turned = turned_frames
    k = NUM_BINS // 4 if quarter else NUM_BINS // 8
    other = turned[k]
    out = rotate_batch(_batch(frame), torch.tensor([k]), center=_center(frame))
    want = _batch(other)
    both = want["valid"][0] & out["valid"][0]
    sem_ok = (out["semantic"][0] == want["semantic"][0])[both & (want["semantic"][0] != IGNORE)]
    assert sem_ok.float().mean() > 0.95
    lay = out["layout"][0]
    known = both & (want["layout"][0] != IGNORE) & (lay != IGNORE)
    if quarter:  # a quarter turn swaps plane-x and plane-y exactly
        assert (lay == want["layout"][0])[known].float().mean() > 0.95
    else:  # 45 deg from every quarter turn: only plane-z can be kept
        assert set(torch.unique(lay[both]).tolist()) <= {LAYOUT.index("plane-z"), IGNORE}
    # Door bins roll exactly with the image (door geometry only, no occlusion test).
    door_a, _ = door_azimuth_targets(frame, NUM_BINS)
    door_b, _ = door_azimuth_targets(other, NUM_BINS)
    rolled = rotate_batch({"image": torch.zeros(1, 3, 8, 8), "door": torch.tensor(door_a)[None]},
                          torch.tensor([k]), center=(3.5, 3.5))["door"][0]
    assert door_a.sum() > 0
    assert (rolled.numpy() != door_b).sum() <= 2  # at most a bin at each post from rounding
    # The colour image turns the same way as the labels: rotated RGB is close to the rendered one.
    diff = (out["image"][0] - want["image"][0]).abs().mean(0)[both]
    same = (_batch(frame)["image"][0] - want["image"][0]).abs().mean(0)[both]
    assert diff.mean() < 0.5 * same.mean()


def test_rotate_layout_swaps_on_odd_quarters_and_ignores_between():
    x, y, z = (LAYOUT.index(n) for n in ("plane-x", "plane-y", "plane-z"))
    layout = torch.tensor([[[x, y, z, IGNORE]]]).repeat(4, 1, 1)
    bins = torch.tensor([0, 16, 32, 8])  # 0, 90, 180, 45 degrees with 64 bins
    out = rotate_layout(layout, bins, 64, math.radians(10))
    assert out[0, 0].tolist() == [x, y, z, IGNORE]
    assert out[1, 0].tolist() == [y, x, z, IGNORE]
    assert out[2, 0].tolist() == [x, y, z, IGNORE]
    assert out[3, 0].tolist() == [IGNORE, IGNORE, z, IGNORE]


def test_rotation_pads_labels_with_ignore_and_keeps_label_values():
    b, h, w = 2, 16, 16
    batch = {
        "image": torch.rand(b, 3, h, w),
        "valid": torch.ones(b, h, w, dtype=torch.bool),
        "semantic": torch.randint(0, 3, (b, h, w)),
        "freespace": torch.randint(0, 2, (b, h, w)),
        "layout": torch.full((b, h, w), 2),
        "confidence": torch.rand(b, h, w),
        "place": torch.tensor([1, 2]),
        "door": torch.zeros(b, 8),
        "door_state": torch.full((b, 8), IGNORE),
    }
    out = rotate_batch(batch, torch.tensor([0, 1]), center=(7.5, 7.5))  # 0 and 45 degrees
    for key in ("semantic", "freespace", "layout", "confidence", "valid"):
        assert torch.equal(out[key][0], batch[key][0]), key
    assert torch.allclose(out["image"][0], batch["image"][0], atol=1e-5)
    # Corners of the 45-degree turn come from outside the image.
    assert out["semantic"][1, 0, 0] == IGNORE and not out["valid"][1, 0, 0]
    assert set(torch.unique(out["semantic"][1]).tolist()) <= {0, 1, 2, IGNORE}
    assert torch.equal(out["place"], batch["place"])
    with pytest.raises(ValueError, match=r"bins must be \(2,\)"):
        rotate_batch(batch, torch.tensor([1]), center=(7.5, 7.5))


def test_omni_augment_keeps_the_image_in_range_and_is_seeded():
    batch = {"image": torch.rand(3, 3, 32, 32), "door": torch.zeros(3, 16), "semantic": torch.zeros(3, 32, 32, dtype=torch.long)}
    aug = OmniAugment((15.5, 15.5))
    torch.manual_seed(3)
    a = aug(batch)
    torch.manual_seed(3)
    b = aug(batch)
    assert torch.equal(a["image"], b["image"])
    assert a["image"].min() >= 0 and a["image"].max() <= 1
    assert not torch.equal(a["image"], batch["image"])
