"""Straight lines on a real checkerboard, through the calibrated camera (issue 2, section 2).

The real VMR and Mei views (``../shared/realdata/ocamcalib-omni``) show a hand-held
checkerboard. Each set is calibrated with the library's unified model (VMR: all views; Mei:
without ``imgMei_004`` and ``imgMei_008``). Each tested view is then warped onto its board plane
(:func:`~omnideep.geometry.birdseye.plane_grid` + :func:`~omnideep.geometry.sampling.remap`,
1 mm per cell, with the view's calibrated pose). Straightness is measured twice:

(a) *landing*: the corner file's corners, found in the omni image, are mapped onto the board
    plane (:func:`~omnideep.geometry.birdseye.plane_points_of_pixels`). They must land on the
    board's regular grid. The residual is in mm.
(b) *detection*: ``cv2.findChessboardCornersSB`` finds the corners in the rectified image,
    independently of the corner file. A total-least-squares line is fitted through each board
    row and each board column. The residuals are the distances to those lines in mm
    (straightness), and the mean square size is compared with the true size in
    ``calib/boards.json``.

Negative controls: a wrong mirror parameter (``xi x 0.8``, each view's pose re-fitted for that
camera) bends the lines. A board-scale error of 1/42 makes the squares measure that much
smaller. This is the 41 mm that ``imgParaPts.json`` states for Mei's 42 mm board; calibrating
with a wrong unit scales every pose translation by the same factor.

Run as a script to print the figures for every view and write the docs figure::

    .venv/bin/python tests/geometry/test_checkerboard_realdata.py \\
        --figure out/checkerboard_rectified_vmr.png
"""

from __future__ import annotations

import argparse
import dataclasses
import io
import os
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from omnideep.geometry.calibration import (
    CalibrationResult,
    CornerSet,
    CornerView,
    calibrate,
    find_image_size,
    fit_view_pose,
    locate_image,
    read_corners,
)
from omnideep.geometry.catadioptric import UnifiedCamera
from omnideep.realdata.checkerboard import (
    RESOLUTION_M,
    Measurement,
    board_axes,
    calibrate_board,
    measure_view,
)
from omnideep.realdata.checkerboard import rms as _rms

OCAM = Path("ocamcalib-omni")
#: The wrong-xi negative control.
WRONG_XI_FACTOR = 0.8
#: The board-scale negative control: the 41 mm that imgParaPts.json states for a 42 mm board.
WRONG_SCALE = 41.0 / 42.0


@dataclass(frozen=True)
class Bounds:
    """Bounds asserted on every tested view, chosen from the measurement with a margin (mm)."""

    landing_rms_mm: float
    landing_max_mm: float
    line_rms_mm: float
    square_mean_mm: float  # |mean square size - true size|
    square_axis_mm: float  # |mean square size along board x or y - true size|


@dataclass(frozen=True)
class BoardSet:
    """A real image set, its calibration choices and the views the tests measure."""

    name: str
    corners: str  # file under ocamcalib-omni/corners/json
    board: str  # key of calib/boards.json
    exclude: tuple[str, ...]
    views: tuple[str, ...]
    bounds: Bounds


# Measured on the tested views (docs/calibration.md has every view):
# VMR 0/3/7: landing RMS 0.33-0.45 mm (max 0.87), line RMS 0.07-0.14 mm,
# squares 29.94-29.98 mm (per axis 29.89-30.02).
# Mei 001/007/009: landing RMS 0.47-0.79 mm (max 2.47), line RMS 0.21-0.30 mm,
# squares 42.03-42.09 mm (per axis 41.92-42.14).
SETS = {
    "vmr": BoardSet(
        name="VMR",
        corners="VMRImagePts.json",
        board="VMRImage",
        exclude=(),
        views=("VMRImage0.jpg", "VMRImage3.jpg", "VMRImage7.jpg"),
        bounds=Bounds(0.8, 1.5, 0.3, 0.2, 0.3),
    ),
    "mei": BoardSet(
        name="Mei",
        corners="imgParaPts.json",
        board="imgMei_",
        exclude=("imgMei_004", "imgMei_008"),
        views=("imgMei_001.jpg", "imgMei_007.jpg", "imgMei_009.jpg"),
        bounds=Bounds(1.2, 3.5, 0.5, 0.25, 0.4),
    ),
}


# --------------------------------------------------------------------------- data


