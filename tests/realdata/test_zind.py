"""ZInD conversion and ``omnideep eval-real zind`` on a tiny fake tour (a square room written in
tmp_path) plus realdata-marked checks on the real sample tour (skipped where it is absent)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from omnideep.classes import IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.cli import main
from omnideep.geometry.frames import annulus_rays
from omnideep.labels.doors import column_azimuths, door_azimuth_targets
from omnideep.realdata.zind import (
    TRIPOD_DEG,
    convert_tour,
    equirect_pixels,
    manhattan_angle,
    read_tour,
    zind_frame,
)
from omnideep.sim.omnicam import default_omni_camera

CAMERA = default_omni_camera(size=64)  # as tests/realdata/conftest.py (the tiny model's camera)

HALF = 1.5  # half side of the fake square room, layout units (= metres: camera height 1 m)
DOOR_HALF = 0.4  # door half width on the wall ahead of the camera, units
PANO_W, PANO_H = 256, 128


def _pano_entry(
    name: str, label: str = "bedroom", offset: tuple[float, float] = (0.0, 0.0)
) -> dict:
    ox, oy = offset  # the camera's offset from the room centre, local units
    square = [
        [-HALF - ox, -HALF - oy],
        [HALF - ox, -HALF - oy],
        [HALF - ox, HALF - oy],
        [-HALF - ox, HALF - oy],
    ]
    # Door on the local wall y = +HALF (robot forward), from floor (z = -1) to 1 unit above the camera.
    door = [[-DOOR_HALF - ox, HALF - oy], [DOOR_HALF - ox, HALF - oy], [-1.0, 1.0]]
    layout = {"vertices": square, "doors": door, "windows": [], "openings": []}
    return {
        "label": label,
        "is_primary": True,
        "is_inside": True,
        "is_ceiling_flat": True,
        "ceiling_height": 2.5,
        "camera_height": 1.0,
        "floor_number": 1,
        "image_path": f"panos/{name}.jpg",
        "checksum": "",
        "floor_plan_transformation": {"translation": [0.0, 0.0], "rotation": 0.0, "scale": 0.5},
        "layout_raw": layout,
        "layout_complete": layout,
        "layout_visible": layout,
    }


def _pano_image() -> np.ndarray:
    """Red encodes the column, green the row (so a sample tells where it came from)."""
    u = np.linspace(0, 255, PANO_W)[None, :].repeat(PANO_H, 0)
    v = np.linspace(0, 255, PANO_H)[:, None].repeat(PANO_W, 1)
    return np.stack([u, v, np.full_like(u, 128)], -1).round().astype(np.uint8)


def write_tour(root: Path, entries: dict[str, dict], images: list[str]) -> Path:
    (root / "panos").mkdir(parents=True)
    merger = {"floor_01": {"complete_room_01": {"partial_room_01": entries}}}
    data = {"scale_meters_per_coordinate": {"floor_01": 2.0}, "merger": merger, "redraw": {}}
    (root / "zind_data.json").write_text(json.dumps(data))
    for name in images:
        assert cv2.imwrite(str(root / "panos" / f"{name}.png"), _pano_image()[..., ::-1])
        (root / "panos" / f"{name}.png").rename(root / "panos" / f"{name}.jpg")  # lossless content
    return root


@pytest.fixture(scope="module")
def tour(tmp_path_factory) -> Path:
    entries = {
        "pano_1": _pano_entry("pano_1"),
        "pano_2": _pano_entry("pano_2", label="hallway"),
        "pano_3": _pano_entry("pano_3", offset=(0.0, HALF - 0.3)),  # 0.3 m from the door
        "pano_4": _pano_entry("pano_4"),  # withheld: no image
    }
    return write_tour(tmp_path_factory.mktemp("zind"), entries, ["pano_1", "pano_2", "pano_3"])


@pytest.fixture(scope="module")
def conversion(tour):
    return convert_tour(tour, CAMERA, supersample=1)


def _frame(conversion, name):
    return conversion.frames[[n.rsplit("/", 1)[1] for n in conversion.names].index(name)]


def test_read_tour_gives_metres_and_boxes(tour):
    panos = read_tour(tour).panos
    assert [p.name.rsplit("/", 1)[1] for p in panos] == ["pano_1", "pano_2", "pano_3", "pano_4"]
    p = panos[0]
    assert p.camera_height == pytest.approx(1.0)  # scale 0.5 * 2.0 m per coordinate
    assert p.doors[0].shape == (1, 2, 2) and p.doors[1].tolist() == [[-1.0, 1.0]]


def test_missing_panorama_is_skipped_with_a_note(conversion):
    assert len(conversion.frames) == 3
    assert conversion.skipped == ["complete_room_01/partial_room_01/pano_4"]
    assert any("pano_4" in w and "absent" in w for w in conversion.warnings)


def test_floor_mask_is_the_square_seen_from_the_camera(conversion):
    f = _frame(conversion, "pano_1")
    rays, _ = annulus_rays(CAMERA)
    valid = f.omni_valid
    d = rays[valid].astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(d[:, 2] < 0, -1.0 / d[:, 2], np.inf)
    reach = np.max(np.abs(d[:, :2] * t[:, None]), axis=1)  # Chebyshev radius of the floor point
    expected_floor = reach < HALF
    clear = np.abs(reach - HALF) > 0.05
    sem = f.omni_semantic[valid]
    assert expected_floor[clear].sum() > 50
    np.testing.assert_array_equal(sem[clear] == SEMANTIC.index("floor"), expected_floor[clear])
    assert np.all(f.omni_layout[valid][sem == SEMANTIC.index("floor")] == LAYOUT.index("plane-z"))


def test_wall_layout_classes_follow_the_wall_facing(conversion):
    f = _frame(conversion, "pano_1")
    rays, _ = annulus_rays(CAMERA)
    valid = f.omni_valid
    d = rays[valid]
    sem, lay = f.omni_semantic[valid], f.omni_layout[valid]
    wall = sem == SEMANTIC.index("vertical")
    off_corner = np.abs(np.abs(d[:, 0]) - np.abs(d[:, 1])) > 0.05 * np.hypot(d[:, 0], d[:, 1])
    sel = wall & off_corner
    assert sel.sum() > 100
    # Walls ahead/behind (|x| dominant) face the robot's x axis: plane-x; the side walls plane-y.
    expected = np.where(
        np.abs(d[:, 0]) > np.abs(d[:, 1]), LAYOUT.index("plane-x"), LAYOUT.index("plane-y")
    )
    np.testing.assert_array_equal(lay[sel], expected[sel])


def test_door_box_pixels_are_unknown_and_door_columns_span_the_door(conversion):
    f = _frame(conversion, "pano_1")
    assert f.doors.shape == (1, 7)
    assert f.doors[0, 1] == pytest.approx(HALF) and f.doors[0, 4] == pytest.approx(2 * DOOR_HALF)
    presence, _ = door_azimuth_targets(f, 64)
    az = column_azimuths(64)
    half = math.atan2(DOOR_HALF, HALF)
    clear = np.abs(np.abs(az) - half) > 2 * math.pi / 64
    np.testing.assert_array_equal(presence[clear] > 0, (np.abs(az) < half)[clear])
    rays, _ = annulus_rays(CAMERA)
    d = rays[f.omni_valid]
    t = HALF / np.maximum(d[:, 0], 1e-9)
    in_door = (
        (d[:, 0] > 0)
        & (np.abs(d[:, 1] * t) < DOOR_HALF - 0.05)
        & (1.0 + d[:, 2] * t > 0.05)
        & (1.0 + d[:, 2] * t < 1.95)
    )
    assert in_door.sum() > 5
    assert np.all(f.omni_semantic[f.omni_valid][in_door] == IGNORE)


def test_place_mapping(conversion):
    assert _frame(conversion, "pano_1").place == PLACE.index("room")
    assert _frame(conversion, "pano_2").place == PLACE.index("corridor")
    assert _frame(conversion, "pano_3").place == PLACE.index("doorway")


def test_image_samples_the_panorama_along_each_ray(conversion):
    f = _frame(conversion, "pano_1")
    rays, valid = annulus_rays(CAMERA)
    uv = equirect_pixels(rays[valid], PANO_W, PANO_H)
    rgb = f.omni_rgb[valid].astype(np.float64)
    interior = (uv[:, 0] > 2) & (uv[:, 0] < PANO_W - 3)  # away from the azimuth seam
    np.testing.assert_allclose(rgb[interior, 0], uv[interior, 0] * 255 / (PANO_W - 1), atol=3)
    np.testing.assert_allclose(rgb[:, 1], uv[:, 1] * 255 / (PANO_H - 1), atol=3)
    # The robot's forward ray (image up) comes from the panorama's centre column.
    assert equirect_pixels(np.array([1.0, 0.0, 0.0]), PANO_W, PANO_H)[0] == pytest.approx(
        (PANO_W - 1) / 2
    )
    # Its left (counter-clockwise) is the left quarter: panorama columns turn clockwise.
    assert equirect_pixels(np.array([0.0, 1.0, 0.0]), PANO_W, PANO_H)[0] == pytest.approx(
        (PANO_W - 1) / 4
    )


def test_tripod_at_the_nadir_is_masked(tour):
    wide = default_omni_camera(size=64, theta_min_deg=5.0)
    pano = read_tour(tour).panos[0]
    f = zind_frame(pano, _pano_image(), wide, supersample=1, tripod_margin_deg=5.0)
    rays, valid = annulus_rays(wide)
    nadir = np.degrees(np.arccos(np.clip(-rays[..., 2], -1, 1)))
    assert np.any(valid & (nadir < TRIPOD_DEG))
    assert not np.any(f.omni_valid & (nadir <= TRIPOD_DEG + 5.0))
    assert np.all(f.omni_valid == (valid & (nadir > TRIPOD_DEG + 5.0)))


def test_manhattan_angle_of_a_rotated_square():
    a = math.radians(20.0)
    r = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    square = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float) @ r.T
    assert manhattan_angle(square) == pytest.approx(a)


def test_eval_real_absent_folder_exits_non_zero(tmp_path, capsys):
    code = main(
        ["eval-real", "zind", "--data", str(tmp_path / "nope"), "--json", str(tmp_path / "o.json")]
    )
    assert code != 0
    assert "no such ZInD tour folder" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


def test_eval_real_scores_a_model_with_the_eval_keys(tour, tiny_model, tmp_path):
    cam = tmp_path / "camera.json"
    cam.write_text(json.dumps(CAMERA.to_dict()))
    out = tmp_path / "zind.json"
    code = main(
        [
            "eval-real",
            "zind",
            "--data",
            str(tour),
            "--json",
            str(out),
            "--model",
            str(tiny_model),
            "--camera",
            str(cam),
            "--supersample",
            "1",
        ]
    )
    assert code == 0
    result = json.loads(out.read_text())
    assert result["data"]["frames"] == 3 and len(result["data"]["skipped"]) == 1
    r = result["models"]["m"]
    for key in (
        "freespace",
        "semantic",
        "layout",
        "place",
        "door",
        "rejection",
        "latency_ms",
        "model",
    ):
        assert key in r
    assert r["frames"] == 3
    assert r["place"]["confusion"] and sum(map(sum, r["place"]["confusion"])) == 3
    assert r["door"]["door_columns"] > 0 and r["door"]["state_accuracy"] is None
    assert 0.0 <= r["freespace"]["tpr"] <= 1.0


def test_eval_real_refuses_a_model_for_another_camera(tour, tiny_model, tmp_path):
    out = tmp_path / "zind.json"
    code = main(
        [
            "eval-real",
            "zind",
            "--data",
            str(tour),
            "--json",
            str(out),
            "--model",
            str(tiny_model),
            "--supersample",
            "1",
            "--max-panos",
            "1",
        ]
    )  # default camera is 256 px, the model 64
    assert code == 1
    assert "another camera" in json.loads(out.read_text())["models"]["m"]["error"]


# --- the real sample tour (skips where absent) -------------------------------------------------


@pytest.fixture(scope="module")
def zind_root(request) -> Path:
    root = request.getfixturevalue("realdata") / "zind-sample-tour"
    if not (root / "zind_data.json").is_file():
        pytest.skip(f"{root} is absent")
    return root


@pytest.mark.realdata
def test_real_tour_reads_every_panorama_and_finds_the_withheld_ones(zind_root):
    panos = read_tour(zind_root).panos
    assert len(panos) == 32
    missing = [p for p in panos if not p.image.is_file()]
    assert 0 < len(missing) < 32
    heights = [p.camera_height for p in panos]
    assert 1.2 < min(heights) and max(heights) < 1.7  # ~1.4 m tripod


@pytest.mark.realdata
def test_real_panorama_converts_with_floor_walls_and_doors(zind_root):
    from omnideep.sim.simulator import RigConfig

    camera = RigConfig().camera
    pano = next(
        p for p in read_tour(zind_root).panos if p.name.endswith("/pano_19")
    )  # a bedroom, inside
    image = cv2.imread(str(pano.image))[..., ::-1].copy()
    f = zind_frame(pano, image, camera, supersample=1)
    sem = f.omni_semantic[f.omni_valid]
    assert (sem == SEMANTIC.index("floor")).mean() > 0.03
    assert (sem == SEMANTIC.index("vertical")).mean() > 0.3
    assert len(f.doors) >= 1
    # The labels land on image structure: the floor region's colour differs from the walls'.
    rgb = f.omni_rgb[f.omni_valid].astype(float)
    floor = rgb[sem == SEMANTIC.index("floor")].mean(0)
    wall = rgb[sem == SEMANTIC.index("vertical")].mean(0)
    assert np.abs(floor - wall).max() > 10


def test_eval_real_scores_a_baseline_with_the_baseline_eval_keys(
    tour, tiny_labelled_dataset, tmp_path
):
    from omnideep.commands.baseline import fit_baseline

    model = tmp_path / "majority.skops"
    fit_baseline("place", "majority", tiny_labelled_dataset, "groundtruth", None, {}, model)
    out = tmp_path / "zind.json"
    code = main(
        [
            "eval-real",
            "zind",
            "--data",
            str(tour),
            "--json",
            str(out),
            "--baseline",
            str(model),
            "--supersample",
            "1",
            "--max-panos",
            "2",
        ]
    )
    assert code == 0
    r = json.loads(out.read_text())["baselines"]["majority"]
    assert r["task"] == "place" and r["method"] == "majority" and r["frames"] == 2
    assert sum(map(sum, r["place"]["confusion"])) == 2 and r["ms_per_frame"] is not None
