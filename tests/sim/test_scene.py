"""The ray caster: packed rays, the lean intersect path, per-triangle tables and shadow rays."""

from __future__ import annotations

import numpy as np
import pytest

from omnideep.classes import SEMANTIC
from omnideep.sim.scene import FloorRaster, MeshPart, Scene, box_part, ray_buffer

FLOOR, CLUTTER = SEMANTIC.index("floor"), SEMANTIC.index("clutter")


@pytest.fixture(scope="module")
def scene() -> Scene:
    # a floor slab (top at z = 0) and a 1 m cube standing on it at x in [2, 3]
    return Scene(
        [
            box_part((-5, -5, -0.1), (5, 5, 0.0), semantic=FLOOR, object_id=0, material=0),
            box_part((2, -0.5, 0), (3, 0.5, 1), semantic=CLUTTER, object_id=4, material=3),
        ],
        nthreads=1,
    )


def _rays() -> tuple[np.ndarray, np.ndarray]:
    """From (0, 0, 0.5): +x (the cube's face at 2 m), straight down (the floor at 0.5 m),
    straight up (nothing), and down-forward at 45 deg (the floor at 0.5 * sqrt 2 m)."""
    o = np.tile(np.array([[0.0, 0.0, 0.5]], np.float32), (4, 1))
    s = np.float32(np.sqrt(0.5))
    d = np.array([[1, 0, 0], [0, 0, -1], [0, 0, 1], [s, 0, -s]], np.float32)
    return o, d


def test_ray_buffer_packs_origin_then_direction_and_rejects_bad_shapes():
    o, d = _rays()
    rays = ray_buffer(np.broadcast_to(o[0], o.shape), d)
    assert rays.shape == (4, 6) and rays.dtype == np.float32 and rays.flags.c_contiguous
    np.testing.assert_array_equal(rays[:, :3], o)
    np.testing.assert_array_equal(rays[:, 3:], d)
    with pytest.raises(ValueError, match=r"\(N, 3\)"):
        ray_buffer(o, d[:3])


def test_intersect_gives_distance_and_triangle_with_a_sentinel_for_misses(scene):
    o, d = _rays()
    t, tri = scene.intersect(ray_buffer(o, d))
    np.testing.assert_allclose(t[[0, 1, 3]], [2.0, 0.5, 0.5 * np.sqrt(2)], rtol=1e-5)
    assert t[2] == np.inf and tri[2] == scene.num_triangles
    assert tri.dtype == np.int64
    assert scene.tri_semantic[tri[0]] == CLUTTER and scene.tri_object[tri[0]] == 4
    assert scene.tri_semantic[tri[1]] == FLOOR
    # per-triangle tables read 0 / -1 for the miss sentinel
    np.testing.assert_array_equal(scene.triangle_normals(tri)[:, 2], 0.0)
    np.testing.assert_array_equal(scene.triangle_materials(tri), [3, 0, -1, 0])
    np.testing.assert_allclose(np.abs(scene.triangle_normals(tri)[:, 0]), [1, 0, 0], atol=1e-6)


def test_cast_rays_hits_match_the_triangles_and_face_the_rays(scene):
    o, d = _rays()
    hits = scene.cast_rays(ray_buffer(o, d))
    np.testing.assert_array_equal(hits.hit, [True, True, False, True])
    np.testing.assert_array_equal(hits.semantic, [CLUTTER, FLOOR, SEMANTIC.index("void"), FLOOR])
    np.testing.assert_array_equal(hits.object_id, [4, 0, -1, 0])
    np.testing.assert_array_equal(hits.material, [3, 0, -1, 0])
    np.testing.assert_allclose(
        hits.normal, [[-1, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 1]], atol=1e-6
    )
    np.testing.assert_allclose(
        hits.point[[0, 1, 3]], [[2, 0, 0.5], [0, 0, 0], [0.5, 0, 0]], atol=1e-5
    )
    np.testing.assert_array_equal(hits.triangle, scene.intersect(ray_buffer(o, d))[1])
    # the (origins, directions) entry point gives the same hits
    again = scene.cast(o, d)
    for name in ("t", "point", "normal", "semantic", "object_id", "material", "hit", "triangle"):
        np.testing.assert_array_equal(getattr(again, name), getattr(hits, name), err_msg=name)


def test_normals_turned_towards_a_shared_viewpoint_match_the_per_ray_turn(scene):
    # many rays from one point inside the cube's reach and from below the floor slab's top:
    # per-triangle facing (viewpoint) and per-ray facing agree on every hit
    rng = np.random.default_rng(0)
    for origin in ((0.0, 0.0, 0.5), (2.5, 0.0, -0.05), (2.5, 2.0, 0.3)):
        d = rng.normal(size=(500, 3)).astype(np.float32)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        rays = ray_buffer(np.broadcast_to(np.float32(origin), d.shape), d)
        per_ray = scene.cast_rays(rays)
        shared = scene.cast_rays(rays, viewpoint=np.asarray(origin))
        assert per_ray.hit.any()
        np.testing.assert_array_equal(shared.normal, per_ray.normal)
        np.testing.assert_array_equal(shared.triangle, per_ray.triangle)
        facing = np.einsum("ij,ij->i", shared.normal, d)
        assert (facing[shared.hit] <= 0).all()