@dataclass(frozen=True, eq=False)
class Calibrated:
    """A calibrated real set: corners, calibration and the true square size."""

    spec: BoardSet
    corners: CornerSet
    result: CalibrationResult
    square_m: float

    @property
    def camera(self) -> UnifiedCamera:
        return self.result.camera

    def view(self, image: str) -> CornerView:
        return next(v for v in self.corners.views if v.image == image)

    def pose(self, image: str) -> np.ndarray:
        """The calibrated ``(6,)`` board-to-camera pose (rotation vector, translation in m)."""
        p = next(p for p in self.result.per_image if p.image == image)
        return np.r_[p.rotation_vector, p.translation_m]

    def image(self, image: str) -> np.ndarray:
        """The view's image, ``(H, W)`` float64 grey levels."""
        path = locate_image(self.corners.path, image)
        if path is None:
            pytest.skip(f"image {image} of {self.corners.path} is absent")
        grey = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if grey is None:
            raise ValueError(f"{path}: not a readable image")
        return grey.astype(np.float64)


def calibrate_set(root: Path, spec: BoardSet) -> Calibrated:
    """Read a set's corners with the true board unit and calibrate the unified model
    (:func:`omnideep.realdata.checkerboard.calibrate_board`)."""
    try:
        cal = calibrate_board(
            root / OCAM / "corners" / "json" / spec.corners,
            root / OCAM / "calib" / "boards.json",
            spec.board,
            exclude=spec.exclude,
        )
    except FileNotFoundError as exc:
        pytest.skip(str(exc))
    return Calibrated(spec, cal.corners, cal.result, cal.square_m)


# --------------------------------------------------------------------------- measurement


def wrong_xi(cal: Calibrated, image: str) -> tuple[UnifiedCamera, np.ndarray]:
    """The negative control: xi scaled by ``WRONG_XI_FACTOR``, the view's pose re-fitted for it."""
    camera = dataclasses.replace(cal.camera, xi=cal.camera.xi * WRONG_XI_FACTOR)
    pose, _ = fit_view_pose(camera, cal.view(image))
    return camera, pose


def scaled_pose(pose: np.ndarray, factor: float) -> np.ndarray:
    """The pose a calibration with the board unit scaled by ``factor`` gives: translation x factor."""
    return np.r_[pose[:3], pose[3:] * factor]


# --------------------------------------------------------------------------- tests


@pytest.fixture(scope="module", params=sorted(SETS))
def calibrated(request, realdata) -> Calibrated:
    """Each real set, calibrated once per module (about 1-2 s each)."""
    cal = calibrate_set(realdata, SETS[request.param])
    assert cal.result.rms_px <= 0.5
    return cal


@pytest.fixture(scope="module")
def measured(calibrated) -> dict[str, Measurement]:
    """The tested views of a set, measured at their calibrated poses."""
    return {
        name: measure_view(
            calibrated.camera,
            calibrated.view(name),
            calibrated.pose(name),
            calibrated.image(name),
            calibrated.square_m,
        )
        for name in calibrated.spec.views
    }


@pytest.mark.realdata
def test_file_corners_land_on_the_board_grid(calibrated, measured):
    """(a) The corners found in the omni image, mapped onto the rectified board, form its grid."""
    b = calibrated.spec.bounds
    for name, m in measured.items():
        assert _rms(m.landing_mm) <= b.landing_rms_mm, (name, _rms(m.landing_mm))
        assert m.landing_mm.max() <= b.landing_max_mm, (name, m.landing_mm.max())


@pytest.mark.realdata
def test_detected_rows_and_columns_are_straight(calibrated, measured):
    """(b) Corners detected in the rectified board lie on straight rows and columns."""
    b = calibrated.spec.bounds
    for name, m in measured.items():
        assert _rms(m.line_mm) <= b.line_rms_mm, (name, _rms(m.line_mm))


@pytest.mark.realdata
def test_detected_squares_have_the_true_size(calibrated, measured):
    """(b) The rectified squares measure the true square size from boards.json, along both axes."""
    b = calibrated.spec.bounds
    true_mm = calibrated.square_m * 1e3
    for name, m in measured.items():
        assert abs(m.square_mm - true_mm) <= b.square_mean_mm, (name, m.square_mm)
        for axis in (m.square_x_mm, m.square_y_mm):
            assert abs(axis - true_mm) <= b.square_axis_mm, (name, m.square_x_mm, m.square_y_mm)


@pytest.mark.realdata
def test_wrong_xi_bends_the_lines(calibrated, measured):
    """Negative control: with xi x 0.8 (pose re-fitted), both residuals exceed twice their bounds."""
    b = calibrated.spec.bounds
    for name, good in measured.items():
        camera, pose = wrong_xi(calibrated, name)
        bad = measure_view(
            camera, calibrated.view(name), pose, calibrated.image(name), calibrated.square_m
        )
        assert _rms(bad.landing_mm) >= 2 * b.landing_rms_mm, (name, _rms(bad.landing_mm))
        assert _rms(bad.line_mm) >= 2 * b.line_rms_mm, (name, _rms(bad.line_mm))
        assert _rms(bad.line_mm) >= 3 * _rms(good.line_mm), (name, _rms(bad.line_mm))


