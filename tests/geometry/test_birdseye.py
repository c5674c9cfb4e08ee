"""Omni <-> metric bird's-eye view: conventions, thesis eqs. 5.3.3-5.3.6, golden grid, round
trip, and straight floor lines on an analytically rendered tiled floor."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import torch
from scipy.ndimage import binary_erosion

from omnideep.geometry.birdseye import (
    BirdsEyeToOmniWarp,
    BirdsEyeWarp,
    birdseye_cell_of_points,
    birdseye_grid,
    birdseye_grid_px,
    birdseye_points,
    omni_from_birdseye_grid,
)
from omnideep.geometry.camera import camera_from_dict, pixel_grid
from omnideep.geometry.catadioptric import UnifiedCamera, paraboloid_camera
from omnideep.geometry.sampling import remap

GOLDEN = Path(__file__).parent / "golden" / "warp_grids.json"


def test_cell_centres_follow_the_conventions():
    pts = birdseye_points(size=(4, 6), resolution=0.5)
    torch.testing.assert_close(pts[0, 0], torch.tensor([0.75, 1.25, 0.0], dtype=torch.float64))
    torch.testing.assert_close(pts[3, 5], torch.tensor([-0.75, -1.25, 0.0], dtype=torch.float64))
    back = birdseye_cell_of_points(pts, size=(4, 6), resolution=0.5)
    torch.testing.assert_close(back, pixel_grid(4, 6, dtype=torch.float64))


def test_forward_is_up_and_left_is_left(hyperbolic_camera):
    """The top-centre cell is ahead of the robot and looks up in the omni image; the left-centre
    cell is to the robot's left and looks left."""
    cam = hyperbolic_camera
    map_uv, valid = birdseye_grid(cam, camera_height=1.0, size=(41, 41), resolution=0.05)
    rel = map_uv - torch.tensor([cam.cx, cam.cy], dtype=torch.float64)
    top, left = rel[0, 20], rel[20, 0]
    assert valid[0, 20] and valid[20, 0]
    assert top[1] < -10 and abs(float(top[0])) < 1e-9
    assert left[0] < -10 and abs(float(left[1])) < 1e-9
    assert rel[40, 20, 1] > 10 and rel[20, 40, 0] > 10  # behind is down, right is right
    assert not valid[20, 20]  # straight down is the blind spot


def test_golden_grid():
    """A fixed camera's bird's-eye grid matches values computed independently from the conventions."""
    golden = json.loads(GOLDEN.read_text())
    cam = camera_from_dict(golden["camera"])
    spec = golden["birdseye"]
    size = tuple(spec["size"])
    map_uv, valid = birdseye_grid(
        cam, camera_height=spec["camera_height"], size=size, resolution=spec["resolution"]
    )
    pts = birdseye_points(size=size, resolution=spec["resolution"])
    for cell in spec["cells"]:
        r, c = cell["row"], cell["col"]
        assert pts[r, c, :2].tolist() == pytest.approx([cell["x"], cell["y"]], abs=1e-9)
        assert map_uv[r, c].tolist() == pytest.approx(cell["uv"], abs=1e-5), (r, c)
        assert bool(valid[r, c]) == cell["valid"], (r, c)


def _thesis_birdseye(
    h: float, cx: float, cy: float, z: float, size: tuple[int, int]
) -> torch.Tensor:
    """Eqs. 5.3.3-5.3.6 written out: bird's-eye pixel offsets (x_be, y_be) on a plane z px away."""
    rows, cols = size
    uv = pixel_grid(rows, cols, dtype=torch.float64)
    x_be = uv[..., 0] - (cols - 1) / 2  # same orientation as the omni image (CONVENTIONS.md)
    y_be = uv[..., 1] - (rows - 1) / 2
    theta = torch.arccos(z / torch.sqrt(x_be**2 + y_be**2 + z**2))  # 5.3.3
    phi = torch.atan2(y_be, x_be)  # 5.3.4 (quadrant-aware arctan)
    rho = h / (1 + torch.cos(theta))  # 5.3.5
    x_omn = rho * torch.sin(theta) * torch.cos(phi)  # 5.3.6
    y_omn = rho * torch.sin(theta) * torch.sin(phi)
    return torch.stack([x_omn + cx, y_omn + cy], dim=-1)


