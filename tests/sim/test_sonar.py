"""The Pioneer sonar ring: layout, echoes off perpendicular walls, specular misses, wide beams."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from omnideep.classes import SEMANTIC
from omnideep.sim.scene import Scene, box_part
from omnideep.sim.sonar import SONAR_RING, SonarConfig, render_sonar, sonar_rays

IDEAL = SonarConfig(noise_std=0.0, noise_relative=0.0, dropout_rate=0.0)
FLOOR, VERTICAL = SEMANTIC.index("floor"), SEMANTIC.index("vertical")


def _wall_scene(x_wall: float = 2.0, extra=()) -> Scene:
    """A floor and one wall, the plane x = x_wall (normal -x facing the robot at the origin)."""
    parts = [
        box_part((-20, -20, -0.1), (20, 20, 0.0), semantic=FLOOR, object_id=0, material=0),
        box_part(
            (x_wall, -20, 0.0), (x_wall + 0.1, 20, 3.0), semantic=VERTICAL, object_id=0, material=1
        ),
        *extra,
    ]
    return Scene(parts, nthreads=1)


def test_ring_layout_is_the_pioneer_3dx():
    front, rear = SONAR_RING[:8, 2], SONAR_RING[8:, 2]
    np.testing.assert_array_equal(np.sort(front), [-90, -50, -30, -10, 10, 30, 50, 90])
    # the rear array mirrors the front one to the back (azimuth a -> 180 - a)
    np.testing.assert_allclose(
        np.sort(np.mod(180 - rear, 360) - np.where(np.mod(180 - rear, 360) > 180, 360, 0)),
        np.sort(front),
    )
    assert (SONAR_RING[:8, 0] > 0).all() and (SONAR_RING[8:, 0] < 0).all()
    assert (np.hypot(SONAR_RING[:, 0], SONAR_RING[:, 1]) < 0.26).all()  # on the body
    origins, dirs = sonar_rays(IDEAL)
    assert origins.shape == dirs.shape == (16 * IDEAL.rays_per_sonar, 3)
    axis = dirs.reshape(16, -1, 3)[:, 0]
    np.testing.assert_allclose(
        np.degrees(np.arctan2(axis[:, 1], axis[:, 0])), SONAR_RING[:, 2], atol=1e-4
    )
    cone = np.degrees(
        np.arccos(np.clip(np.einsum("sri,si->sr", dirs.reshape(16, -1, 3), axis), -1, 1))
    )
    assert cone.max() == pytest.approx(IDEAL.beam_half_angle_deg, abs=1e-3)


@pytest.mark.parametrize("sonar", [3, 1, 11])
def test_perpendicular_wall_echoes_at_its_distance(sonar):
    scene = _wall_scene(2.0)
    yaw = -math.radians(SONAR_RING[sonar, 2])  # point this sonar's axis along +x
    ranges = render_sonar(scene, np.array([0.0, 0.0, yaw]), IDEAL, np.random.default_rng(0))
    x_transducer = math.cos(yaw) * SONAR_RING[sonar, 0] - math.sin(yaw) * SONAR_RING[sonar, 1]
    assert ranges[sonar] == pytest.approx(2.0 - x_transducer, abs=1e-3)
    assert ranges.shape == (16,) and ranges.dtype == np.float32


def test_grazing_incidence_is_a_specular_miss():
    scene = _wall_scene(1.5)
    for off_deg in (60.0, 75.0):
        yaw = -math.radians(SONAR_RING[3, 2]) + math.radians(
            off_deg
        )  # axis 60-75 deg off the normal
        ranges = render_sonar(scene, np.array([0.0, 0.0, yaw]), IDEAL, np.random.default_rng(0))
        assert ranges[3] == IDEAL.max_range
    # the same wall within the specular angle echoes
    yaw = -math.radians(SONAR_RING[3, 2]) + math.radians(20.0)
    assert render_sonar(scene, np.array([0.0, 0.0, yaw]), IDEAL, np.random.default_rng(0))[3] < 2.0


def test_wide_beam_sees_an_object_off_its_axis():
    # a 0.3 m bin 10 deg off sonar 3's axis at 2 m: inside the 15 deg cone, outside a 3 deg one
    a = math.radians(10.0)
    px, py = 2.0 * math.cos(a), 2.0 * math.sin(a)
    pole = box_part(
        (px, py - 0.15, 0.0), (px + 0.3, py + 0.15, 0.6), semantic=VERTICAL, object_id=1, material=1
    )
    scene = Scene(
        [box_part((-20, -20, -0.1), (20, 20, 0.0), semantic=FLOOR, object_id=0, material=0), pole],
        nthreads=1,
    )
    yaw = -math.radians(SONAR_RING[3, 2])
    narrow = dataclasses.replace(IDEAL, beam_half_angle_deg=3.0, specular_angle_deg=60.0)
    wide = dataclasses.replace(IDEAL, specular_angle_deg=60.0)
    assert (
        render_sonar(scene, np.array([0.0, 0.0, yaw]), narrow, np.random.default_rng(0))[3]
        == IDEAL.max_range
    )
    assert render_sonar(scene, np.array([0.0, 0.0, yaw]), wide, np.random.default_rng(0))[3] < 2.1


def test_limits_and_config_errors():
    scene = _wall_scene(0.2)  # closer than min_range to the front sonars
    yaw = -math.radians(SONAR_RING[3, 2])
    assert (
        render_sonar(scene, np.array([0.0, 0.0, yaw]), IDEAL, np.random.default_rng(0))[3]
        == IDEAL.min_range
    )
    with pytest.raises(ValueError, match="cone"):
        SonarConfig.from_dict({"cone": 10})
    with pytest.raises(ValueError, match="beam_half_angle_deg"):
        SonarConfig(beam_half_angle_deg=100.0)
