"""Clear rays: the footprint raster, the range camera's floor fan and ``Scene.intersect(clear=)``."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import SEMANTIC
from omnideep.sim.omnicam import world_rays
from omnideep.sim.rangecam import RangeCameraConfig, range_camera_geometry
from omnideep.sim.scene import FloorFan, FootprintRaster, MeshPart, Scene, box_part

FLOOR, CLUTTER = SEMANTIC.index("floor"), SEMANTIC.index("clutter")


def test_footprint_raster_marks_every_grown_box_and_off_the_map():
    # one triangle over x in [0, 1], y in [0, 0.5]; another far away, a thin sliver
    corners = np.array([[[0, 0], [1, 0], [1, 0.5]], [[3, 3], [3.001, 3], [3.001, 4]]], np.float64)
    raster = FootprintRaster(corners, cell=0.02, grow=0.05)
    x = np.array([[0.5, -0.04, 1.04, 2.0, 3.0005, 50.0, np.inf, np.nan]], np.float32)
    y = np.array([[0.2, 0.2, 0.54, 2.0, 3.5, 0.0, 0.0, 0.0]], np.float32)
    # inside, within the growth on both sides, clear floor between, the sliver, off the map
    np.testing.assert_array_equal(raster.lookup(x, y), [[1, 1, 1, 0, 1, 1, 1, 1]])
    far = np.array([[1.08, 0.5, 2.9]], np.float32)  # beyond the growth plus a cell
    assert not raster.lookup(far, np.array([[0.2, 0.58, 3.5]], np.float32)).any()
    with pytest.raises(ValueError, match=r"\(T, 3, 2\)"):
        FootprintRaster(corners[:, :, :1], cell=0.02, grow=0.05)
    with pytest.raises(ValueError, match="one 2D shape"):
        raster.lookup(x[0], y[0])


def _cluttered_parts(rng: np.random.Generator) -> list[MeshPart]:
    """A floor of four tiles, walls, and clutter meant to trip a floor test: 2 cm poles, 3 cm
    high slabs, a table (top at 0.7 m on legs), boxes turned by random yaws, a lintel above
    the sensor's height (which no downward ray can reach)."""
    parts = [
        box_part((x0, y0, -0.1), (x0 + 4, y0 + 4, 0.0), semantic=FLOOR, object_id=0, material=k)
        for k, (x0, y0) in enumerate([(-4, -4), (0, -4), (-4, 0), (0, 0)])
    ]
    for lo, hi in (((-4.1, -4.1, 0), (4.1, -4, 2.5)), ((-4.1, 4, 0), (4.1, 4.1, 2.5)),
                   ((-4.1, -4, 0), (-4, 4, 2.5)), ((4, -4, 0), (4.1, 4, 2.5))):
        parts.append(box_part(lo, hi, semantic=CLUTTER, object_id=1, material=4))
    oid = 2
    for _ in range(12):  # poles
        x, y = rng.uniform(-3.5, 3.5, 2)
        parts.append(box_part((x, y, 0), (x + 0.02, y + 0.02, 1.5), semantic=CLUTTER, object_id=oid, material=5))
        oid += 1
    for _ in range(8):  # low slabs
        x, y = rng.uniform(-3.5, 3.0, 2)
        parts.append(box_part((x, y, 0), (x + 0.4, y + 0.3, 0.03), semantic=CLUTTER, object_id=oid, material=5))
        oid += 1
    for _ in range(6):  # turned boxes
        x, y = rng.uniform(-3.5, 3.0, 2)
        parts.append(box_part((x, y, 0), (x + 0.5, y + 0.2, 0.8), semantic=CLUTTER, object_id=oid,
                              material=6, yaw=float(rng.uniform(0, np.pi))))
        oid += 1
    parts.append(box_part((0.5, 0.5, 0.66), (1.5, 1.2, 0.7), semantic=CLUTTER, object_id=oid, material=6))
    for dx, dy in ((0.5, 0.5), (1.45, 0.5), (0.5, 1.15), (1.45, 1.15)):
        parts.append(box_part((dx, dy, 0), (dx + 0.05, dy + 0.05, 0.66), semantic=CLUTTER, object_id=oid, material=6))
    parts.append(box_part((-1, -3, 1.0), (1, -2.9, 1.2), semantic=CLUTTER, object_id=oid + 1, material=6))
    return parts