def test_packed_entry_points_reject_unpacked_rays(scene):
    o, d = _rays()
    with pytest.raises(ValueError, match=r"\(N, 6\) float32"):
        scene.intersect(ray_buffer(o, d).astype(np.float64))
    with pytest.raises(ValueError, match=r"\(N, 6\) float32"):
        scene.occluded_segments(ray_buffer(o, d)[:, :3].copy())


def test_occlusion_of_segments_and_of_bounded_rays_agree(scene):
    o, d = _rays()
    # the cube is 2 m away along +x and the floor 0.5 m below: blocked beyond, free short of it
    for dist, expected in (
        ([2.5, 0.6, 3.0, 0.8], [True, True, False, True]),
        ([1.5, 0.4, 3.0, 0.6], [False, False, False, False]),
    ):
        dist = np.asarray(dist, np.float32)
        np.testing.assert_array_equal(scene.occluded(o, d, dist), expected)
        seg = ray_buffer(o, d * dist[:, None])
        np.testing.assert_array_equal(scene.occluded_segments(seg), expected)
    with pytest.raises(ValueError, match="distances"):
        scene.occluded(o, d, np.ones(2, np.float32))


def _full_scene(scene: Scene) -> Scene:
    """The same world cast without the floor shortcut."""
    parts = [
        MeshPart(scene.vertices, scene.triangles, semantic=0, object_id=0, material=0)
    ]
    return Scene(parts, nthreads=1, floor_shortcut=False)


def test_floor_shortcut_gives_the_hits_of_the_full_cast(scene):
    # rays from heights 0.05..2 m in every direction, many aimed at the cube's foot (ties
    # of the floor and the cube's faces) and at the slab's edge (outside the floor)
    assert scene.floor_shortcut
    full = _full_scene(scene)
    assert not full.floor_shortcut
    rng = np.random.default_rng(0)
    n = 20000
    o = np.column_stack([rng.uniform(-6, 6, n), rng.uniform(-6, 6, n), rng.uniform(0.05, 2, n)])
    target = np.column_stack(
        [
            np.where(rng.random(n) < 0.5, rng.choice([2.0, 3.0, 5.0, -5.0], n), rng.uniform(-6, 6, n)),
            rng.uniform(-6, 6, n),
            np.where(rng.random(n) < 0.8, 0.0, rng.uniform(-1, 3, n)),
        ]
    )
    d = target - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    rays = ray_buffer(o.astype(np.float32), d.astype(np.float32))
    t, tri = scene.intersect(rays)
    t_ref, tri_ref = full.intersect(rays)
    np.testing.assert_array_equal(tri, tri_ref)
    hit = tri_ref < scene.num_triangles
    np.testing.assert_array_equal(np.isfinite(t), hit)
    np.testing.assert_allclose(t[hit], t_ref[hit], rtol=0, atol=1e-5)
    assert (scene.tri_semantic[tri[hit]] == FLOOR).mean() > 0.3  # the floor was exercised
    # rays that start at or below the floor go through the full cast
    below = rays.copy()
    below[:, 2] = -0.05
    np.testing.assert_array_equal(scene.intersect(below)[1], full.intersect(below)[1])


def test_floor_raster_marks_edges_unsure_and_outside_none():
    # two triangles of the unit square, split along its diagonal
    corners = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], np.float64)
    raster = FloorRaster(corners, np.array([7, 9]), cell=0.05, margin=1e-3)
    x = np.array([0.9, 0.1, 0.5, 2.0, np.inf, 0.0], np.float32)
    y = np.array([0.1, 0.9, 0.5, 0.5, 0.0, 0.5], np.float32)
    np.testing.assert_array_equal(
        raster.lookup(x, y),
        [7, 9, FloorRaster.UNSURE, FloorRaster.NONE, FloorRaster.NONE, FloorRaster.UNSURE],
    )
    with pytest.raises(ValueError, match=r"\(T, 3, 2\)"):
        FloorRaster(corners[:, :, :1], np.array([7, 9]), cell=0.05, margin=1e-3)
    assert raster.lookup(np.float32([np.nan, -np.inf]), np.float32([0.5, 0.5])).tolist() == [
        FloorRaster.NONE
    ] * 2


def test_floor_raster_lookup_reads_the_cell_each_point_lies_in():
    corners = np.array([[[0, 0], [3, 0], [3, 2]], [[0, 0], [3, 2], [0, 2]]], np.float64)
    raster = FloorRaster(corners, np.array([4, 5]), cell=0.02, margin=1e-3)
    rng = np.random.default_rng(1)
    x = rng.uniform(-0.5, 3.5, 20000).astype(np.float32)
    y = rng.uniform(-0.5, 2.5, 20000).astype(np.float32)
    u = (x.astype(np.float64) - raster.origin[0]) / raster.cell
    v = (y.astype(np.float64) - raster.origin[1]) / raster.cell
    away = (np.abs(u - np.round(u)) > 1e-3) & (np.abs(v - np.round(v)) > 1e-3)  # off cell edges
    i, j = np.floor(u).astype(int), np.floor(v).astype(int)
    on = (i >= 0) & (i < raster.shape[0]) & (j >= 0) & (j < raster.shape[1])
    expected = np.full(len(x), FloorRaster.NONE)
    expected[on] = raster.owner[i[on], j[on]]
    np.testing.assert_array_equal(raster.lookup(x, y)[away], expected[away])