@pytest.mark.parametrize("z", [50.0, 37.0])  # the plane distances of thesis Fig. 5.3
def test_paraboloid_birdseye_is_the_thesis_formula(z):
    cam = paraboloid_camera(95.0, 160.3, 119.6, 320, 240, r_min=10.0, r_max=115.0)
    map_uv, valid = birdseye_grid_px(cam, plane_distance_px=z, size=(81, 101))
    torch.testing.assert_close(
        map_uv, _thesis_birdseye(95.0, 160.3, 119.6, z, (81, 101)), rtol=0, atol=1e-9
    )
    assert valid.any() and not valid.all()


def test_metric_view_equals_pixel_view_with_z_over_resolution(hyperbolic_camera):
    """A camera at H metres with r metres per cell is the pixel-unit view with z = H / r."""
    metric, mv = birdseye_grid(hyperbolic_camera, camera_height=0.8, size=(30, 40), resolution=0.04)
    pixel, pv = birdseye_grid_px(hyperbolic_camera, plane_distance_px=0.8 / 0.04, size=(30, 40))
    torch.testing.assert_close(metric, pixel, rtol=0, atol=1e-9)
    assert torch.equal(mv, pv)


def test_inverse_grid_hits_the_floor_where_the_forward_grid_came_from(scaramuzza_camera):
    """Composing the two grids is the identity on bird's-eye cells (no image resampling)."""
    cam = scaramuzza_camera
    size, res = (40, 50), 0.05
    fwd, valid = birdseye_grid(cam, camera_height=0.9, size=size, resolution=res)
    inv, inv_valid = omni_from_birdseye_grid(cam, camera_height=0.9, size=size, resolution=res)
    sampled = remap(inv.permute(2, 0, 1)[None], fwd[None])[0].permute(1, 2, 0)
    # Bilinear interpolation of the smooth inverse map: skip cells whose 2 x 2 omni footprint
    # leaves the inverse map's valid region.
    footprint = torch.from_numpy(binary_erosion(inv_valid.numpy(), iterations=1))
    ok = (
        valid
        & footprint[
            fwd[..., 1].round().long().clamp(0, cam.height - 1),
            fwd[..., 0].round().long().clamp(0, cam.width - 1),
        ]
    )
    assert ok.sum() > 0.5 * valid.sum()
    err = (sampled - pixel_grid(*size, dtype=torch.float64))[ok].abs().max()
    assert err < 0.035  # measured 0.023 cells


def test_inverse_valid_only_for_rays_that_hit_the_floor_within_the_extent(hyperbolic_camera):
    cam = hyperbolic_camera
    map_uv, valid = omni_from_birdseye_grid(cam, camera_height=1.0, size=(20, 20), resolution=0.1)
    rays = cam.unproject(pixel_grid(128, 128, dtype=torch.float64))
    assert not (valid & (rays[..., 2] <= 0)).any()  # horizon and above never hit the floor
    assert ((map_uv[valid] >= -0.5) & (map_uv[valid] <= 19.5)).all()
    # Along the row through the centre (robot's right): 15 px out the ray meets the floor at
    # 0.8 m (inside the 2 m x 2 m view), 40 px out at ~5 m (outside), 58 px out above the horizon.
    floor_dist = lambda u: float((rays[63, u, :2] / rays[63, u, 2]).norm())  # noqa: E731
    assert floor_dist(79) < 1.0 < floor_dist(104) and rays[63, 122, 2] < 0
    assert valid[63, 79] and not valid[63, 104] and not valid[63, 122]


def _smooth(height: int, width: int) -> torch.Tensor:
    uv = pixel_grid(height, width, dtype=torch.float64)
    u, v = uv[..., 0], uv[..., 1]
    img = (
        0.5
        + 0.25 * torch.sin(2 * math.pi * u / 23 + 0.3) * torch.cos(2 * math.pi * v / 19)
        + 0.2 * torch.cos(2 * math.pi * (u + v) / 31)
    )
    return img[None, None].float()


