"""Calibration from checkerboard corners: synthetic recovery, noise, bad input, real VMR / Mei sets."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.spatial.transform import Rotation

from omnideep.commands import calibrate as calibrate_cmd
from omnideep.geometry.calibration import (
    CornerView,
    calibrate,
    calibrate_scaramuzza,
    calibrate_unified,
    find_image_size,
    gamma_from_lines,
    pose_from_rays,
    read_corners,
    reproject,
    rotation_matrix,
)
from omnideep.geometry.camera import load_camera
from omnideep.geometry.catadioptric import UnifiedCamera, unified_project
from omnideep.geometry.scaramuzza import ScaramuzzaCamera

SIZE = (1024, 768)
TRUE_UNIFIED = UnifiedCamera(
    xi=0.85,
    fx=281.0,
    fy=279.0,
    cx=515.3,
    cy=380.6,
    width=SIZE[0],
    height=SIZE[1],
    k1=-0.04,
    k2=0.01,
)
# OCamCalib-style polynomial (a1 = 0), small symmetric affine part (the fit's gauge: e = d).
TRUE_SCARAMUZZA = ScaramuzzaCamera(
    ss=(-140.0, 0.0, 1.6e-3, -2.0e-7, -1.0e-10),
    invpol=(),
    cx=509.7,
    cy=386.2,
    width=SIZE[0],
    height=SIZE[1],
    c=1.002,
    d=0.004,
    e=0.004,
)
MEI_BAD = {"imgMei_004.jpg", "imgMei_008.jpg"}
CORNERS = Path("ocamcalib-omni") / "corners" / "json"


# --------------------------------------------------------------------------- synthetic views


def board(nx: int = 7, ny: int = 6, square_m: float = 0.03) -> np.ndarray:
    """Corner grid ``(nx * ny, 3)`` in metres, z = 0, ordered column-major like the Mei toolbox."""
    x, y = np.meshgrid(np.arange(nx) * square_m, np.arange(ny) * square_m, indexing="ij")
    return np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)


def poses(n_views: int = 8, seed: int = 0) -> list[np.ndarray]:
    """Board poses around the mirror: directions 40-85 deg from the axis, 0.35-0.6 m away."""
    rng = np.random.default_rng(seed)
    centre = board().mean(0)
    out = []
    for i in range(n_views):
        theta = math.radians(43 + 39 * (i % 4) / 3 + rng.uniform(-3, 3))
        phi = 2 * math.pi * i / n_views + rng.uniform(-0.2, 0.2)
        d = np.array(
            [math.sin(theta) * math.cos(phi), math.sin(theta) * math.sin(phi), math.cos(theta)]
        )
        dist = rng.uniform(0.35, 0.6)
        # Board normal towards the camera, random roll, then a tilt of up to 25 degrees.
        z = d
        a = np.cross(z, [0.0, 0.0, 1.0] if abs(d[2]) < 0.9 else [1.0, 0.0, 0.0])
        x = a / np.linalg.norm(a)
        rot = np.stack([x, np.cross(z, x), z], 1)
        rot = rot @ Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)]).as_matrix()
        rot = Rotation.from_rotvec(rng.normal(size=3) * 0.25).as_matrix() @ rot
        t = dist * d - rot @ centre
        out.append(np.concatenate([Rotation.from_matrix(rot).as_rotvec(), t]))
    return out


def to_camera(pose: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ Rotation.from_rotvec(pose[:3]).as_matrix().T + pose[3:]


def scaramuzza_pixels(cam: ScaramuzzaCamera, pts: np.ndarray) -> np.ndarray:
    """Exact projection by polynomial roots (independent of the calibration code's solver)."""
    out = []
    for x, y, z in pts:
        r = math.hypot(x, y)
        coeffs = np.array(cam.ss, dtype=np.float64)
        coeffs[1] -= -z / r  # f(rho) = m rho with m = z_ocam / r = -z / r
        roots = np.polynomial.polynomial.polyroots(coeffs)
        rho = min(float(q.real) for q in roots if abs(q.imag) < 1e-9 and q.real > 0)
        xp, yp = y / r * rho, x / r * rho  # OCamCalib axes: x along rows, y along columns
        out.append([cam.e * xp + yp + cam.cx, cam.c * xp + cam.d * yp + cam.cy])
    return np.array(out)


def synthetic_views(
    project, n_views: int = 8, noise_px: float = 0.0, seed: int = 0
) -> list[CornerView]:
    """Views of the board through ``project(points (N, 3)) -> pixels (N, 2)``, with isotropic
    Gaussian noise of RMS length ``noise_px`` (``noise_px / sqrt(2)`` per coordinate)."""
    rng = np.random.default_rng(seed + 1)
    views = []
    for i, pose in enumerate(poses(n_views, seed)):
        pix = project(to_camera(pose, board()))
        assert np.all((pix > 0) & (pix < np.array(SIZE) - 1)), "synthetic board leaves the image"
        pix = pix + rng.normal(size=pix.shape) * noise_px / math.sqrt(2)
        views.append(CornerView(f"view{i}.png", pix, board()))
    return views


def unified_pixels(pts: np.ndarray, cam: UnifiedCamera = TRUE_UNIFIED) -> np.ndarray:
    pix, valid = unified_project(
        torch.from_numpy(pts), cam.xi, cam.fx, cam.fy, cam.cx, cam.cy, cam.k1, cam.k2
    )
    assert bool(valid.all())
    return pix.numpy()


@pytest.fixture(scope="module")
def unified_exact():
    return calibrate_unified(synthetic_views(unified_pixels), SIZE)


@pytest.fixture(scope="module")
def scaramuzza_exact():
    views = synthetic_views(lambda p: scaramuzza_pixels(TRUE_SCARAMUZZA, p))
    return calibrate_scaramuzza(views, SIZE)


def write_corner_file(path: Path, views: list[CornerView], unit_m: float = 1e-3) -> Path:
    sets = [
        {
            "image": v.image,
            "image_points_uv_1based": (v.image_points + 1.0).tolist(),
            "board_points_xyz": (v.board_points_m / unit_m).tolist(),
        }
        for v in views
    ]
    path.write_text(json.dumps({"sets": sets}))
    return path


# --------------------------------------------------------------------------- building blocks


@pytest.mark.filterwarnings("ignore:.*torch.jit.script.*:FutureWarning")
def test_rotation_matrix_matches_scipy_and_is_smooth_at_zero():
    rv = torch.tensor([[0.3, -1.2, 2.0], [1e-6, 0.0, -2e-6], [0.0, 0.0, 0.0]], dtype=torch.float64)
    expected = Rotation.from_rotvec(rv.numpy()).as_matrix()
    assert np.allclose(rotation_matrix(rv).numpy(), expected, atol=1e-12)
    jac = torch.func.jacfwd(rotation_matrix)(torch.zeros(3, dtype=torch.float64))
    assert torch.isfinite(jac).all()
    # d R / d r_z at zero is the generator [[0, -1, 0], [1, 0, 0], [0, 0, 0]].
    assert torch.allclose(
        jac[..., 2], torch.tensor([[0.0, -1, 0], [1, 0, 0], [0, 0, 0]], dtype=torch.float64)
    )


def test_pose_from_rays_is_exact_on_noise_free_rays():
    pose = poses(1, seed=3)[0]
    rays = to_camera(pose, board())
    est = pose_from_rays(rays * np.random.default_rng(0).uniform(0.5, 2.0, (len(rays), 1)), board())
    assert np.allclose(
        Rotation.from_rotvec(est[:3]).as_matrix(),
        Rotation.from_rotvec(pose[:3]).as_matrix(),
        atol=1e-9,
    )
    assert np.allclose(est[3:], pose[3:], atol=1e-9)


def test_gamma_from_lines_is_exact_for_a_paraboloid():
    para = UnifiedCamera(
        xi=1.0, fx=270.0, fy=270.0, cx=511.5, cy=383.5, width=SIZE[0], height=SIZE[1]
    )
    views = synthetic_views(lambda p: unified_pixels(p, para), n_views=4)
    assert gamma_from_lines(views, para.cx, para.cy) == pytest.approx(270.0, rel=1e-8)


# --------------------------------------------------------------------------- unified model


def test_unified_recovers_exact_parameters(unified_exact):
    cam = unified_exact.camera
    for name in ("xi", "fx", "fy", "cx", "cy"):
        assert getattr(cam, name) == pytest.approx(getattr(TRUE_UNIFIED, name), rel=1e-7), name
    assert cam.k1 == pytest.approx(TRUE_UNIFIED.k1, abs=1e-7)
    assert cam.k2 == pytest.approx(TRUE_UNIFIED.k2, abs=1e-7)
    assert unified_exact.rms_px < 1e-6
    assert (cam.width, cam.height) == SIZE


def test_unified_recovers_the_poses(unified_exact):
    for v, pose in zip(unified_exact.per_image, poses(8), strict=True):
        assert np.allclose(v.translation_m, pose[3:], atol=1e-8)
        assert np.allclose(v.rotation_vector, pose[:3], atol=1e-8)


def test_unified_with_noise_reports_the_noise_level():
    noise = 0.3
    res = calibrate_unified(synthetic_views(unified_pixels, noise_px=noise, seed=5), SIZE)
    n_points, n_params = 8 * 42, 7 + 6 * 8
    expected = noise * math.sqrt(1 - n_params / (2 * n_points))  # residual dof
    assert res.rms_px == pytest.approx(expected, rel=0.12)
    assert res.camera.fx == pytest.approx(TRUE_UNIFIED.fx, rel=0.03)
    assert res.camera.cx == pytest.approx(TRUE_UNIFIED.cx, abs=2.0)
    assert not res.outliers and not res.excluded


def test_unified_fixed_xi_without_distortion_fits_a_paraboloid():
    para = UnifiedCamera(
        xi=1.0, fx=262.0, fy=263.5, cx=509.0, cy=386.0, width=SIZE[0], height=SIZE[1]
    )
    views = synthetic_views(lambda p: unified_pixels(p, para), n_views=6)
    res = calibrate_unified(views, SIZE, fixed_xi=1.0, distortion=False)
    cam = res.camera
    assert (cam.xi, cam.k1, cam.k2) == (1.0, 0.0, 0.0)
    assert cam.fx == pytest.approx(262.0, rel=1e-8) and cam.fy == pytest.approx(263.5, rel=1e-8)
    assert res.extra["fixed"] == ["xi", "k1", "k2"]
    with pytest.raises(ValueError, match="unified model only"):
        calibrate(views, "scaramuzza", SIZE, fixed_xi=1.0)


# --------------------------------------------------------------------------- Scaramuzza model


def test_scaramuzza_recovers_exact_parameters(scaramuzza_exact):
    cam = scaramuzza_exact.camera
    assert isinstance(cam, ScaramuzzaCamera)
    assert cam.cx == pytest.approx(TRUE_SCARAMUZZA.cx, abs=1e-5)
    assert cam.cy == pytest.approx(TRUE_SCARAMUZZA.cy, abs=1e-5)
    for name in ("c", "d", "e"):
        assert getattr(cam, name) == pytest.approx(getattr(TRUE_SCARAMUZZA, name), abs=1e-7), name
    assert cam.ss[1] == 0.0
    # f(rho) over the corners' radii agrees to 1e-5 px.
    rho = np.linspace(0, 400, 50)
    f_true = np.polynomial.polynomial.polyval(rho, TRUE_SCARAMUZZA.ss)
    assert np.abs(np.polynomial.polynomial.polyval(rho, cam.ss) - f_true).max() < 1e-5
    # rms_px is measured through camera.project (the fitted invpol): within its 0.01 px bound.
    assert scaramuzza_exact.rms_px < 0.01
    assert scaramuzza_exact.extra["invpol_max_error_px"] < 0.01


def test_scaramuzza_fits_a_non_symmetric_affine_exactly_in_the_symmetric_gauge():
    # A = [[c, d], [e, 1]] with d != e: the same cameras as a symmetric A' with A' A'^T ~ A A^T.
    true = ScaramuzzaCamera(**{**TRUE_SCARAMUZZA.__dict__, "d": 0.006, "e": -0.004})
    res = calibrate_scaramuzza(
        synthetic_views(lambda p: scaramuzza_pixels(true, p), n_views=6), SIZE
    )
    cam = res.camera
    assert cam.d == cam.e
    assert res.rms_px < 0.01
    a_true = np.array([[true.c, true.d], [true.e, 1.0]])
    a_fit = np.array([[cam.c, cam.d], [cam.e, 1.0]])
    m_true, m_fit = a_true @ a_true.T, a_fit @ a_fit.T
    assert np.allclose(m_fit / m_fit[1, 1], m_true / m_true[1, 1], atol=1e-7)


def test_scaramuzza_with_noise_reports_the_noise_level():
    noise = 0.3
    views = synthetic_views(lambda p: scaramuzza_pixels(TRUE_SCARAMUZZA, p), noise_px=noise, seed=7)
    res = calibrate_scaramuzza(views, SIZE)
    n_points, n_params = 8 * 42, 8 + 6 * 8  # cx, cy, c, d, beta_0, beta_2..beta_4
    assert res.rms_px == pytest.approx(noise * math.sqrt(1 - n_params / (2 * n_points)), rel=0.12)
    assert res.camera.cx == pytest.approx(TRUE_SCARAMUZZA.cx, abs=2.0)


# --------------------------------------------------------------------------- views, outliers, output


def bad_view_set(seed: int = 11) -> list[CornerView]:
    views = synthetic_views(unified_pixels, noise_px=0.2, seed=seed)
    # View 3: a bent board: one board line shifted 3 px, its neighbour -3 px (like imgMei_008).
    bad = views[3].image_points.copy()
    bad[7:14] += 3.0
    bad[14:21] -= 3.0
    views[3] = CornerView(views[3].image, bad, views[3].board_points_m)
    return views


def test_default_keeps_every_view_and_flags_the_outlier():
    res = calibrate_unified(bad_view_set(), SIZE)
    assert [v.image for v in res.per_image] == [f"view{i}.png" for i in range(8)]
    assert res.outliers == ["view3.png"]
    assert res.excluded == ()


def test_auto_exclude_drops_the_outlier_and_says_why():
    res = calibrate_unified(bad_view_set(), SIZE, auto_exclude=True)
    assert [e.image for e in res.excluded] == ["view3.png"]
    assert "x median" in res.excluded[0].reason
    assert res.excluded[0].rms_px > 2.0  # still reported under the final intrinsics
    assert res.rms_px < 0.25
    assert "view3.png" not in [v.image for v in res.per_image]


def test_exclude_by_name_or_stem_and_unknown_names():
    views = synthetic_views(unified_pixels, n_views=5)
    res = calibrate(views, "unified", SIZE, exclude=["view1", "view2.png"])
    assert [e.image for e in res.excluded] == ["view1.png", "view2.png"]
    assert all(e.reason == "excluded by the user" for e in res.excluded)
    assert len(res.per_image) == 3
    with pytest.raises(ValueError, match="no single view named 'nope'"):
        calibrate(views, "unified", SIZE, exclude=["nope"])
    with pytest.raises(ValueError, match="needs >= 3 views"):
        calibrate(views, "unified", SIZE, exclude=["view0", "view1", "view2"])
    with pytest.raises(ValueError, match="model must be one of"):
        calibrate(views, "pinhole", SIZE)


def test_result_json_is_loadable_and_reproduces_rms(tmp_path, unified_exact):
    out = tmp_path / "calib.json"
    unified_exact.save(out)
    data = json.loads(out.read_text())
    for key in ("camera", "rms_px", "per_image", "excluded", "model", "corners_file"):
        assert key in data
    assert data["per_image"][0]["points"] == 42
    cam = load_camera(out)
    assert cam == unified_exact.camera
    views = synthetic_views(unified_pixels)
    err = np.concatenate(
        [
            reproject(cam, v, np.array(r["rotation_vector"] + r["translation_m"])) - v.image_points
            for v, r in zip(views, data["per_image"], strict=True)
        ]
    )
    assert math.sqrt((err**2).sum(1).mean()) == pytest.approx(data["rms_px"], abs=1e-9)


# --------------------------------------------------------------------------- corner files


def test_read_corners_converts_to_zero_based_pixels_and_metres(tmp_path):
    views = synthetic_views(unified_pixels, n_views=3)
    path = write_corner_file(tmp_path / "c.json", views)
    cs = read_corners(path)
    assert cs.names == ["view0.png", "view1.png", "view2.png"]
    assert np.allclose(cs.views[1].image_points, views[1].image_points, atol=1e-9)
    assert np.allclose(cs.views[1].board_points_m, views[1].board_points_m, atol=1e-12)
    assert np.allclose(
        read_corners(path, board_unit_m=1.0).views[0].board_points_m, views[0].board_points_m * 1e3
    )


@pytest.mark.parametrize(
    "mutate, message",
    [
        (lambda d: d.pop("sets"), "missing field 'sets'"),
        (
            lambda d: d["sets"][1].pop("board_points_xyz"),
            r"sets\[1\]: missing field 'board_points_xyz'",
        ),
        (
            lambda d: d["sets"][0].__setitem__("image_points_uv_1based", [[1, 2, 3]] * 42),
            r"sets\[0\] \(view0.png\): field 'image_points_uv_1based' must have shape \(N, 2\), got \(42, 3\)",
        ),
        (
            lambda d: d["sets"][2]["board_points_xyz"].pop(),
            "has 42 rows but 'board_points_xyz' has 41",
        ),
        (lambda d: d["sets"][0]["board_points_xyz"][5].__setitem__(2, 4.0), "must be planar"),
        (
            lambda d: d["sets"][0].__setitem__("image_points_uv_1based", "oops"),
            "image_points_uv_1based",
        ),
        (lambda d: d["sets"][1].__setitem__("image", "view0.png"), "listed twice"),
    ],
)
def test_read_corners_errors_name_file_set_and_field(tmp_path, mutate, message):
    path = write_corner_file(tmp_path / "c.json", synthetic_views(unified_pixels, n_views=3))
    data = json.loads(path.read_text())
    mutate(data)
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=message) as exc:
        read_corners(path)
    assert str(path) in str(exc.value)


