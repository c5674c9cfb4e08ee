"""Procedural buildings: places, corridors, halls, doors, maps, waypoints, determinism."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
from scipy import ndimage

from omnideep.classes import DOOR_STATE, PLACE, SEMANTIC
from omnideep.sim.building import DOORWAY_RADIUS, Building, BuildingConfig, generate_building
from omnideep.sim.floorplan import CORRIDOR, OPEN_SPACE, ROOM

ROOM_ID, CORRIDOR_ID, DOORWAY_ID, OPEN_ID = (
    PLACE.index(n) for n in ("room", "corridor", "doorway", "open_space")
)


@pytest.fixture(scope="module")
def default_buildings() -> list[Building]:
    return [
        generate_building(BuildingConfig(), seed=s, style=st)
        for s, st in ((0, "office"), (1, "hospital"))
    ]


@pytest.fixture(scope="module")
def tiny() -> Building:
    return generate_building(BuildingConfig.tiny(), seed=3, style="lab")


def test_tiny_building_is_quick_and_small():
    t0 = time.process_time()
    b = generate_building(BuildingConfig.tiny(), seed=11, style="school")
    cpu = time.process_time() - t0
    assert cpu < 1.0, f"tiny building took {cpu:.2f} s of CPU"
    assert sum(len(p.triangles) for p in b.parts) < 5000


def test_default_building_has_modest_triangle_count(default_buildings):
    for b in default_buildings:
        n = sum(len(p.triangles) for p in b.parts)
        assert 1000 < n < 30000, n


def test_default_buildings_have_all_place_categories(default_buildings):
    for b in default_buildings:
        assert set(np.unique(b.place_map)) == {ROOM_ID, CORRIDOR_ID, DOORWAY_ID, OPEN_ID, 255}
        assert {ROOM_ID, CORRIDOR_ID, DOORWAY_ID, OPEN_ID} <= set(b.waypoints[:, 2].astype(int))
        kinds = [r.kind for r in b.plan.regions]
        assert kinds.count(CORRIDOR) >= 2, "main corridor plus a branch at a junction"
        assert OPEN_SPACE in kinds


def test_tiny_building_has_room_corridor_doorway(tiny):
    places = set(np.unique(tiny.place_map))
    assert {ROOM_ID, CORRIDOR_ID, DOORWAY_ID} <= places
    assert {ROOM_ID, CORRIDOR_ID, DOORWAY_ID} <= set(tiny.waypoints[:, 2].astype(int))


def _cast_one(b: Building, origin, direction) -> float:
    o = np.asarray([origin], np.float32)
    d = np.asarray([direction], np.float32)
    return float(b.scene().cast(o, d / np.linalg.norm(d)).t[0])


def test_corridor_clear_width_in_range_measured_by_rays(default_buildings, tiny):
    for b, cfg in ((default_buildings[0], BuildingConfig()), (tiny, BuildingConfig.tiny())):
        lo, hi = cfg.corridor_width
        for r in b.plan.regions:
            if r.kind != CORRIDOR:
                continue
            long_x = r.width >= r.height
            # several stations along the corridor, at 2.3 m (above furniture and door leaves,
            # below the lintels), measuring wall to wall across it
            for q in (0.2, 0.5, 0.8):
                x = r.x0 + q * r.width if long_x else (r.x0 + r.x1) / 2
                y = (r.y0 + r.y1) / 2 if long_x else r.y0 + q * r.height
                across = (0.0, 1.0, 0.0) if long_x else (1.0, 0.0, 0.0)
                neg = tuple(-a for a in across)
                width = _cast_one(b, (x, y, 2.3), across) + _cast_one(b, (x, y, 2.3), neg)
                if width > hi + 0.5:  # this station looks into a junction or the hall
                    continue
                assert lo - 0.02 <= width <= hi + 0.02, (width, r)


def test_halls_are_larger_than_six_by_six(default_buildings):
    for b in default_buildings:
        t = b.plan.wall_thickness
        halls = [r for r in b.plan.regions if r.kind == OPEN_SPACE]
        assert halls
        for r in halls:
            assert r.width - t >= 6.0 and r.height - t >= 6.0
        # and the open-space label covers such an area on the map
        cells = (b.place_map == OPEN_ID).sum() * b.map_resolution**2
        assert cells >= 36.0


def test_waypoints_are_free_and_connected(default_buildings, tiny):
    for b in (*default_buildings, tiny):
        assert b.waypoints.dtype == np.float32 and b.waypoints.shape[1] == 3
        assert b.is_free(b.waypoints[:, :2], 0.26).all()
        labels, _ = ndimage.label(b.free_map)  # 4-connected BFS components
        j = (b.waypoints[:, 1] / b.map_resolution).astype(int)
        i = (b.waypoints[:, 0] / b.map_resolution).astype(int)
        comps = set(labels[j, i].tolist())
        assert len(comps) == 1 and 0 not in comps
        # and every waypoint's place id is the label of the map there
        assert np.array_equal(b.place_at(b.waypoints[:, :2]), b.waypoints[:, 2].astype(np.uint8))


def test_every_room_is_reachable(default_buildings):
    for b in default_buildings:
        rooms = [k for k, r in enumerate(b.plan.regions) if r.kind == ROOM]
        j = (b.waypoints[:, 1] / b.map_resolution).astype(int)
        i = (b.waypoints[:, 0] / b.map_resolution).astype(int)
        have = set(b.region_map[j, i].tolist())
        assert set(rooms) <= have


def test_doors_sit_in_wall_openings_with_lintels(default_buildings):
    b = default_buildings[0]
    h = b.ceiling_height
    for door_id, x, y, yaw, width, opening, state in b.doors:
        along = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        normal = np.array([math.cos(yaw), math.sin(yaw), 0.0])
        # the opening: jambs at half the width on each side of the centre, at 1 m height
        for sgn in (1, -1):
            t = _cast_one(b, (x, y, 1.0), sgn * along)
            assert abs(t - width / 2) < 0.03, (door_id, t, width)
        # the lintel closes the wall above the door
        above = _cast_one(b, (x - 0.8 * normal[0], y - 0.8 * normal[1], h - 0.15), normal)
        assert above < 0.8, (door_id, above)
        # a closed door's leaf fills the opening: a ray along the normal hits that leaf
        if int(state) == DOOR_STATE.index("closed"):
            o = np.asarray([[x - 0.8 * normal[0], y - 0.8 * normal[1], 1.0]], np.float32)
            hit = b.scene().cast(o, normal[None].astype(np.float32))
            assert hit.object_id[0] == int(door_id)
        if int(state) == DOOR_STATE.index("open"):
            assert opening > math.radians(80)
            assert b.is_free(np.array([[x, y]]), 0.26)[0]


def test_door_rows_match_leaves_and_states():
    cfg = BuildingConfig.from_dict({"extra_door_prob": 1.0, "door_state_probs": [1.0, 0.0, 0.0]})
    b = generate_building(cfg, seed=5, style="office")
    leaf_ids = {
        p.object_id for p in b.parts if p.object_id in set(b.doors[:, 0].astype(int).tolist())
    }
    assert leaf_ids == set(b.doors[:, 0].astype(int).tolist())
    for p in b.parts:
        if p.object_id in leaf_ids:
            assert p.semantic == SEMANTIC.index("vertical")
    main = [d.main for d in b.plan.doors]
    states = b.doors[:, 6].astype(int)
    assert all(s == DOOR_STATE.index("open") for s, m in zip(states, main, strict=True) if m)
    assert all(s == DOOR_STATE.index("closed") for s, m in zip(states, main, strict=True) if not m)
    assert (~np.asarray(main)).sum() > 0
    assert np.all(b.doors[~np.asarray(main), 5] == 0.0)


def test_doorway_label_is_within_reach_of_a_door(default_buildings):
    b = default_buildings[0]
    res = b.map_resolution
    jj, ii = np.nonzero(b.place_map == DOORWAY_ID)
    xy = np.stack([(ii + 0.5) * res, (jj + 0.5) * res], 1)
    d = np.hypot(xy[:, None, 0] - b.doors[None, :, 1], xy[:, None, 1] - b.doors[None, :, 2])
    reach = DOORWAY_RADIUS + b.doors[:, 4] / 2 + res
    assert (d <= reach[None, :]).any(axis=1).all()
    assert (b.place_at(b.doors[:, 1:3]) == DOORWAY_ID).all()
    # and a point 1 m beyond the doorway radius, straight out of a door, is not a doorway
    far = b.doors[:, 1:3] + (DOORWAY_RADIUS + 0.4) * np.stack(
        [np.cos(b.doors[:, 3]), np.sin(b.doors[:, 3])], 1
    )
    assert (b.place_at(far) != DOORWAY_ID).mean() > 0.8


def test_free_map_excludes_walls_and_furniture(default_buildings):
    b = default_buildings[0]
    clutter = [p for p in b.parts if p.semantic == SEMANTIC.index("clutter")]
    assert len({p.object_id for p in clutter}) >= 10
    centres = np.array([p.vertices[:, :2].mean(0) for p in clutter])
    assert (~b.is_free(centres, 0.0)).mean() > 0.9
    # the middle of every wall between two regions is not free
    assert not b.free_map[b.region_map < 0].any()


def test_semantics_and_object_ids(default_buildings):
    b = default_buildings[0]
    sems = {p.semantic for p in b.parts}
    assert {SEMANTIC.index(n) for n in ("floor", "vertical", "clutter", "ceiling")} <= sems
    for p in b.parts:
        if p.object_id == 0:
            assert p.semantic != SEMANTIC.index("clutter"), "clutter always has its own object id"
        assert 0 <= p.material < len(b.materials)


def test_same_seed_same_building_and_different_seed_differs():
    cfg = BuildingConfig.tiny()
    a = generate_building(cfg, seed=7, style="office")
    b = generate_building(cfg, seed=7, style="office")
    c = generate_building(cfg, seed=8, style="office")
    assert len(a.parts) == len(b.parts)
    for p, q in zip(a.parts, b.parts, strict=True):
        assert np.array_equal(p.vertices, q.vertices) and np.array_equal(p.triangles, q.triangles)
        assert (p.semantic, p.object_id, p.material) == (q.semantic, q.object_id, q.material)
    for name in ("doors", "place_map", "free_map", "lights", "waypoints", "region_map"):
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.materials == b.materials
    assert not np.array_equal(a.place_map.shape, c.place_map.shape) or not np.array_equal(
        a.free_map, c.free_map
    )


def test_place_at_and_is_free_outside_and_bad_shapes(tiny):
    assert tiny.place_at(np.array([[-1.0, -1.0], [1e3, 1e3]])).tolist() == [255, 255]
    assert not tiny.is_free(np.array([[-1.0, -1.0]]), 0.1).any()
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        tiny.place_at(np.zeros((3, 3)))
    with pytest.raises(ValueError, match=r"\(N, 2\)"):
        tiny.is_free(np.zeros(4), 0.2)


def test_is_free_respects_radius(tiny):
    wp = tiny.waypoints[:, :2]
    clearance = tiny.clearance[
        (wp[:, 1] / tiny.map_resolution).astype(int), (wp[:, 0] / tiny.map_resolution).astype(int)
    ]
    assert np.array_equal(tiny.is_free(wp, 0.0), np.ones(len(wp), bool))
    big = float(clearance.max()) + 0.1
    assert not tiny.is_free(wp, big).any()


def test_config_from_dict_rejects_unknown_and_round_trips():
    with pytest.raises(ValueError, match="corridor_widht"):
        BuildingConfig.from_dict({"corridor_widht": [1.5, 2.0]})
    cfg = BuildingConfig.from_dict({"corridor_width": [1.5, 2.0], "hall_prob": 0})
    assert cfg.corridor_width == (1.5, 2.0) and cfg.hall_prob == 0.0
    assert BuildingConfig.from_dict(cfg.to_dict()) == cfg


@pytest.mark.parametrize(
    "bad",
    [
        {"corridor_width": [3.0, 2.0]},
        {"hall_prob": 1.5},
        {"door_state_probs": [0.0, 0.0, 0.0]},
        {"room_width": [1.0, 2.0]},
        {"map_resolution": 0.0},
    ],
)
def test_config_rejects_bad_values(bad):
    with pytest.raises(ValueError, match=next(iter(bad))):
        BuildingConfig.from_dict(bad)


def test_unknown_style_is_rejected():
    with pytest.raises(ValueError, match="unknown appearance style"):
        generate_building(BuildingConfig.tiny(), seed=0, style="castle")