def test_warp_then_inverse_reproduces_the_interior(hyperbolic_camera):
    """omni -> bird's-eye (4 m x 4 m, 2 cm cells) -> omni gives back a smooth image on the
    floor region eroded by 2 px. Measured max abs error (values in [0.05, 0.95]): 0.0043
    (0.0019 with 1 cm cells, 0.0093 with 4 cm cells)."""
    cam = hyperbolic_camera
    image = _smooth(128, 128) * cam.valid_pixels(pixel_grid(128, 128)).float()
    kwargs = dict(camera_height=1.0, size=(200, 200), resolution=0.02)
    back = BirdsEyeToOmniWarp(cam, **kwargs)(BirdsEyeWarp(cam, **kwargs)(image))
    valid = omni_from_birdseye_grid(cam, **kwargs)[1]
    interior = torch.from_numpy(binary_erosion(valid.numpy(), iterations=2))
    assert interior.sum() > 1200  # the floor out to 2 m, less the blind spot
    assert (back - image)[..., interior].abs().max() < 0.006


# --- straight floor lines ---------------------------------------------------------------------

TILE = 0.5  # metres between grout lines
GROUT = 0.05  # grout width, metres
OFFSET = (0.13, -0.07)  # grout line positions: x = 0.13 + k TILE, y = -0.07 + k TILE, metres
BRIGHT, DARK = 0.9, 0.1


def render_tiled_floor(cam, camera_height: float, supersample: int = 4) -> torch.Tensor:
    """An omni image ``(1, 1, H, W)`` of an endless tiled floor, rendered analytically.

    Each pixel averages ``supersample^2`` sub-pixel rays: unproject, intersect with the floor
    ``z = 0`` of the robot frame, and shade grout (``DARK``) within ``GROUT / 2`` of a grout
    line, tile (``BRIGHT``) elsewhere. Rays that miss the floor and pixels outside the annulus are 0.
    """
    s = supersample
    sub = (torch.arange(s, dtype=torch.float64) + 0.5) / s - 0.5
    grid = pixel_grid(cam.height, cam.width, dtype=torch.float64)
    offsets = torch.stack(torch.meshgrid(sub, sub, indexing="xy"), dim=-1).reshape(-1, 2)
    pixels = grid[:, :, None, :] + offsets  # (H, W, s^2, 2)
    rays = cam.unproject(pixels)
    down = rays[..., 2]
    t = camera_height / down.clamp_min(1e-9)
    x, y = -rays[..., 1] * t, -rays[..., 0] * t  # robot frame (CONVENTIONS.md)

    def dist_to_line(a: torch.Tensor, a0: float) -> torch.Tensor:
        r = torch.remainder(a - a0, TILE)
        return torch.minimum(r, TILE - r)

    grout = (dist_to_line(x, OFFSET[0]) < GROUT / 2) | (dist_to_line(y, OFFSET[1]) < GROUT / 2)
    shade = torch.where(grout, DARK, BRIGHT) * (down > 1e-6)
    image = shade.mean(-1) * cam.valid_pixels(grid)
    return image[None, None].float()