def test_read_corners_rejects_non_json(tmp_path):
    path = tmp_path / "c.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        read_corners(path)


def test_find_image_size_reads_a_manifest(tmp_path):
    views = synthetic_views(unified_pixels, n_views=3)
    (tmp_path / "corners").mkdir()
    path = write_corner_file(tmp_path / "corners" / "c.json", views)
    rows = ["path\tbytes\timage_size_mode\tsha256"]
    rows += [f"images/{v.image}\t10\t1024x768 RGB\t0" for v in views]
    (tmp_path / "MANIFEST.tsv").write_text("\n".join(rows) + "\n")
    assert find_image_size(read_corners(path)) == (1024, 768)
    (tmp_path / "MANIFEST.tsv").write_text(
        "\n".join(rows[:-1] + [rows[-1].replace("1024x768", "640x480")])
    )
    with pytest.raises(ValueError, match="different sizes"):
        find_image_size(read_corners(path))


# --------------------------------------------------------------------------- command line


def run_cli(argv: list[str]) -> int:
    import argparse

    parser = argparse.ArgumentParser()
    calibrate_cmd.configure(parser)
    return calibrate_cmd.run(parser.parse_args(argv))


def test_cli_writes_calibration_and_table(tmp_path, capsys):
    path = write_corner_file(
        tmp_path / "c.json", synthetic_views(unified_pixels, n_views=5, noise_px=0.1)
    )
    out = tmp_path / "out" / "calib.json"
    rc = run_cli(
        [
            "--corners",
            str(path),
            "--model",
            "unified",
            "--out",
            str(out),
            "--image-size",
            "1024",
            "768",
            "--exclude",
            "view4",
        ]
    )
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["model"] == "unified" and data["corners_file"] == str(path)
    assert [e["image"] for e in data["excluded"]] == ["view4.png"]
    printed = capsys.readouterr().out
    assert "view0.png" in printed and f"rms_px = {data['rms_px']:.4f}" in printed


