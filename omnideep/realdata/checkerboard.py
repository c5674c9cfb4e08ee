"""Checkerboard straightness and square size through a calibrated omni camera (bird's-eye check).

A view of a planar checkerboard is warped onto the board's plane (:func:`rectify`:
:func:`~omnideep.geometry.birdseye.plane_grid` + :func:`~omnideep.geometry.sampling.remap`, 1 mm
per cell, at the view's calibrated pose) and measured (:func:`measure_view`):

(a) *landing*: the corner file's corners, mapped from the omni image onto the board plane
    (:func:`~omnideep.geometry.birdseye.plane_points_of_pixels`), against the board's grid (mm);
(b) *detection*: ``cv2.findChessboardCornersSB`` finds the corners in the rectified image
    independently of the corner file; a total-least-squares line through each board row and
    column gives the straightness residuals (mm), neighbouring corners the square size.

Used by ``omnideep eval-real ocamcalib`` and by tests/geometry/test_checkerboard_realdata.py.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import torch

from omnideep.geometry.birdseye import plane_cell_of_points, plane_grid, plane_points_of_pixels
from omnideep.geometry.calibration import (
    CalibrationResult,
    CornerSet,
    CornerView,
    calibrate,
    find_image_size,
    read_corners,
    rotation_matrix,
)
from omnideep.geometry.sampling import remap

__all__ = [
    "RESOLUTION_M",
    "MARGIN_SQUARES",
    "MATCH_SQUARES",
    "BoardCalibration",
    "Rectified",
    "Measurement",
    "calibrate_board",
    "rms",
    "pose_transform",
    "board_axes",
    "rectify",
    "px_per_mm",
    "detect_corners",
    "line_residuals",
    "square_sizes",
    "measure_view",
]

#: Metres per cell of the rectified board view.
RESOLUTION_M = 1e-3
#: Margin of the rectified view around the corner grid, in squares. It is wide enough that the
#: detector sees the squares around the outermost corners.
MARGIN_SQUARES = 1.5
#: Detected corners must lie within this fraction of a square of the expected ones on average.
MATCH_SQUARES = 0.3


@dataclass(frozen=True, eq=False)
class BoardCalibration:
    """A real image set calibrated from its corner file with the true board unit."""

    corners: CornerSet
    result: CalibrationResult
    square_m: float

    @property
    def camera(self):
        return self.result.camera

    def view(self, image: str) -> CornerView:
        return next(v for v in self.corners.views if v.image == image)

    def pose(self, image: str) -> np.ndarray:
        """The calibrated ``(6,)`` board-to-camera pose (rotation vector, translation in m)."""
        p = next(p for p in self.result.per_image if p.image == image)
        return np.r_[p.rotation_vector, p.translation_m]


def calibrate_board(
    corners_path: str | Path,
    boards_path: str | Path,
    board: str,
    *,
    model: str = "unified",
    exclude: Sequence[str] = (),
) -> BoardCalibration:
    """Read a set's corners with the true board unit and calibrate ``model`` on them.

    The board unit is the true square size of ``board`` in ``boards_path`` (``calib/boards.json``)
    over the corner file's ``dX`` (Mei's ``imgParaPts.json`` states 41 for its 42 mm squares).

    Raises:
        FileNotFoundError: a file is absent or the image size is unknown (no MANIFEST.tsv).
        ValueError: views with different ``dX``, or an unknown board.
    """
    corners_path, boards_path = Path(corners_path), Path(boards_path)
    for p in (corners_path, boards_path):
        if not p.is_file():
            raise FileNotFoundError(f"real data file {p} is absent")
    boards = json.loads(boards_path.read_text())
    if board not in boards:
        raise ValueError(
            f"{boards_path}: no board {board!r} (has {sorted(k for k in boards if not k.startswith('_'))})"
        )
    square_m = float(boards[board]["square_mm"]) * 1e-3
    steps = {float(s["dX"]) for s in json.loads(corners_path.read_text())["sets"]}
    if len(steps) != 1:
        raise ValueError(f"{corners_path}: views give different square sizes dX {sorted(steps)}")
    corners = read_corners(corners_path, board_unit_m=square_m / steps.pop())
    size = find_image_size(corners)
    if size is None:
        raise FileNotFoundError(f"image size of {corners_path} unknown (no MANIFEST.tsv)")
    result = calibrate(corners, model, size, exclude=exclude)
    return BoardCalibration(corners, result, square_m)


@dataclass(frozen=True, eq=False)
class Rectified:
    """A view warped onto its board plane."""

    image: np.ndarray  # (rows, cols) float64 grey levels
    map_uv: torch.Tensor  # (rows, cols, 2) omni pixels sampled
    origin: tuple[float, float]  # board-plane point (m) at the centre of cell (0, 0)
    camera_from_plane: tuple[torch.Tensor, torch.Tensor]


@dataclass(frozen=True, eq=False)
class Measurement:
    """Straightness figures of one view.

    Attributes:
        landing_mm: ``(N,)`` distances from each file corner's landing point to its grid point.
        landing_px: the same converted to omni pixels with the local scale.
        line_mm: ``(M,)`` signed distances of detected corners to their row and column lines.
        line_px: the same converted to omni pixels.
        square_x_mm, square_y_mm: mean detected square size along the board's x and y.
        detected_m: ``(N, 2)`` detected corners on the board plane, metres, in file order.
        rectified: the rectified view.
    """

    landing_mm: np.ndarray
    landing_px: np.ndarray
    line_mm: np.ndarray
    line_px: np.ndarray
    square_x_mm: float
    square_y_mm: float
    detected_m: np.ndarray
    rectified: Rectified

    @property
    def square_mm(self) -> float:
        return 0.5 * (self.square_x_mm + self.square_y_mm)


def rms(x: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(x))))


def pose_transform(pose: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """``(R, t)`` of a ``(6,)`` calibration pose, for ``camera_from_plane``."""
    pose = torch.as_tensor(np.asarray(pose, dtype=np.float64))
    return rotation_matrix(pose[:3]), pose[3:]


def board_axes(view: CornerView) -> tuple[np.ndarray, np.ndarray]:
    """Column and row index ``(N,)`` of each corner in the board grid (board x and y)."""
    xy = np.round(view.board_points_m[:, :2], 9)
    xs, ys = np.unique(xy[:, 0]), np.unique(xy[:, 1])
    ix, iy = np.searchsorted(xs, xy[:, 0]), np.searchsorted(ys, xy[:, 1])
    if len(xs) * len(ys) != view.n_points or len(set(zip(ix, iy, strict=True))) != view.n_points:
        raise ValueError(f"{view.image}: board points are not a full {len(xs)} x {len(ys)} grid")
    return ix, iy


def rectify(
    camera, view: CornerView, pose: np.ndarray, image: np.ndarray, square_m: float
) -> Rectified:
    """Warp ``image`` onto the board plane at ``pose``: 1 mm per cell over the grid plus a margin."""
    rt = pose_transform(pose)
    board = view.board_points_m[:, :2]
    lo = board.min(0) - MARGIN_SQUARES * square_m
    hi = board.max(0) + MARGIN_SQUARES * square_m
    cols, rows = (np.round((hi - lo) / RESOLUTION_M).astype(int) + 1).tolist()
    origin = (float(lo[0]), float(lo[1]))
    map_uv, valid = plane_grid(
        camera, camera_from_plane=rt, size=(rows, cols), resolution=RESOLUTION_M, origin=origin
    )
    src = torch.from_numpy(image)[None, None]
    out = remap(src, map_uv, valid)[0, 0].numpy()
    return Rectified(out, map_uv, origin, rt)


def px_per_mm(camera, rt: tuple[torch.Tensor, torch.Tensor], board_m: np.ndarray) -> np.ndarray:
    """Local scale ``(N,)`` of the board-to-omni map at board points: omni pixels per mm.

    ``sqrt(|det J|)`` of the Jacobian of ``board (x, y) -> omni (u, v)`` (central differences).
    """
    rot, trans = rt
    eps = 1e-5  # metres
    pts = torch.from_numpy(board_m)

    def proj(p: torch.Tensor) -> np.ndarray:
        return camera.project(p @ rot.T + trans)[0].numpy()

    dx = torch.tensor([eps, 0.0, 0.0], dtype=torch.float64)
    dy = torch.tensor([0.0, eps, 0.0], dtype=torch.float64)
    jx = (proj(pts + dx) - proj(pts - dx)) / (2 * eps)
    jy = (proj(pts + dy) - proj(pts - dy)) / (2 * eps)
    det = jx[:, 0] * jy[:, 1] - jx[:, 1] * jy[:, 0]
    return np.sqrt(np.abs(det)) * 1e-3


def detect_corners(rect: Rectified, view: CornerView, square_m: float) -> np.ndarray:
    """Corners found by ``findChessboardCornersSB`` in the rectified view, in file order.

    The detector knows only the grid size. It returns the corners row by row, starting at any
    of the four grid corners. The start is chosen by matching to the expected corners (the
    labelling with the least squared distance). The matched corners must then lie within
    ``MATCH_SQUARES`` of a square of the expected ones on average, so that a grid shifted by a
    square would fail.

    Returns:
        ``(N, 2)`` board-plane positions in metres.
    """
    ix, iy = board_axes(view)
    grey = np.clip(np.rint(rect.image), 0, 255).astype(np.uint8)
    cols, rows = int(ix.max()) + 1, int(iy.max()) + 1
    flags = cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY
    found, cells = cv2.findChessboardCornersSB(grey, (cols, rows), flags=flags)
    if not found:
        raise ValueError(
            f"{view.image}: no {cols} x {rows} checkerboard found in the rectified view"
        )
    grid = cells.reshape(rows, cols, 2).astype(np.float64)
    expected = plane_cell_of_points(
        torch.from_numpy(view.board_points_m), resolution=RESOLUTION_M, origin=rect.origin
    ).numpy()
    labellings = [grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]]
    candidates = [g[iy, ix] for g in labellings]
    errors = [float(np.square(c - expected).sum()) for c in candidates]
    detected = candidates[int(np.argmin(errors))]
    mean = float(np.linalg.norm(detected - expected, axis=1).mean()) * RESOLUTION_M
    if mean >= MATCH_SQUARES * square_m:
        raise ValueError(
            f"{view.image}: detected corners are {mean * 1e3:.1f} mm from the expected ones on average"
        )
    return detected * RESOLUTION_M + np.asarray(rect.origin)


def line_residuals(points_m: np.ndarray, view: CornerView) -> tuple[np.ndarray, np.ndarray]:
    """Signed distances (m) of points to the TLS line of their board row, then of their column.

    Returns:
        ``residuals (2 N,)`` and ``index (2 N,)``: the corner each residual belongs to.
    """
    ix, iy = board_axes(view)
    residuals, index = [], []
    for labels in (iy, ix):
        for k in np.unique(labels):
            members = np.flatnonzero(labels == k)
            q = points_m[members]
            centred = q - q.mean(axis=0)
            normal = np.linalg.svd(centred)[2][1]  # direction of least spread
            residuals.append(centred @ normal)
            index.append(members)
    return np.concatenate(residuals), np.concatenate(index)


def square_sizes(points_m: np.ndarray, view: CornerView) -> tuple[float, float]:
    """Mean distance (m) between neighbouring corners along the board's x and along its y."""
    ix, iy = board_axes(view)
    grid = np.empty((iy.max() + 1, ix.max() + 1, 2))
    grid[iy, ix] = points_m
    along_x = np.linalg.norm(np.diff(grid, axis=1), axis=-1)
    along_y = np.linalg.norm(np.diff(grid, axis=0), axis=-1)
    return float(along_x.mean()), float(along_y.mean())


