"""Styles, materials, procedural textures and shading (lights, shadows, highlights)."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from omnideep.classes import PLACE, SEMANTIC
from omnideep.sim.appearance import (
    HELD_OUT_STYLES,
    STYLES,
    TRAIN_STYLES,
    Family,
    Material,
    MaterialTable,
    Surface,
    _light_pairs,
    albedo,
    get_style,
    shade,
)
from omnideep.sim.building import Building, BuildingConfig, generate_building
from omnideep.sim.floorplan import FloorPlan, Region
from omnideep.sim.omnicam import cast_omni, default_omni_camera, omni_geometry
from omnideep.sim.scene import box_part

FLOOR, VERTICAL, CLUTTER, CEILING = (
    SEMANTIC.index(n) for n in ("floor", "vertical", "clutter", "ceiling")
)


# ---------------------------------------------------------------------------------------
# styles
# ---------------------------------------------------------------------------------------


def test_styles_split_into_train_and_held_out():
    assert set(TRAIN_STYLES) | set(HELD_OUT_STYLES) == set(STYLES)
    assert not set(TRAIN_STYLES) & set(HELD_OUT_STYLES)
    assert {"office", "lab", "school"} <= set(TRAIN_STYLES)
    assert {"hospital", "warehouse"} <= set(HELD_OUT_STYLES)
    assert all(get_style(s).held_out == (s in HELD_OUT_STYLES) for s in STYLES)


def _families(names):
    return {f for n in names for fams in get_style(n).families.values() for f in fams}


def _colours(names):
    return [c for n in names for cols in get_style(n).palette.values() for c in cols]


def test_held_out_styles_share_no_texture_family_with_training_styles():
    assert _families(TRAIN_STYLES).isdisjoint(_families(HELD_OUT_STYLES))
    assert _families(TRAIN_STYLES) | _families(HELD_OUT_STYLES) == set(Family)


def test_held_out_palettes_share_no_colour_with_training_palettes():
    train = np.array(_colours(TRAIN_STYLES))
    held = np.array(_colours(HELD_OUT_STYLES))
    d = np.linalg.norm(train[:, None, :] - held[None, :, :], axis=-1)
    assert d.min() >= 0.06, d.min()


def test_every_style_covers_every_surface():
    for name in STYLES:
        st = get_style(name)
        assert set(st.families) == set(Surface) and set(st.palette) == set(Surface)
        for lo, hi in (st.floor_gloss, st.light_intensity, st.ambient):
            assert 0 <= lo <= hi


def test_unknown_style_names_the_known_ones():
    with pytest.raises(ValueError, match="office"):
        get_style("igloo")


def test_buildings_only_use_their_styles_families():
    b = generate_building(BuildingConfig.tiny(), seed=2, style="warehouse")
    used = {m.family for m in b.materials}
    assert used <= _families(["warehouse"])
    assert used.isdisjoint(_families(TRAIN_STYLES))


def test_material_table_is_deterministic():
    def draw(seed):
        t = MaterialTable("school")
        rng = np.random.default_rng(seed)
        for s in Surface:
            t.add(s, rng)
        return t.materials

    assert draw(4) == draw(4)
    assert draw(4) != draw(5)
    for m in draw(4):
        assert all(0.0 <= x <= 1.0 for x in (*m.base, *m.accent))


# ---------------------------------------------------------------------------------------
# textures
# ---------------------------------------------------------------------------------------


def _material(family: Family, **kw) -> Material:
    args = dict(
        surface=Surface.FLOOR,
        family=family,
        base=(0.8, 0.7, 0.6),
        accent=(0.1, 0.1, 0.1),
        scale=0.5,
    )
    args.update(kw)
    return Material(**args)


@pytest.mark.parametrize("family", list(Family))
@pytest.mark.parametrize("vertical", [False, True])
def test_every_family_gives_valid_albedo(family, vertical):
    rng = np.random.default_rng(0)
    n = 3000
    p = rng.uniform(0, 6, (n, 3)).astype(np.float32)
    nrm = np.tile(np.array([1.0, 0, 0] if vertical else [0, 0, 1.0], np.float32), (n, 1))
    a = albedo([_material(family)], np.zeros(n, np.int64), p, nrm)
    assert a.shape == (n, 3) and a.dtype == np.float32
    assert np.isfinite(a).all() and a.min() >= 0.0 and a.max() <= 1.0


def test_tiles_have_grout_lines():
    mats = [_material(Family.TILES)]
    centre = np.array([[0.25, 0.25, 0.0]], np.float32)
    grout = np.array([[0.502, 0.25, 0.0]], np.float32)
    up = np.array([[0, 0, 1.0]], np.float32)
    a_c = albedo(mats, np.zeros(1, np.int64), centre, up)[0]
    a_g = albedo(mats, np.zeros(1, np.int64), grout, up)[0]
    assert np.allclose(a_g, 0.1) and a_c.mean() > 0.4


def test_brick_walls_show_mortar_and_textures_vary():
    rng = np.random.default_rng(1)
    n = 4000
    p = np.stack([np.full(n, 2.0), rng.uniform(0, 4, n), rng.uniform(0, 2.5, n)], 1).astype(
        np.float32
    )
    wall = np.tile(np.array([[-1.0, 0, 0]], np.float32), (n, 1))
    a = albedo([_material(Family.BRICK, scale=0.25)], np.zeros(n, np.int64), p, wall)
    mortar = np.all(np.isclose(a, 0.1), axis=1).mean()
    assert 0.03 < mortar < 0.4
    for fam in (Family.CARPET, Family.PLANKS, Family.LINOLEUM, Family.CONCRETE):
        floor = np.tile(np.array([[0, 0, 1.0]], np.float32), (n, 1))
        assert (
            albedo([_material(fam)], np.zeros(n, np.int64), p[:, [1, 2, 0]], floor).std(0).max()
            > 0.01
        )


def test_albedo_rejects_bad_shapes():
    with pytest.raises(ValueError, match=r"\(2, 3\)"):
        albedo(
            [_material(Family.PLAIN)],
            np.zeros(2, np.int64),
            np.zeros((3, 3), np.float32),
            np.zeros((2, 3)),
        )


# ---------------------------------------------------------------------------------------
# shading
# ---------------------------------------------------------------------------------------

T = 0.15  # wall thickness
LIGHT = (2.1, 2.1, 2.9)


def _room(blockers=(), floor_gloss: float | None = None) -> Building:
    """A 4 x 4 m room with one ceiling light, a low box on the floor and extra blockers."""
    table = MaterialTable("office")
    rng = np.random.default_rng(0)
    m_floor, m_wall, m_ceil, m_box = (
        table.add(s, rng) for s in (Surface.FLOOR, Surface.WALL, Surface.CEILING, Surface.WOOD)
    )
    materials = list(table.materials)
    if floor_gloss is not None:
        materials[m_floor] = dataclasses.replace(
            materials[m_floor], gloss=floor_gloss, shininess=60.0
        )
    lo, hi, h = 0.1, 4.1, 3.0
    parts = [
        box_part((lo, lo, -0.05), (hi, hi, 0.0), semantic=FLOOR, object_id=0, material=m_floor),
        box_part((lo, lo, h), (hi, hi, h + 0.05), semantic=CEILING, object_id=0, material=m_ceil),
        box_part(
            (lo - T / 2, lo, 0),
            (lo + T / 2, hi, h),
            semantic=VERTICAL,
            object_id=0,
            material=m_wall,
        ),
        box_part(
            (hi - T / 2, lo, 0),
            (hi + T / 2, hi, h),
            semantic=VERTICAL,
            object_id=0,
            material=m_wall,
        ),
        box_part(
            (lo, lo - T / 2, 0),
            (hi, lo + T / 2, h),
            semantic=VERTICAL,
            object_id=0,
            material=m_wall,
        ),
        box_part(
            (lo, hi - T / 2, 0),
            (hi, hi + T / 2, h),
            semantic=VERTICAL,
            object_id=0,
            material=m_wall,
        ),
        box_part((1.0, 1.9, 0.0), (1.4, 2.3, 0.5), semantic=CLUTTER, object_id=1, material=m_box),
    ]
    parts += [
        box_part(a, b, semantic=CLUTTER, object_id=2 + k, material=m_box)
        for k, (a, b) in enumerate(blockers)
    ]
    res = 0.05
    n = 84
    c = (np.arange(n) + 0.5) * res
    gx, gy = np.meshgrid(c, c)
    inside = (gx >= lo) & (gx <= hi) & (gy >= lo) & (gy <= hi)
    walls = inside & ~(
        (gx > lo + T / 2 + res / 2)
        & (gx < hi - T / 2 - res / 2)
        & (gy > lo + T / 2 + res / 2)
        & (gy < hi - T / 2 - res / 2)
    )
    box = (gx > 1.0 - res / 2) & (gx < 1.4 + res / 2) & (gy > 1.9 - res / 2) & (gy < 2.3 + res / 2)
    region = np.where(inside, 0, -1).astype(np.int16)
    plan = FloorPlan((Region(PLACE.index("room"), lo, lo, hi, hi),), frozenset(), (), T, (4.2, 4.2))
    return Building(
        seed=0,
        style="office",
        parts=parts,
        doors=np.zeros((0, 7), np.float32),
        map_origin=(0.0, 0.0),
        map_resolution=res,
        place_map=np.where(inside, PLACE.index("room"), 255).astype(np.uint8),
        free_map=inside & ~walls & ~box,
        lights=np.array([[*LIGHT, 1.8]], np.float32),
        ceiling_height=h,
        waypoints=np.zeros((0, 3), np.float32),
        materials=materials,
        plan=plan,
        region_map=region,
    )


def _radiance_at(b: Building, camera, target, seed: int = 0) -> np.ndarray:
    o = np.asarray([camera], np.float32)
    d = np.asarray(target, np.float32) - o
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    hits = b.scene().cast(o, d)
    assert hits.hit[0]
    assert np.linalg.norm(hits.point[0] - np.asarray(target)) < 1e-3, (
        "the ray must reach the target point"
    )
    return shade(b, hits, o, d, np.random.default_rng(seed))[0]


@pytest.mark.parametrize(
    "name,blocker,camera,target",
    [
        # floor under a table top: the baked floor shadow map
        ("floor", ((1.6, 1.6, 1.0), (2.6, 2.6, 1.05)), (3.2, 3.2, 1.0), (2.1, 2.1, 0.0)),
        # a wall behind a hanging panel: the baked visibility volume along walls
        ("wall", ((2.95, 1.6, 1.4), (3.15, 2.6, 2.4)), (2.0, 3.0, 1.0), (4.1 - T / 2, 2.1, 1.0)),
        # the top of the low box under a plate: a shadow ray
        ("box top", ((1.0, 1.7, 1.3), (1.9, 2.5, 1.35)), (0.6, 2.1, 1.1), (1.2, 2.1, 0.5)),
    ],
)
def test_shadows_darken_an_occluded_point(name, blocker, camera, target):
    lit = _radiance_at(_room(), camera, target)
    dark = _radiance_at(_room([blocker]), camera, target)
    assert lit.mean() > 0.05, name
    assert dark.mean() < 0.5 * lit.mean(), (name, lit, dark)


def test_light_falls_off_with_distance():
    b = _room()
    near = _radiance_at(b, (3.0, 3.0, 1.0), (2.1, 2.1, 0.0))
    far = _radiance_at(b, (3.0, 3.0, 1.0), (3.6, 3.4, 0.0))
    a = albedo(
        b.materials,
        np.zeros(2, np.int64),
        np.array([[2.1, 2.1, 0], [3.6, 3.4, 0]], np.float32),
        np.array([[0, 0, 1], [0, 0, 1]], np.float32),
    )
    assert (near / a[0]).mean() > 1.3 * (far / a[1]).mean()


def test_glossy_floor_reflects_the_light():
    camera = (3.4, 2.1, 1.0)
    mirror = (3.4 - 1.3 * 1.0 / 3.9, 2.1, 0.0)  # where the light's reflection lands
    matte = _radiance_at(_room(floor_gloss=0.0), camera, mirror)
    glossy = _radiance_at(_room(floor_gloss=0.8), camera, mirror)
    assert glossy.mean() > 1.5 * matte.mean()


def test_shade_shape_range_misses_and_determinism():
    b = generate_building(BuildingConfig.tiny(), seed=1, style="lab")
    rng = np.random.default_rng(0)
    n = 4000
    x, y = b.waypoints[0, :2]
    d = rng.normal(size=(n, 3)).astype(np.float32)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    o = np.tile(np.array([x, y, 0.8], np.float32), (n, 1))
    o[:50] = (-5.0, -5.0, 1.0)  # outside, looking away: misses
    d[:50] = (-1.0, 0.0, 0.0)
    hits = b.scene().cast(o, d)
    assert not hits.hit[:50].any() and hits.hit[50:].all()
    a = shade(b, hits, o, d, np.random.default_rng(3))
    assert a.shape == (n, 3) and a.dtype == np.float32
    assert np.isfinite(a).all() and a.min() >= 0.0
    assert np.all(a[:50] == 0.0)
    assert 0.02 < a[50:].mean() < 1.0 and np.percentile(a, 99) < 3.0
    assert np.array_equal(a, shade(b, hits, o, d, np.random.default_rng(3)))
    with pytest.raises(ValueError, match=r"\(4000, 3\)"):
        shade(b, hits, o[:10], d[:10], rng)


def test_lit_panels_emit_and_dim_rooms_are_darker():
    cfg = BuildingConfig.from_dict({"dim_room_prob": 1.0})
    b = generate_building(cfg, seed=3, style="office")
    rooms = [r for r in b.plan.regions if r.kind == PLACE.index("room")]
    corridor = next(r for r in b.plan.regions if r.kind == PLACE.index("corridor"))
    # every room is dark (its panels are off); the corridor's panels are lit
    assert len(b.lights) > 0
    for r in rooms:
        inside = (
            (b.lights[:, 0] > r.x0)
            & (b.lights[:, 0] < r.x1)
            & (b.lights[:, 1] > r.y0)
            & (b.lights[:, 1] < r.y1)
        )
        assert not inside.any()

    def floor_mean(r):
        cx, cy = (r.x0 + r.x1) / 2, (r.y0 + r.y1) / 2
        rng = np.random.default_rng(0)
        t = rng.uniform(-0.3, 0.3, (200, 2))
        o = np.column_stack([cx + t[:, 0], cy + t[:, 1], np.full(200, 1.0)]).astype(np.float32)
        d = np.tile(np.array([0.0, 0.0, -1.0], np.float32), (200, 1))
        hits = b.scene().cast(o, d)
        return shade(b, hits, o, d, rng).mean()

    assert floor_mean(corridor) > 2.0 * np.mean([floor_mean(r) for r in rooms])
    # looking straight up under a lit corridor panel sees it glow
    lx, ly, lz, _ = b.lights[0]
    o = np.array([[lx, ly, 1.0]], np.float32)
    d = np.array([[0.0, 0.0, 1.0]], np.float32)
    assert shade(b, b.scene().cast(o, d), o, d, np.random.default_rng(0)).min() > 1.0


def test_every_train_and_held_out_style_renders():
    for style in itertools.chain(TRAIN_STYLES, HELD_OUT_STYLES):
        b = generate_building(BuildingConfig.tiny(), seed=0, style=style)
        x, y = b.waypoints[0, :2]
        rng = np.random.default_rng(0)
        d = rng.normal(size=(500, 3)).astype(np.float32)
        d /= np.linalg.norm(d, axis=1, keepdims=True)
        o = np.tile(np.array([x, y, 0.8], np.float32), (500, 1))
        rad = shade(b, b.scene().cast(o, d), o, d, rng)
        assert np.isfinite(rad).all() and rad.mean() > 0.01, style


# ---------------------------------------------------------------------------------------
# shared lighting
# ---------------------------------------------------------------------------------------


def test_light_pairs_share_within_two_by_two_squares_on_one_triangle_only():
    # 35 hits: two rows of 8 on triangle 0 one centimetre apart (a full square pattern),
    # two rows of 8 on distinct triangles, and a tail of 3 (never shared)
    m = 35
    col, row = np.arange(m) % 8, (np.arange(m) // 8) % 2
    p = np.stack([col * 0.01, row * 0.01, np.zeros(m)]).astype(np.float32)
    t = np.ones(m, np.float32)
    triangle = np.zeros(m, np.int64)
    triangle[16:] = np.arange(16, m)
    p[:, 3] += 1.0  # hit 3 lies a metre from hit 2: lit by itself
    lead, share = _light_pairs(triangle, p, t)
    np.testing.assert_array_equal(lead, [0, 2, 3, 4, 6, *range(16, m)])
    reads = lead[share]  # the lit hit whose lighting each hit takes
    np.testing.assert_array_equal(reads[:16], [0, 0, 2, 3, 4, 4, 6, 6, 0, 0, 2, 2, 4, 4, 6, 6])
    np.testing.assert_array_equal(reads[16:], np.arange(16, m))
    assert _light_pairs(None, p, t) == (None, None)
    assert _light_pairs(np.arange(m), p, t) == (None, None)  # no two hits share a triangle


def test_shared_lighting_matches_lighting_every_hit():
    b = generate_building(BuildingConfig.tiny(), seed=1, style="lab")
    geometry = omni_geometry(default_omni_camera(), 1.1)
    hits, o, d = cast_omni(b.scene(), np.array([*b.waypoints[0, :2], 0.3]), geometry)
    idx = np.flatnonzero(hits.hit)
    lead, _ = _light_pairs(hits.triangle[idx], np.ascontiguousarray(hits.point[idx].T), hits.t[idx])
    assert len(lead) < 0.5 * len(idx)  # lighting computed for under half of the hits
    shared = shade(b, hits, o, d, np.random.default_rng(0))
    every = shade(b, dataclasses.replace(hits, triangle=None), o, d, np.random.default_rng(0))
    rel = np.abs(shared - every).sum(axis=1) / np.maximum(every.sum(axis=1), 1e-3)
    # one-ray shadow estimates differ where they are drawn per square instead of per hit
    assert np.median(rel) < 0.01 and np.percentile(rel, 90) < 0.03
    assert abs(shared.mean() - every.mean()) < 0.01 * every.mean()