def test_cli_reports_bad_input(tmp_path, capsys):
    path = write_corner_file(tmp_path / "c.json", synthetic_views(unified_pixels, n_views=3))
    rc = run_cli(["--corners", str(path), "--model", "unified", "--out", str(tmp_path / "o.json")])
    assert rc == 2
    assert "image size unknown" in capsys.readouterr().err
    assert not (tmp_path / "o.json").exists()


# --------------------------------------------------------------------------- real data


def real_corners(realdata: Path, name: str):
    path = realdata / CORNERS / name
    if not path.is_file():
        pytest.skip(f"real corner file {path} is absent")
    cs = read_corners(path)
    size = find_image_size(cs)
    if size is None:
        pytest.skip(f"image size of {path} unknown (no MANIFEST.tsv)")
    return cs, size


@pytest.mark.realdata
def test_real_vmr_unified_all_views(realdata):
    cs, size = real_corners(realdata, "VMRImagePts.json")
    res = calibrate(cs, "unified", size)
    assert size == (1024, 768)
    assert len(res.per_image) == 10 and not res.excluded
    assert res.rms_px <= 0.5
    assert not res.outliers


@pytest.mark.realdata
def test_real_vmr_scaramuzza_all_views(realdata):
    cs, size = real_corners(realdata, "VMRImagePts.json")
    res = calibrate(cs, "scaramuzza", size)
    assert len(res.per_image) == 10
    assert res.rms_px <= 0.5


@pytest.mark.realdata
def test_real_mei_unified_without_the_bad_views(realdata):
    cs, size = real_corners(realdata, "imgParaPts.json")
    res = calibrate(cs, "unified", size, exclude=sorted(MEI_BAD))
    assert res.rms_px <= 0.5
    assert {e.image for e in res.excluded} == MEI_BAD


@pytest.mark.realdata
def test_real_mei_automatic_rejection_finds_the_bad_views(realdata):
    cs, size = real_corners(realdata, "imgParaPts.json")
    res = calibrate(cs, "unified", size, auto_exclude=True)
    assert {e.image for e in res.excluded} == MEI_BAD
    assert res.rms_px <= 0.5