def grout_line_residuals(view: torch.Tensor, valid: torch.Tensor, resolution: float) -> list[dict]:
    """Detect the grout lines of a bird's-eye view and fit a straight line to each.

    For each expected grout line (constant ``x``: a row band; constant ``y``: a column band) and each
    column (row) across it whose band is fully valid, the line's sub-cell position is the
    darkness-weighted centroid ``sum(p d) / sum(d)``, ``d = max(BRIGHT - I, 0)``, over a band of
    +-0.4 tiles around the expected position (the expected position only groups points; the fit is
    free), skipping where a perpendicular grout line crosses the band. A total-least-squares line through the points gives the RMS perpendicular residual in
    cells and the fitted offset from the expected position.
    """
    img = view[0, 0].double().numpy()
    # Cells at the blind spot's edge sample omni pixels outside the annulus (zeros) in their
    # bilinear footprint: keep 4 cells (>= 1 omni pixel here) away from it.
    ok = binary_erosion(valid.numpy(), iterations=4)
    rows, cols = img.shape
    half = int(0.4 * TILE / resolution)
    results = []
    for axis in (0, 1):  # 0: lines of constant x (rows), 1: lines of constant y (columns)
        n = rows if axis == 0 else cols
        centre = (n - 1) / 2
        a0 = OFFSET[axis]
        extent = centre * resolution
        for k in range(-10, 11):
            pos_m = a0 + k * TILE
            if abs(pos_m) > extent - 0.5 * TILE:
                continue
            expected = centre - pos_m / resolution  # row (axis 0) or column (axis 1)
            lo, hi = int(round(expected)) - half, int(round(expected)) + half + 1
            # Skip where a perpendicular grout line crosses the band (the band is all dark there).
            m = cols if axis == 0 else rows
            cross = [
                (m - 1) / 2 - (OFFSET[1 - axis] + j * TILE) / resolution for j in range(-10, 11)
            ]
            clear = GROUT / resolution / 2 + 3  # cells
            pts = []
            for t in range(m):
                if min(abs(t - c) for c in cross) < clear:
                    continue
                band = img[lo:hi, t] if axis == 0 else img[t, lo:hi]
                band_ok = ok[lo:hi, t] if axis == 0 else ok[t, lo:hi]
                if not band_ok.all():
                    continue
                d = np.clip(BRIGHT - band, 0, None)
                if d.sum() < 0.5 * (BRIGHT - DARK) * GROUT / resolution:  # grout not seen
                    continue
                p = (np.arange(lo, hi) * d).sum() / d.sum()
                pts.append((t, p))
            if len(pts) < 20:
                continue
            pts = np.asarray(pts)
            mean = pts.mean(0)
            _, _, vt = np.linalg.svd(pts - mean)
            normal = vt[1]
            resid = (pts - mean) @ normal
            results.append(
                dict(
                    axis=axis,
                    k=k,
                    points=len(pts),
                    rms=float(np.sqrt((resid**2).mean())),
                    offset=float(mean[1] - expected),
                    slope=float(abs(vt[0][1] / vt[0][0])),
                )
            )
    return results


_FLOOR_CAMERAS = {
    "hyperbolic": UnifiedCamera(
        xi=0.8,
        fx=72.0,
        fy=72.0,
        cx=128.3,
        cy=127.6,
        width=256,
        height=256,
        r_min=24.0,
        r_max=120.0,
        k1=0.02,
    ),
    "paraboloid": paraboloid_camera(80.0, 127.5, 128.2, 256, 256, r_min=20.0, r_max=120.0),
}


STRAIGHT_RMS_CELLS = 0.3  # bound on the worst grout line's RMS residual, bird's-eye cells


@pytest.mark.parametrize("name", sorted(_FLOOR_CAMERAS))
def test_floor_lines_stay_straight(name):
    """Grout lines of a rendered tiled floor are straight and in place in the bird's-eye view.

    256 x 256 omni image of the floor seen from 1.0 m (4 x 4 sub-pixel rays per pixel); view
    4 m x 4 m at 2 cm per cell; 14 grout lines (5 cm wide, 0.5 m apart). Measured
    (``pytest tests/geometry/test_birdseye.py -k straight -s`` prints every line):
    worst-line RMS residual 0.157 cells (hyperbolic, mean over lines 0.100) and 0.206 cells
    (paraboloid, mean 0.118), i.e. 3-4 mm; offsets from the metric position <= 0.065 cells;
    slopes <= 5e-4. The residual is sampling, not geometry: doubling the omni resolution halves
    it (0.073 cells). Wrong cameras fail the bound (test below).
    """
    cam = _FLOOR_CAMERAS[name]
    omni = render_tiled_floor(cam, camera_height=1.0)
    warp = BirdsEyeWarp(cam, camera_height=1.0, size=(200, 200), resolution=0.02)
    lines = grout_line_residuals(warp(omni), warp.valid, 0.02)
    print(
        name,
        [
            (d["axis"], d["k"], d["points"], round(d["rms"], 3), round(d["offset"], 3))
            for d in lines
        ],
    )
    assert len(lines) == 14
    assert max(d["rms"] for d in lines) < STRAIGHT_RMS_CELLS
    assert np.mean([d["rms"] for d in lines]) < 0.15
    assert max(abs(d["offset"]) for d in lines) < 0.25  # metric scale and orientation
    assert max(d["slope"] for d in lines) < 0.01