def measure_view(
    camera, view: CornerView, pose: np.ndarray, image: np.ndarray, square_m: float
) -> Measurement:
    """Rectify a view at ``pose`` and measure (a) the landing and (b) the detected lines and squares."""
    rect = rectify(camera, view, pose, image, square_m)
    rt = rect.camera_from_plane
    scale = px_per_mm(camera, rt, view.board_points_m)
    # (a) the file's corners mapped onto the plane, against the board's grid
    landed, ok = plane_points_of_pixels(
        camera, torch.from_numpy(view.image_points), camera_from_plane=rt
    )
    if not bool(ok.all()):
        raise ValueError(f"{view.image}: a corner's ray misses the board plane")
    landing = np.linalg.norm(landed[:, :2].numpy() - view.board_points_m[:, :2], axis=1) * 1e3
    # (b) corners detected in the rectified view: rows, columns and square size
    detected = detect_corners(rect, view, square_m)
    lines, owner = line_residuals(detected, view)
    sx, sy = square_sizes(detected, view)
    return Measurement(
        landing_mm=landing,
        landing_px=landing * scale,
        line_mm=lines * 1e3,
        line_px=lines * 1e3 * scale[owner],
        square_x_mm=sx * 1e3,
        square_y_mm=sy * 1e3,
        detected_m=detected,
        rectified=rect,
    )
