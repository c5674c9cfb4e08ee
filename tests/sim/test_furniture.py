"""Clutter builders: meshes, semantics, footprints, orientation."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from omnideep.classes import SEMANTIC
from omnideep.sim import furniture as fu
from omnideep.sim.appearance import Surface

MATS = {s: int(s) for s in Surface}
CLUTTER, VERTICAL = SEMANTIC.index("clutter"), SEMANTIC.index("vertical")


def _closed_and_outward(part) -> tuple[bool, float]:
    """Whether every edge is shared by exactly two triangles, and the signed volume."""
    edges = Counter()
    for a, b, c in part.triangles:
        for e in ((a, b), (b, c), (c, a)):
            edges[tuple(sorted(e))] += 1
    v = part.vertices.astype(np.float64)
    t = part.triangles
    vol = np.einsum("ij,ij->i", v[t[:, 0]], np.cross(v[t[:, 1]], v[t[:, 2]])).sum() / 6
    return all(n == 2 for n in edges.values()), vol


@pytest.mark.parametrize("sides", [3, 8, 12])
def test_prism_is_closed_with_outward_faces(sides):
    part = fu.prism_part(
        0.3, 0.2, 0.1, 0.9, sides=sides, semantic=CLUTTER, object_id=1, material=0, top_scale=1.2
    )
    closed, vol = _closed_and_outward(part)
    assert closed and vol > 0
    assert part.vertices[:, 2].min() == pytest.approx(0.1) and part.vertices[
        :, 2
    ].max() == pytest.approx(0.9)


def test_prism_rejects_bad_arguments():
    with pytest.raises(ValueError, match="sides"):
        fu.prism_part(0.3, 0.3, 0.0, 1.0, sides=2, semantic=CLUTTER, object_id=1, material=0)


def test_blob_is_closed_with_outward_faces_and_radii():
    part = fu.blob_part((1.0, 2.0, 1.0), (0.3, 0.2, 0.5), semantic=CLUTTER, object_id=1, material=0)
    closed, vol = _closed_and_outward(part)
    assert closed and vol > 0
    # every vertex lies on the ellipsoid with those radii
    q = (part.vertices - np.array([1.0, 2.0, 1.0])) / np.array([0.3, 0.2, 0.5])
    assert np.allclose((q**2).sum(1), 1.0, atol=1e-5)


FLOOR_BUILDERS = [
    (fu.table, (1.4, 0.8, 0.75)),
    (fu.chair, (0.45, 0.45, 0.9)),
    (fu.cabinet, (1.0, 0.5, 1.8)),
    (fu.shelf, (1.2, 0.4, 2.0)),
    (fu.plant, (0.4, 0.4, 1.4)),
    (fu.person, (0.46, 0.28, 1.75)),
    (fu.cardboard_boxes, (0.5, 0.4, 0.4)),
    (fu.bin_, (0.35, 0.35, 0.5)),
]


@pytest.mark.parametrize("builder,size", FLOOR_BUILDERS)
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.0])
def test_floor_objects_are_clutter_within_their_footprint(builder, size, yaw):
    piece = builder(3.0, 4.0, yaw, size, object_id=9, mats=MATS)
    assert piece.parts and piece.footprint is not None
    assert all(p.semantic == CLUTTER and p.object_id == 9 for p in piece.parts)
    v = np.concatenate([p.vertices for p in piece.parts]).astype(np.float64)
    assert v[:, 2].min() >= -1e-6 and v[:, 2].max() <= size[2] * 1.35 + 1e-6
    fp = piece.footprint
    c, s = math.cos(fp.yaw), math.sin(fp.yaw)
    lx = c * (v[:, 0] - fp.x) + s * (v[:, 1] - fp.y)
    ly = -s * (v[:, 0] - fp.x) + c * (v[:, 1] - fp.y)
    assert np.all(np.abs(lx) <= fp.half_w + 0.03) and np.all(np.abs(ly) <= fp.half_d + 0.03)


def test_heights_match_the_size():
    person = fu.person(0.0, 0.0, 0.0, (0.46, 0.28, 1.8), object_id=1, mats=MATS)
    top = max(p.vertices[:, 2].max() for p in person.parts)
    assert top == pytest.approx(1.8, abs=0.02)
    table = fu.table(0.0, 0.0, 0.0, (1.2, 0.7, 0.74), object_id=1, mats=MATS)
    assert max(p.vertices[:, 2].max() for p in table.parts) == pytest.approx(0.74)


def test_chair_back_is_at_local_plus_y():
    for yaw in (0.0, math.pi / 2, 2.5):
        chair = fu.chair(1.0, 1.0, yaw, (0.45, 0.45, 0.9), object_id=1, mats=MATS)
        back = chair.parts[-1].vertices.astype(np.float64)  # the backrest
        dirn = np.array([-math.sin(yaw), math.cos(yaw)])  # local +y in the world
        assert ((back[:, :2] - 1.0) @ dirn).mean() > 0.15


def test_pillar_and_wall_panel_are_vertical():
    pillar = fu.pillar(2.0, 2.0, 0.0, (0.35, 0.35, 3.0), object_id=0, mats=MATS)
    assert all(p.semantic == VERTICAL for p in pillar.parts)
    assert max(p.vertices[:, 2].max() for p in pillar.parts) == pytest.approx(3.0)
    panel = fu.wall_panel(
        5.0, 2.0, math.pi / 2, 1.5, 1.0, 0.9, object_id=4, material=1, frame_material=2
    )
    assert panel.footprint is None
    assert all(p.semantic == VERTICAL and p.object_id == 4 for p in panel.parts)
    v = np.concatenate([p.vertices for p in panel.parts]).astype(np.float64)
    # it hangs in front of the wall point (5, 2) along its facing direction +y, thinly
    assert v[:, 1].min() >= 2.0 - 1e-5 and v[:, 1].max() <= 2.0 + 0.03
    assert v[:, 0].min() == pytest.approx(5.0 - 0.75 - 0.025, abs=1e-4)
    assert v[:, 2].min() == pytest.approx(0.9 - 0.025, abs=1e-4)


def test_catalogue_sizes_are_ranges_and_draws_fall_in_them():
    rng = np.random.default_rng(0)
    for spec in fu.CATALOGUE:
        for lo, hi in (spec.width, spec.depth, spec.height):
            assert 0 < lo <= hi
        w, d, h = spec.draw_size(rng)
        assert spec.width[0] <= w <= spec.width[1] and spec.height[0] <= h <= spec.height[1]