@pytest.mark.realdata
def test_wrong_board_scale_makes_the_squares_the_wrong_size(calibrated, measured):
    """Negative control: a 1/42 board-scale error shrinks the squares by that factor, lines stay straight."""
    b = calibrated.spec.bounds
    true_mm = calibrated.square_m * 1e3
    for name, good in measured.items():
        pose = scaled_pose(calibrated.pose(name), WRONG_SCALE)
        bad = measure_view(
            calibrated.camera,
            calibrated.view(name),
            pose,
            calibrated.image(name),
            calibrated.square_m,
        )
        assert abs(bad.square_mm - true_mm) >= 2 * b.square_mean_mm, (name, bad.square_mm)
        assert bad.square_mm == pytest.approx(good.square_mm * WRONG_SCALE, abs=0.05), name
        assert _rms(bad.line_mm) == pytest.approx(_rms(good.line_mm) * WRONG_SCALE, abs=0.05)


# --------------------------------------------------------------------------- script


def _table(cal: Calibrated) -> str:
    """Markdown rows of every used view of a set: correct camera, then the controls."""
    true_mm = cal.square_m * 1e3
    lines = [
        f"{cal.spec.name} (true square {true_mm:g} mm; calibration {cal.result.rms_px:.4f} px)",
        "| view | landing RMS / max mm (px) | line RMS / max mm (px) | square x / y mm | "
        "xi x 0.8: landing, line RMS mm | f x 1.1: landing, line RMS mm | scale 41/42: square mm |",
        "|---|---|---|---|---|---|---|",
    ]
    pooled: list[Measurement] = []
    for p in cal.result.per_image:
        view, image, pose = cal.view(p.image), cal.image(p.image), cal.pose(p.image)
        m = measure_view(cal.camera, view, pose, image, cal.square_m)
        pooled.append(m)
        xi_cam, xi_pose = wrong_xi(cal, p.image)
        x = measure_view(xi_cam, view, xi_pose, image, cal.square_m)
        f_cam = dataclasses.replace(cal.camera, fx=cal.camera.fx * 1.1, fy=cal.camera.fy * 1.1)
        f = measure_view(f_cam, view, fit_view_pose(f_cam, view)[0], image, cal.square_m)
        s = measure_view(cal.camera, view, scaled_pose(pose, WRONG_SCALE), image, cal.square_m)
        lines.append(
            f"| {p.image} | {_rms(m.landing_mm):.2f} / {m.landing_mm.max():.2f} "
            f"({_rms(m.landing_px):.2f}) | {_rms(m.line_mm):.3f} / {np.abs(m.line_mm).max():.2f} "
            f"({_rms(m.line_px):.3f}) | {m.square_x_mm:.2f} / {m.square_y_mm:.2f} | "
            f"{_rms(x.landing_mm):.2f}, {_rms(x.line_mm):.2f} | "
            f"{_rms(f.landing_mm):.2f}, {_rms(f.line_mm):.2f} | {s.square_mm:.2f} |"
        )

    def cat(name: str) -> np.ndarray:
        return np.concatenate([getattr(m, name) for m in pooled])

    lines.append(
        f"| all {len(pooled)} views | {_rms(cat('landing_mm')):.2f} / {cat('landing_mm').max():.2f} "
        f"({_rms(cat('landing_px')):.2f}) | {_rms(cat('line_mm')):.3f} / "
        f"{np.abs(cat('line_mm')).max():.2f} ({_rms(cat('line_px')):.3f}) | "
        f"{np.mean([m.square_x_mm for m in pooled]):.2f} / "
        f"{np.mean([m.square_y_mm for m in pooled]):.2f} | | | |"
    )
    return "\n".join(lines)


def _file_unit_squares(root: Path, spec: BoardSet) -> str:
    """Mean detected square size per view when the Mei set is calibrated in the file's unit."""
    path = root / OCAM / "corners" / "json" / spec.corners
    corners = read_corners(path)
    result = calibrate(corners, "unified", find_image_size(corners), exclude=spec.exclude)
    cal = Calibrated(spec, corners, result, square_m=0.041)
    sizes = [
        measure_view(
            cal.camera, cal.view(p.image), cal.pose(p.image), cal.image(p.image), 0.041
        ).square_mm
        for p in result.per_image
    ]
    return (
        f"{spec.name}: calibration {result.rms_px:.4f} px, squares "
        + ", ".join(f"{s:.2f}" for s in sizes)
        + " mm"
    )


