"""Percepts from network outputs (omnideep.runtime.perception.OnnxPerception)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from omnideep.mapping.range_regression import (
    RangeRegression,
    beam_directions,
    fit_range_regression,
    floor_pixels,
)
from omnideep.runtime.perception import OnnxPerception
from omnideep.sim.simulator import RigConfig


def _floor_disc_model(camera, height: float, radius_m: float):
    """A fake network: floor logits for the floor within ``radius_m`` of the robot."""
    centre, _ = beam_directions(camera, height, np.zeros(1))
    r_px = np.linalg.norm(floor_pixels(camera, height, [radius_m, 0.0])[0] - centre)
    v, u = np.mgrid[0 : camera.height, 0 : camera.width]
    floor = np.hypot(u - centre[0], v - centre[1]) < r_px
    logits = np.stack([np.where(floor, -4.0, 4.0), np.where(floor, 4.0, -4.0)]).astype(np.float32)
    return lambda rgb: {"freespace": logits[None]}


def _frame(camera) -> SimpleNamespace:
    # the fields of a Frame that OnnxPerception reads
    return SimpleNamespace(
        omni_rgb=np.zeros((camera.height, camera.width, 3), np.uint8), time=0.0, odometry=np.zeros(3),
        laser=np.zeros(181),
    )


def _free_extent(perception, camera) -> float:
    free = perception.percept(_frame(camera)).free
    x = ((free.shape[0] - 1) / 2 - np.arange(free.shape[0])) * perception.resolution
    col = free[:, free.shape[1] // 2]
    return float(x[(col > 0.5) & (x > 0)].max())


def test_birdseye_free_space_from_the_regression_lies_where_its_ranges_say():
    rig = RigConfig()
    cam, h = rig.camera, rig.camera_height
    model = _floor_disc_model(cam, h, 1.5)
    calibrated = OnnxPerception(model, cam, h, size=(80, 80), resolution=0.05)
    assert abs(_free_extent(calibrated, cam) - 1.5) <= 0.05
    # a regression fitted on the calibration agrees with it ...
    dist = np.linspace(0.4, 3.0, 100)
    centre, _ = beam_directions(cam, h, np.zeros(1))
    radii = np.linalg.norm(floor_pixels(cam, h, np.stack([dist, 0 * dist], axis=1)) - centre, axis=1)
    same = fit_range_regression(radii, dist, degree=5, residual_threshold=0.01)
    assert abs(_free_extent(OnnxPerception(model, cam, h, size=(80, 80), resolution=0.05, range_regression=same), cam)
               - 1.5) <= 0.05
    # ... and one that reads every radius 20 % farther puts the border 20 % farther out
    far = RangeRegression(coef=tuple(1.2 * np.asarray(same.coef)), r_min=same.r_min, r_max=same.r_max)
    stretched = OnnxPerception(model, cam, h, size=(80, 80), resolution=0.05, range_regression=far)
    assert abs(_free_extent(stretched, cam) - 1.8) <= 0.06


def test_free_threshold_moves_the_floor_decision_to_that_probability():
    rig = RigConfig()
    cam, h = rig.camera, rig.camera_height
    # P(floor) = 0.3 everywhere: obstacle at the default threshold, floor at 0.25
    logit = np.float32(np.log(0.3 / 0.7))
    logits = np.stack([np.zeros((cam.height, cam.width)), np.full((cam.height, cam.width), logit)]).astype(np.float32)
    model = lambda rgb: {"freespace": logits[None]}  # noqa: E731
    default = OnnxPerception(model, cam, h, size=(40, 40), resolution=0.05).percept(_frame(cam)).free
    seen = np.isfinite(default)
    assert seen.any()
    np.testing.assert_allclose(default[seen], 0.3, atol=1e-5)
    loose = OnnxPerception(model, cam, h, size=(40, 40), resolution=0.05, free_threshold=0.25).percept(_frame(cam)).free
    assert np.all(loose[seen] > 0.5)
    strict = OnnxPerception(model, cam, h, size=(40, 40), resolution=0.05, free_threshold=0.35).percept(_frame(cam)).free
    assert np.all(strict[seen] < 0.5)
    with pytest.raises(ValueError, match="free_threshold"):
        OnnxPerception(model, cam, h, free_threshold=1.0)


def test_mirror_average_averages_with_the_mirrored_images_answer_mirrored_back():
    rig = RigConfig()
    cam, h = rig.camera, rig.camera_height
    # A fake network that answers "floor" on the image's left half only, whatever it sees,
    # and a place that depends on the image: averaged with its mirrored answer mirrored
    # back, every column gets P(floor) = 0.5 and the place logits the mean of the two.
    left = np.zeros((cam.height, cam.width), np.float32)
    left[:, : cam.width // 2] = 4.0
    seen = []

    def model(rgb):
        seen.append(rgb[0, 0, 0])
        return {
            "freespace": np.stack([np.zeros_like(left), left])[None],
            "place": np.array([[float(rgb[0, 0, 0]), 0.0, 0.0, 0.0]], np.float32),
        }

    frame = _frame(cam)
    frame.omni_rgb = frame.omni_rgb.copy()
    frame.omni_rgb[0, 0] = 8  # the mirrored image has 0 there
    single = OnnxPerception(model, cam, h)
    out = single.outputs(frame)
    assert out["place"][0] == 8.0 and len(seen) == 1
    p = single.floor_probability(out)
    assert p[:, 0].min() > 0.9 and p[:, -1].max() < 0.6
    mirrored = OnnxPerception(model, cam, h, mirror_average=True)
    out = mirrored.outputs(frame)
    assert len(seen) == 3 and seen[-1] == 0  # the second call saw the mirrored image
    np.testing.assert_allclose(mirrored.floor_probability(out), 1.0 / (1.0 + np.exp(-2.0)), rtol=1e-6)
    assert out["place"][0] == pytest.approx(4.0)