def test_floor_lines_bend_with_the_wrong_camera():
    """Negative control for the straightness bound: a mismatched model bends the lines.

    Measured worst-line RMS: 2.38 cells with xi 0.8 -> 0.7 (refocused to keep the horizon
    circle), 0.45 cells with the k1 = 0.02 distortion ignored.
    """
    cam = _FLOOR_CAMERAS["hyperbolic"]
    omni = render_tiled_floor(cam, camera_height=1.0)
    wrong_xi = replace(cam, xi=0.7, fx=cam.fx * 0.7 / 0.8, fy=cam.fy * 0.7 / 0.8)
    for wrong, bound in ((wrong_xi, 1.0), (replace(cam, k1=0.0), STRAIGHT_RMS_CELLS)):
        warp = BirdsEyeWarp(wrong, camera_height=1.0, size=(200, 200), resolution=0.02)
        lines = grout_line_residuals(warp(omni), warp.valid, 0.02)
        assert max(d["rms"] for d in lines) > bound


def test_modules_hold_persistent_buffers_and_check_shapes(hyperbolic_camera):
    warp = BirdsEyeWarp(hyperbolic_camera, camera_height=1.0, size=(30, 40), resolution=0.05)
    assert set(warp.state_dict()) == {"grid", "valid"}
    assert warp.output_size == (30, 40) and warp.input_size == (128, 128)
    with pytest.raises(
        ValueError,
        match=r"BirdsEyeWarp input must have shape \(B, C, 128, 128\), got \(1, 1, 30, 40\)",
    ):
        warp(torch.zeros(1, 1, 30, 40))
    inverse = BirdsEyeToOmniWarp(
        hyperbolic_camera, camera_height=1.0, size=(30, 40), resolution=0.05
    )
    assert inverse.input_size == (30, 40) and inverse.output_size == (128, 128)
    with pytest.raises(
        ValueError,
        match=r"BirdsEyeToOmniWarp input must have shape \(B, C, 30, 40\), got \(1, 1, 40, 30\)",
    ):
        inverse(torch.zeros(1, 1, 40, 30))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (
            dict(camera_height=0.0, size=(4, 4), resolution=0.1),
            "camera_height must be positive metres, got 0.0",
        ),
        (
            dict(camera_height=1.0, size=(4,), resolution=0.1),
            r"size must be \(rows, cols\) of positive ints, got \(4,\)",
        ),
        (dict(camera_height=1.0, size=(4, 4.5), resolution=0.1), r"got \(4, 4.5\)"),
        (
            dict(camera_height=1.0, size=(4, 4), resolution=-1.0),
            "resolution must be positive metres per cell, got -1.0",
        ),
    ],
)
def test_bad_arguments_are_named(hyperbolic_camera, kwargs, match):
    with pytest.raises(ValueError, match=match):
        birdseye_grid(hyperbolic_camera, **kwargs)
    with pytest.raises(ValueError, match=match):
        omni_from_birdseye_grid(hyperbolic_camera, **kwargs)


def test_bad_plane_distance_is_named(parabolic_camera):
    with pytest.raises(
        ValueError, match="plane_distance_px must be a positive number of pixels, got -3"
    ):
        birdseye_grid_px(parabolic_camera, plane_distance_px=-3, size=(4, 4))


def test_gradients_reach_the_image_and_the_camera(parabolic_camera):
    image = _smooth(128, 128).requires_grad_()
    warp = BirdsEyeWarp(parabolic_camera, camera_height=1.0, size=(20, 20), resolution=0.1)
    warp(image).sum().backward()
    assert image.grad is not None and image.grad.abs().sum() > 0

    h = torch.tensor(40.0, dtype=torch.float64, requires_grad=True)
    cam = replace(parabolic_camera, fx=h, fy=h)
    map_uv, valid = birdseye_grid(cam, camera_height=1.0, size=(20, 20), resolution=0.1)
    remap(_smooth(128, 128).double(), map_uv, valid).sum().backward()
    assert h.grad is not None and torch.isfinite(h.grad) and h.grad.abs() > 0