def _figure(cal: Calibrated, image: str, out: Path) -> None:
    """The omni view with the board region, its zoom with the fitted lines mapped back, and the
    rectified board with the detected corners and fitted lines."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from omnideep.io import atomic_write_bytes

    view, grey, pose = cal.view(image), cal.image(image), cal.pose(image)
    m = measure_view(cal.camera, view, pose, grey, cal.square_m)
    rect = m.rectified
    rows, cols = rect.image.shape
    border = torch.cat(
        [
            rect.map_uv[0, :],
            rect.map_uv[:, -1],
            rect.map_uv[-1, :].flip(0),
            rect.map_uv[:, 0].flip(0),
        ]
    ).numpy()
    # Fitted lines: each board row / column line, as plane points, then through the camera.
    ix, iy = board_axes(view)
    segments = []
    for labels in (iy, ix):
        for k in np.unique(labels):
            q = m.detected_m[labels == k]
            c = q.mean(axis=0)
            d = np.linalg.svd(q - c)[2][0]
            s = (q - c) @ d
            t = np.linspace(s.min() - 0.5 * cal.square_m, s.max() + 0.5 * cal.square_m, 50)
            segments.append(c + t[:, None] * d)
    fig, axes = plt.subplots(
        1, 3, figsize=(12.0, 4.2), gridspec_kw={"width_ratios": [1.33, 1.0, cols / rows]}
    )
    ax = axes[0]
    ax.imshow(grey, cmap="gray", vmin=0, vmax=255)
    ax.plot(border[:, 0], border[:, 1], "-", color="orange", lw=1.2)
    ax.set_title(f"{image}: rectified region", fontsize=9)
    ax = axes[1]
    ax.imshow(grey, cmap="gray", vmin=0, vmax=255)
    rot, trans = rect.camera_from_plane
    for seg in segments:
        pts = torch.from_numpy(np.c_[seg, np.zeros(len(seg))]) @ rot.T + trans
        uv = cal.camera.project(pts)[0].numpy()
        ax.plot(uv[:, 0], uv[:, 1], "-", color="cyan", lw=0.8)
    ax.plot(view.image_points[:, 0], view.image_points[:, 1], "+", color="red", ms=5, mew=0.8)
    pad = 10
    ax.set_xlim(border[:, 0].min() - pad, border[:, 0].max() + pad)
    ax.set_ylim(border[:, 1].max() + pad, border[:, 1].min() - pad)
    ax.set_title("omni image: file corners (red),\nfitted lines mapped back (cyan)", fontsize=9)
    ax = axes[2]
    ax.imshow(rect.image, cmap="gray", vmin=0, vmax=255)
    origin = np.asarray(rect.origin)
    for seg in segments:
        cell = (seg - origin) / RESOLUTION_M
        ax.plot(cell[:, 0], cell[:, 1], "-", color="cyan", lw=0.8)
    cell = (m.detected_m - origin) / RESOLUTION_M
    ax.plot(cell[:, 0], cell[:, 1], "o", mfc="none", color="lime", ms=5, mew=1.0)
    ax.set_title(
        f"board plane (1 mm/cell): detected corners, fitted lines\n"
        f"line RMS {_rms(m.line_mm):.2f} mm, squares {m.square_mm:.2f} mm",
        fontsize=9,
    )
    for ax in axes:
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout(rect=(0.0, 0.0, 1.0, 0.97))
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    # An adaptive 256-colour palette keeps the PNG small.
    buf.seek(0)
    small = io.BytesIO()
    Image.open(buf).convert("RGB").quantize(colors=256).save(small, format="PNG", optimize=True)
    atomic_write_bytes(out, small.getvalue())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    default = os.environ.get(
        "OMNIDEEP_REALDATA", str(Path(__file__).resolve().parents[2].parent / "shared" / "realdata")
    )
    parser.add_argument("--realdata", type=Path, default=Path(default))
    parser.add_argument("--figure", type=Path, help="write the VMR figure to this PNG")
    parser.add_argument("--figure-view", default="VMRImage0.jpg")
    args = parser.parse_args()
    if not args.realdata.is_dir():
        parser.error(f"real data folder {args.realdata} is absent")
    for key in sorted(SETS, reverse=True):
        cal = calibrate_set(args.realdata, SETS[key])
        print(_table(cal), end="\n\n")
        if key == "mei":
            # The corner file's own unit (41 mm squares on a 42 mm board), as docs/calibration.md
            # calibrates it: the rectified squares then measure 41 mm.
            spec = dataclasses.replace(SETS[key], name="Mei, board unit from the file (41 mm)")
            print(_file_unit_squares(args.realdata, spec), end="\n\n")
        if args.figure is not None and key == "vmr":
            _figure(cal, args.figure_view, args.figure)
            print(f"wrote {args.figure} ({args.figure.stat().st_size} bytes)")


if __name__ == "__main__":
    main()