def test_clear_rays_meet_nothing_but_the_floor_before_it():
    """The fan's promise, checked against a cast of everything but the floor: every clear ray's
    first other hit lies beyond its floor point plus 1 mm (or it has none)."""
    rng = np.random.default_rng(3)
    parts = _cluttered_parts(rng)
    scene = Scene(parts, nthreads=1)
    others = Scene([p for p in parts if p.semantic != FLOOR], nthreads=1, floor_shortcut=False)
    config = RangeCameraConfig.pmd()
    geometry = range_camera_geometry(config)
    fan = FloorFan(geometry.rays_robot, config.position[2])
    fractions = []
    for _ in range(40):
        pose = np.array([*rng.uniform(-3.6, 3.6, 2), rng.uniform(-np.pi, np.pi)])
        rays = world_rays(pose, geometry.rays_robot, geometry.origin_robot)
        clear = fan.clear(scene, rays[0, :2], float(pose[2]))
        fractions.append(clear.mean())
        t_floor = -rays[clear, 2] / rays[clear, 5]
        t_other, _ = others.intersect(np.ascontiguousarray(rays[clear]))
        assert (t_other > t_floor + 1e-3).all(), f"a clear ray meets clutter before the floor at {pose}"
    assert max(fractions) > 0.3  # the test exercised the fan


@pytest.mark.parametrize("preset", ["pmd", "kinect"])
def test_intersect_of_clear_rays_gives_the_hits_of_the_floor_shortcut(preset):
    """In a default building along a tour: the same distances and triangles to the bit."""
    from omnideep.sim.building import BuildingConfig, generate_building
    from omnideep.sim.simulator import TrajectoryConfig, sequence_trajectory

    building = generate_building(BuildingConfig.tiny(), seed=2, style="lab")
    scene = building.scene(nthreads=1)
    config = RangeCameraConfig.from_dict({"preset": preset})
    geometry = range_camera_geometry(config)
    fan = FloorFan(geometry.rays_robot, config.position[2])
    poses = sequence_trajectory(building, TrajectoryConfig(num_frames=8), seed=5).poses
    used = 0.0
    for pose in poses:
        rays = world_rays(pose, geometry.rays_robot, geometry.origin_robot)
        clear = fan.clear(scene, rays[0, :2], float(pose[2]))
        used = max(used, clear.mean())
        t, tri = scene.intersect(rays, clear=clear)
        t_ref, tri_ref = scene.intersect(rays)
        np.testing.assert_array_equal(tri, tri_ref)
        np.testing.assert_array_equal(t, t_ref)
    assert used > 0.3
    with pytest.raises(ValueError, match="clear must have shape"):
        scene.intersect(rays, clear=clear[:-1])


def test_floor_fan_never_clears_rays_that_do_not_go_down():
    rays = np.array([[1, 0, 0], [0, 1, 0.1], [0.6, 0, -0.8]], np.float32)
    parts = [box_part((-5, -5, -0.1), (5, 5, 0.0), semantic=FLOOR, object_id=0, material=0),
             box_part((6, 6, 0), (6.5, 6.5, 1), semantic=CLUTTER, object_id=1, material=1)]
    fan = FloorFan(rays, 1.0)
    np.testing.assert_array_equal(fan.clear(Scene(parts, nthreads=1), np.zeros(2), 0.0), [False, False, True])
    with pytest.raises(ValueError, match="height > 0"):
        FloorFan(rays, 0.0)
