"""Calibration of a catadioptric camera from checkerboard corners (unified and Scaramuzza models).

Input: corner files in the Mei-toolbox ``gridInfo`` layout converted to JSON (see
``../shared/realdata/ocamcalib-omni/README.md``): a list ``sets`` of views, each with its
``image`` name, ``image_points_uv_1based`` ``(N, 2)`` as MATLAB 1-based ``[column, row]`` and
``board_points_xyz`` ``(N, 3)`` on the planar board (``z = 0``) in the file's length unit.
:func:`read_corners` turns them into :class:`CornerView` records with 0-based pixel centres
``(u, v)`` (docs/CONVENTIONS.md) and board points in metres.

Both calibrations follow the same named steps (formulas and departures from the papers in
``docs/calibration.md``):

1. **linear initialisation** of the intrinsics and of every view's pose:

   * unified model (Mei & Rives 2007): ``xi = 1``, principal point at the image centre,
     generalised focal length ``gamma`` from the board lines (:func:`gamma_from_lines`), then
     each view's pose from its lifted rays by a linear DLT (:func:`pose_from_rays`);
   * Scaramuzza model (Scaramuzza, Martinelli & Siegwart 2006): centre at the image centre,
     no affine distortion, each view's extrinsics up to the third rotation column and ``t3``
     from a homogeneous linear system, then the polynomial and every ``t3`` by linear least
     squares over all views (:func:`scaramuzza_linear`);

2. **non-linear least squares** of the pixel reprojection error over all used views jointly
   (intrinsics and per-view poses) with :func:`scipy.optimize.least_squares` and an exact
   Jacobian from ``torch.func.jacfwd`` through the camera model's own projection code
   (:func:`omnideep.geometry.catadioptric.unified_project`; for the Scaramuzza model the
   polynomial root ``rho(theta)`` by one Newton step from the numerical root, whose
   derivative is the implicit-function derivative);

3. **per-view error report** and, optionally, **automatic outlier-view rejection**
   (drop the worst view while its RMS exceeds ``outlier_factor`` times the median view RMS,
   refit, repeat). By default every view is kept; views above the threshold are only flagged.
"""

from __future__ import annotations

import json
import math
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from omnideep.geometry.catadioptric import UnifiedCamera, unified_project
from omnideep.geometry.scaramuzza import ScaramuzzaCamera
from omnideep.io import atomic_write_text

__all__ = [
    "MODELS",
    "CornerView",
    "CornerSet",
    "read_corners",
    "find_image_size",
    "locate_image",
    "rotation_matrix",
    "pose_from_rays",
    "gamma_from_lines",
    "scaramuzza_linear",
    "ViewResult",
    "Exclusion",
    "CalibrationResult",
    "calibrate_unified",
    "calibrate_scaramuzza",
    "calibrate",
    "fit_view_pose",
    "reproject",
    "resolve_view_names",
]

#: The camera models :func:`calibrate` can fit (the ``model`` field of the camera JSON).
MODELS = ("unified", "scaramuzza")

#: Fewest corners a view must have (a pose has 6 unknowns; 2 equations per corner).
MIN_POINTS_PER_VIEW = 6
#: Fewest views a calibration keeps (automatic rejection never goes below it).
MIN_VIEWS = 3
#: Default factor over the median view RMS above which a view is flagged as an outlier.
DEFAULT_OUTLIER_FACTOR = 2.0
#: Length in metres of one unit of ``board_points_xyz`` (the OCamCalib / Mei sets use mm).
DEFAULT_BOARD_UNIT_M = 1e-3
#: Default degree of the Scaramuzza polynomial ``f(rho)`` (OCamCalib's default, a1 = 0).
DEFAULT_SCARAMUZZA_DEGREE = 4
#: Largest error in pixels allowed for the Scaramuzza inverse polynomial over the corners' range.
INVPOL_TOLERANCE_PX = 0.01


# --------------------------------------------------------------------------- corner files


@dataclass(frozen=True, eq=False)
class CornerView:
    """The checkerboard corners found in one image.

    Attributes:
        image: image file name, as given in the corner file.
        image_points: ``(N, 2)`` float64 pixel coordinates ``(u, v)`` (column, row) with
            ``(0, 0)`` at the centre of the top-left pixel.
        board_points_m: ``(N, 3)`` float64 board-frame coordinates in metres, ``z = 0``.
    """

    image: str
    image_points: np.ndarray
    board_points_m: np.ndarray

    def __post_init__(self) -> None:
        ip = np.asarray(self.image_points, dtype=np.float64)
        bp = np.asarray(self.board_points_m, dtype=np.float64)
        if ip.ndim != 2 or ip.shape[1] != 2:
            raise ValueError(f"{self.image}: image_points must have shape (N, 2), got {ip.shape}")
        if bp.ndim != 2 or bp.shape[1] != 3:
            raise ValueError(f"{self.image}: board_points_m must have shape (N, 3), got {bp.shape}")
        if ip.shape[0] != bp.shape[0]:
            raise ValueError(
                f"{self.image}: {ip.shape[0]} image points but {bp.shape[0]} board points"
            )
        object.__setattr__(self, "image_points", ip)
        object.__setattr__(self, "board_points_m", bp)

    @property
    def n_points(self) -> int:
        return int(self.image_points.shape[0])


@dataclass(frozen=True, eq=False)
class CornerSet:
    """All views of a corner file.

    Attributes:
        path: the corner file.
        views: its views, in file order.
        board_unit_m: metres per unit of the file's ``board_points_xyz``.
    """

    path: Path
    views: tuple[CornerView, ...]
    board_unit_m: float

    @property
    def names(self) -> list[str]:
        return [v.image for v in self.views]


def _as_matrix(value: Any, cols: int, where: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{where} must be an (N, {cols}) array of numbers ({e})") from e
    if arr.ndim != 2 or arr.shape[1] != cols:
        raise ValueError(f"{where} must have shape (N, {cols}), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{where} has non-finite values")
    return arr


def read_corners(path: str | Path, *, board_unit_m: float = DEFAULT_BOARD_UNIT_M) -> CornerSet:
    """Read a corner JSON file into typed views.

    Args:
        path: JSON file with a ``sets`` list; each set has ``image`` (str),
            ``image_points_uv_1based`` ``(N, 2)`` (MATLAB 1-based ``[column, row]``) and
            ``board_points_xyz`` ``(N, 3)`` (planar board, ``z = 0``, in the file's unit).
        board_unit_m: metres per unit of ``board_points_xyz`` (default ``1e-3``: millimetres,
            as in the OCamCalib and Mei sets whose squares are 30-42 mm).

    Returns:
        A :class:`CornerSet` with 0-based ``(u, v)`` pixel centres and board points in metres.

    Raises:
        ValueError: naming the file, the set and the field that is missing or malformed.
    """
    path = Path(path)
    if not board_unit_m > 0:
        raise ValueError(f"board_unit_m must be > 0, got {board_unit_m}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if not isinstance(data, dict) or "sets" not in data:
        raise ValueError(f"{path}: missing field 'sets' (a list of views)")
    sets = data["sets"]
    if not isinstance(sets, list) or not sets:
        raise ValueError(f"{path}: field 'sets' must be a non-empty list")
    views: list[CornerView] = []
    seen: set[str] = set()
    for i, s in enumerate(sets):
        where = f"{path}: sets[{i}]"
        if not isinstance(s, dict):
            raise ValueError(f"{where} must be an object")
        for name in ("image", "image_points_uv_1based", "board_points_xyz"):
            if name not in s:
                raise ValueError(f"{where}: missing field {name!r}")
        image = s["image"]
        if not isinstance(image, str) or not image:
            raise ValueError(f"{where}: field 'image' must be a non-empty string")
        where = f"{path}: sets[{i}] ({image})"
        if image in seen:
            raise ValueError(f"{where}: image listed twice")
        seen.add(image)
        uv1 = _as_matrix(s["image_points_uv_1based"], 2, f"{where}: field 'image_points_uv_1based'")
        xyz = _as_matrix(s["board_points_xyz"], 3, f"{where}: field 'board_points_xyz'")
        if uv1.shape[0] != xyz.shape[0]:
            raise ValueError(
                f"{where}: 'image_points_uv_1based' has {uv1.shape[0]} rows but "
                f"'board_points_xyz' has {xyz.shape[0]}"
            )
        if uv1.shape[0] < MIN_POINTS_PER_VIEW:
            raise ValueError(f"{where}: needs >= {MIN_POINTS_PER_VIEW} corners, got {uv1.shape[0]}")
        span = float(np.ptp(xyz[:, :2], axis=0).max())
        if np.abs(xyz[:, 2]).max() > 1e-9 * max(span, 1.0):
            raise ValueError(f"{where}: field 'board_points_xyz' must be planar with z = 0")
        views.append(CornerView(image, uv1 - 1.0, xyz * board_unit_m))
    return CornerSet(path, tuple(views), board_unit_m)


def _manifest_rows(folder: Path) -> dict[str, tuple[Path, tuple[int, int] | None]]:
    """``MANIFEST.tsv`` of ``folder`` as {file name: (path, (width, height) or None)}."""
    manifest = folder / "MANIFEST.tsv"
    rows: dict[str, tuple[Path, tuple[int, int] | None]] = {}
    if not manifest.is_file():
        return rows
    for line in manifest.read_text().splitlines()[1:]:
        cols = line.split("\t")
        if len(cols) < 3:
            continue
        size: tuple[int, int] | None = None
        token = cols[2].split(" ")[0]
        if "x" in token:
            w, _, h = token.partition("x")
            if w.isdigit() and h.isdigit():
                size = (int(w), int(h))
        rows[Path(cols[0]).name] = (folder / cols[0], size)
    return rows


def locate_image(
    corners_path: str | Path, image: str, image_dirs: Iterable[str | Path] = ()
) -> Path | None:
    """Find the image file a corner file names.

    Looks in ``image_dirs``, next to the corner file, then in the ``MANIFEST.tsv`` of the corner
    file's folder or of up to three folders above it (the layout of the shared real data).
    Returns ``None`` where it is not found.
    """
    corners_path = Path(corners_path)
    for d in [*map(Path, image_dirs), corners_path.parent]:
        if (d / image).is_file():
            return d / image
    for folder in [corners_path.parent, *list(corners_path.parents)[1:4]]:
        row = _manifest_rows(folder).get(image)
        if row is not None and row[0].is_file():
            return row[0]
    return None


def find_image_size(
    corners: CornerSet, image_dirs: Iterable[str | Path] = ()
) -> tuple[int, int] | None:
    """The ``(width, height)`` in pixels shared by the images of ``corners``, or ``None``.

    Read from a ``MANIFEST.tsv`` (columns ``path, bytes, image_size_mode, sha256``) in the
    corner file's folder or up to three folders above it, else from the image files' headers.

    Raises:
        ValueError: if the images have different sizes.
    """
    from PIL import Image

    image_dirs = list(image_dirs)
    manifests = [_manifest_rows(f) for f in [corners.path.parent, *list(corners.path.parents)[1:4]]]
    sizes: dict[str, tuple[int, int]] = {}
    for name in corners.names:
        size = next((m[name][1] for m in manifests if name in m and m[name][1]), None)
        if size is None:
            p = locate_image(corners.path, name, image_dirs)
            if p is not None:
                with Image.open(p) as im:
                    size = (int(im.width), int(im.height))
        if size is not None:
            sizes[name] = size
    if not sizes:
        return None
    distinct = sorted(set(sizes.values()))
    if len(distinct) > 1:
        raise ValueError(f"{corners.path}: images have different sizes {distinct}")
    return distinct[0]


# --------------------------------------------------------------------------- poses


def rotation_matrix(rvec: torch.Tensor) -> torch.Tensor:
    """Rotation matrices ``(..., 3, 3)`` from rotation vectors ``(..., 3)`` (radians; Rodrigues).

    Differentiable everywhere, including at the zero rotation (series expansion there).
    """
    if rvec.shape[-1] != 3:
        raise ValueError(f"rvec must have shape (..., 3), got {tuple(rvec.shape)}")
    theta2 = (rvec * rvec).sum(-1)
    small = theta2 < 1e-8
    safe2 = torch.where(small, torch.ones_like(theta2), theta2)
    theta = torch.sqrt(safe2)
    a = torch.where(small, 1.0 - theta2 / 6.0, torch.sin(theta) / theta)
    b = torch.where(small, 0.5 - theta2 / 24.0, (1.0 - torch.cos(theta)) / safe2)
    x, y, z = rvec.unbind(-1)
    zero = torch.zeros_like(x)
    k = torch.stack([zero, -z, y, z, zero, -x, -y, x, zero], dim=-1).reshape(*rvec.shape[:-1], 3, 3)
    eye = torch.eye(3, dtype=rvec.dtype, device=rvec.device).expand_as(k)
    return eye + a[..., None, None] * k + b[..., None, None] * (k @ k)


def _nearest_rotation(m: np.ndarray) -> np.ndarray:
    u, _, vt = np.linalg.svd(m)
    return u @ np.diag([1.0, 1.0, np.sign(np.linalg.det(u @ vt))]) @ vt


def _board_normalisation(board: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
    """Centroid ``(2,)``, scale ``sigma`` and normalised board ``(N, 2)`` (RMS radius 1)."""
    xy = board[:, :2]
    c = xy.mean(0)
    sigma = float(np.sqrt(((xy - c) ** 2).sum(1).mean()))
    return c, sigma, (xy - c) / sigma


def pose_from_rays(rays: np.ndarray, board_points: np.ndarray) -> np.ndarray:
    """A planar board's pose from the camera rays of its corners (linear DLT, any central camera).

    Solves ``ray_i x (r1 X_i + r2 Y_i + t) = 0`` for ``(r1, r2, t)`` up to scale (SVD), fixes
    the scale by ``|r1| = |r2| = 1`` and the sign by putting the board in front of the rays,
    then takes the nearest rotation.

    Args:
        rays: ``(N, 3)`` rays in the camera frame (need not be unit).
        board_points: ``(N, 3)`` board points, ``z = 0`` (any length unit).

    Returns:
        ``(6,)`` pose: rotation vector (radians) then translation (board units), mapping board
        points into the camera frame: ``X_cam = R X_board + t``.
    """
    rays = np.asarray(rays, dtype=np.float64)
    board_points = np.asarray(board_points, dtype=np.float64)
    if rays.ndim != 2 or rays.shape[1] != 3 or board_points.shape != rays.shape:
        raise ValueError(
            f"rays and board_points must both have shape (N, 3), got {rays.shape}, {board_points.shape}"
        )
    rays = rays / np.linalg.norm(rays, axis=1, keepdims=True)
    c, sigma, xy = _board_normalisation(board_points)
    n = rays.shape[0]
    basis = np.zeros((n, 3, 9))
    eye = np.eye(3)
    basis[:, :, 0:3] = xy[:, 0, None, None] * eye
    basis[:, :, 3:6] = xy[:, 1, None, None] * eye
    basis[:, :, 6:9] = eye
    sx = np.zeros((n, 3, 3))
    sx[:, 0, 1], sx[:, 0, 2], sx[:, 1, 2] = -rays[:, 2], rays[:, 1], -rays[:, 0]
    sx = sx - sx.transpose(0, 2, 1)
    a = (sx @ basis).reshape(3 * n, 9)
    h = np.linalg.svd(a)[2][-1]
    h1, h2, h3 = h[0:3], h[3:6], h[6:9]
    in_front = (rays * (xy[:, :1] * h1 + xy[:, 1:] * h2 + h3)).sum(1).mean()
    if in_front < 0:
        h1, h2, h3 = -h1, -h2, -h3
    k_sigma = 0.5 * (np.linalg.norm(h1) + np.linalg.norm(h2))
    r1, r2 = h1 / k_sigma, h2 / k_sigma
    rot = _nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=1))
    t = h3 * sigma / k_sigma - c[0] * rot[:, 0] - c[1] * rot[:, 1]
    return np.concatenate([Rotation.from_matrix(rot).as_rotvec(), t])


def _board_lines(board_points: np.ndarray, min_points: int = 4) -> list[np.ndarray]:
    """Index arrays of the corners on each board row and column (same ``y`` or same ``x``)."""
    span = float(np.ptp(board_points[:, :2], axis=0).max())
    lines = []
    for axis in (0, 1):
        keys = np.round(board_points[:, axis] / (1e-6 * span)).astype(np.int64)
        for k in np.unique(keys):
            idx = np.nonzero(keys == k)[0]
            if idx.size >= min_points:
                lines.append(idx)
    return lines


def gamma_from_lines(
    views: Sequence[CornerView], cx: float, cy: float, *, scale: float | None = None
) -> float:
    """Generalised focal length ``gamma`` of a paraboloid (``xi = 1``) from board lines.

    With ``xi = 1`` and no distortion a centred pixel ``(u', v')`` lifts to the ray
    ``(u', v', gamma / 2 - rho^2 / (2 gamma))``, ``rho^2 = u'^2 + v'^2``. The corners of a
    board line lie on a plane through the viewpoint with normal ``n``, so
    ``n1 u' + n2 v' + a - b rho^2 = 0`` with ``a = n3 gamma / 2`` and ``b = n3 / (2 gamma)``:
    the null vector of ``[u', v', 1, -rho^2]`` over the line gives ``gamma^2 = a / b``
    (Mei & Rives 2007, section III-B). The median over every line with ``a / b > 0`` is returned.

    Args:
        views: the views; their board rows and columns with >= 4 corners are used.
        cx, cy: principal point in pixels.
        scale: pixel normalisation for conditioning (default: the largest corner radius).

    Raises:
        ValueError: if no line gives a positive ``gamma^2`` (e.g. all lines are radial).
    """
    if scale is None:
        scale = max(
            float(np.hypot(v.image_points[:, 0] - cx, v.image_points[:, 1] - cy).max())
            for v in views
        )
    estimates = []
    for view in views:
        du = (view.image_points[:, 0] - cx) / scale
        dv = (view.image_points[:, 1] - cy) / scale
        for idx in _board_lines(view.board_points_m):
            m = np.stack([du[idx], dv[idx], np.ones(idx.size), -(du[idx] ** 2 + dv[idx] ** 2)], 1)
            sv, vt = np.linalg.svd(m)[1:]
            c = vt[-1]
            # A radial line (through the centre) has n3 = 0: a = b = 0, no information.
            if abs(c[2]) < 1e-6 or abs(c[3]) < 1e-6 or sv[-1] > 0.1 * sv[-2]:
                continue
            ratio = c[2] / c[3]
            if ratio > 0:
                estimates.append(math.sqrt(ratio) * scale)
    if not estimates:
        raise ValueError("gamma_from_lines: no board line gave a positive gamma^2")
    return float(np.median(estimates))


# --------------------------------------------------------------------------- models


@dataclass(frozen=True)
class _Model:
    """What the generic refinement needs from a camera model.

    ``project(intrinsics (K,), points (M, 3), constants) -> pixels (M, 2)`` must be
    differentiable in ``intrinsics`` and ``points``; ``prepare(intrinsics, points)`` computes,
    without gradients, the constants ``project`` needs (Scaramuzza: the polynomial roots).
    """

    name: str
    project: Callable[[torch.Tensor, torch.Tensor, Any], torch.Tensor]
    prepare: Callable[[np.ndarray, np.ndarray], Any]


def _unified_project(intr: torch.Tensor, points: torch.Tensor, _: Any) -> torch.Tensor:
    xi, fx, fy, cx, cy, k1, k2 = intr.unbind(-1)
    return unified_project(points, xi, fx, fy, cx, cy, k1, k2)[0]


_UNIFIED = _Model(name="unified", project=_unified_project, prepare=lambda intr, points: None)


def _unified_camera(intr: np.ndarray, size: tuple[int, int]) -> UnifiedCamera:
    xi, fx, fy, cx, cy, k1, k2 = (float(x) for x in intr)
    return UnifiedCamera(
        xi=xi, fx=fx, fy=fy, cx=cx, cy=cy, width=size[0], height=size[1], k1=k1, k2=k2
    )


# Scaramuzza intrinsics vector: [cx, cy, c, d, beta_0, beta_2, ..., beta_N] where, in
# omnideep's frame, a pixel's ray is (x_hat, y_hat, g(rho)) with g(rho) = -f(rho) =
# s * sum_i beta_i (rho / s)^i (beta_1 = 0) and s a fixed pixel scale for conditioning.
#
# Gauge: OCamCalib's affine A = [[c, d], [e, 1]] has one redundant degree of freedom. Rotating
# the ideal image plane by R(alpha) rotates every ray about the optical axis, which the board
# poses absorb exactly, and a scale of A is absorbed by the polynomial (f'(u) = f(k u) / k keeps
# a1 = 0). Any A is A' R(alpha) k with A' symmetric (polar decomposition), so the fit uses
# e = d (a symmetric stretch, (2, 2) entry 1): the same set of cameras, no flat direction.
_SCARAMUZZA_K0 = 4  # index of beta_0 in the intrinsics vector


def _beta_full(beta: Sequence[Any]) -> list[Any]:
    """``[beta_0, beta_2, ..., beta_N]`` -> ``[beta_0, 0, beta_2, ..., beta_N]``."""
    return [beta[0], 0.0 * beta[0], *beta[1:]]


def _poly(coeffs: Sequence[Any], q: Any) -> Any:
    out = coeffs[-1] + 0.0 * q
    for ci in coeffs[-2::-1]:
        out = out * q + ci
    return out


def _dpoly(coeffs: Sequence[Any], q: Any) -> Any:
    return _poly([i * c for i, c in enumerate(coeffs)][1:], q)


def _scaramuzza_roots(beta: np.ndarray, slope: np.ndarray, q_max: float = 2.0) -> np.ndarray:
    """Smallest ``q > 0`` with ``g(q) = slope * q`` (``g = sum beta_i q^i``, ``beta_1 = 0``)."""
    coeffs = _beta_full(list(beta))
    grid = np.linspace(0.0, q_max, 801)
    f = _poly(coeffs, grid[None, :]) - slope[:, None] * grid[None, :]
    sign_change = (f[:, :-1] > 0) & (f[:, 1:] <= 0)
    has = sign_change.any(1)
    first = np.where(has, sign_change.argmax(1), np.abs(f).argmin(1).clip(max=len(grid) - 2))
    lo, hi = grid[first], grid[first + 1]
    q = 0.5 * (lo + hi)
    for _ in range(60):  # safeguarded Newton inside the bracket
        fq = _poly(coeffs, q) - slope * q
        dq = _dpoly(coeffs, q) - slope
        pos = fq > 0
        lo, hi = np.where(pos & has, q, lo), np.where(~pos & has, q, hi)
        step = np.where(np.abs(dq) > 1e-300, fq / np.where(dq == 0, 1.0, dq), 0.0)
        new = q - step
        bad = has & ((new <= lo) | (new >= hi))
        q = np.where(bad, 0.5 * (lo + hi), new)
        if np.all(np.abs(step) < 1e-15):
            break
    return q


def _scaramuzza_model(scale: float) -> _Model:
    def slope_of(points: Any) -> tuple[Any, Any]:
        x, y, z = points[..., 0], points[..., 1], points[..., 2]
        r = (x * x + y * y).sqrt() if isinstance(x, torch.Tensor) else np.sqrt(x * x + y * y)
        r = r.clamp_min(1e-12) if isinstance(r, torch.Tensor) else np.maximum(r, 1e-12)
        return z / r, r

    def prepare(intr: np.ndarray, points: np.ndarray) -> torch.Tensor:
        slope, _ = slope_of(points)
        return torch.from_numpy(_scaramuzza_roots(intr[_SCARAMUZZA_K0:], slope))

    def project(intr: torch.Tensor, points: torch.Tensor, q0: torch.Tensor) -> torch.Tensor:
        cx, cy, c, d = intr[0], intr[1], intr[2], intr[3]
        e = d  # the symmetric gauge (see above)
        coeffs = _beta_full(list(intr[_SCARAMUZZA_K0:].unbind(0)))
        slope, r = slope_of(points)
        # One Newton step from the exact root q0: its value is the root, its derivative the
        # implicit-function derivative of the root in the parameters and the point.
        q = q0 - (_poly(coeffs, q0) - slope * q0) / (_dpoly(coeffs, q0) - slope)
        rho = scale * q
        xp = points[..., 1] / r * rho  # OCamCalib x (along rows)
        yp = points[..., 0] / r * rho  # OCamCalib y (along columns)
        row = c * xp + d * yp + cy
        col = e * xp + yp + cx
        return torch.stack([col, row], dim=-1)

    return _Model("scaramuzza", project, prepare)


def _scaramuzza_camera(
    intr: np.ndarray, size: tuple[int, int], scale: float, rho_fit: float
) -> tuple[ScaramuzzaCamera, float]:
    """The OCamCalib camera of an intrinsics vector, with ``invpol`` fitted over ``[0, rho_fit]``,
    and the inverse polynomial's largest error there, pixels."""
    cx, cy, c, d = (float(x) for x in intr[:_SCARAMUZZA_K0])
    e = d
    beta = _beta_full([float(b) for b in intr[_SCARAMUZZA_K0:]])
    ss = tuple(0.0 - b * scale ** (1 - i) for i, b in enumerate(beta))  # f = -g, rho in pixels
    cam = ScaramuzzaCamera(
        ss=ss, invpol=(), cx=cx, cy=cy, width=size[0], height=size[1], c=c, d=d, e=e
    )
    # Smallest inverse-polynomial degree that inverts f within INVPOL_TOLERANCE_PX.
    rho = np.linspace(0.0, rho_fit, 2001)
    theta = np.arctan2(np.polynomial.polynomial.polyval(rho, ss), rho)
    best, best_err = cam, math.inf
    for degree in range(6, 21):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", np.exceptions.RankWarning)
            fitted = cam.fit_inverse(degree=degree, rho_max=rho_fit)
        err = float(np.abs(np.polynomial.polynomial.polyval(theta, fitted.invpol) - rho).max())
        if err < best_err:
            best, best_err = fitted, err
        if err < INVPOL_TOLERANCE_PX:
            break
    return best, best_err


def scaramuzza_linear(
    views: Sequence[CornerView], cx: float, cy: float, degree: int, scale: float
) -> tuple[np.ndarray, np.ndarray]:
    """Scaramuzza et al. 2006 linear estimate with centre ``(cx, cy)`` and no affine part.

    Step 1, per view: a centred pixel ``(du, dv)`` has the ray ``(du, dv, g(rho))``; the
    third component of ``ray x (r1 X + r2 Y + t) = 0`` is linear homogeneous in
    ``(r11, r12, r21, r22, t1, t2)``. Orthonormality of ``r1, r2`` gives ``r31, r32`` up to a
    common sign (two candidates) and the scale.
    Step 2, all views: the first two components are linear in the polynomial
    ``g(rho) = s sum_i beta_i (rho / s)^i`` (``beta_1 = 0``) and each view's ``t3``; each view's
    candidate is chosen by a single-view solve (``beta_0 > 0``, then the smaller residual),
    then all views are solved jointly.

    Args:
        views: the views.
        cx, cy: centre in pixels.
        degree: polynomial degree ``N`` (>= 2).
        scale: pixel scale ``s`` of the normalisation.

    Returns:
        ``beta (N,)`` as ``[beta_0, beta_2, ..., beta_N]`` and poses ``(V, 6)`` (rotation
        vector, translation in metres).
    """
    if degree < 2:
        raise ValueError(f"Scaramuzza polynomial degree must be >= 2, got {degree}")
    powers = [0, *range(2, degree + 1)]

    def stage2_rows(du, dv, p1, p2, p3xy):  # noqa: ANN001
        """Rows for unknowns [beta..., t3]: dv*P3 - g*P2 = 0 and g*P1 - du*P3 = 0 (scaled)."""
        rho = np.hypot(du, dv)
        g = np.stack([rho**i for i in powers], 1)
        a1 = np.concatenate([-p2[:, None] * g, dv[:, None]], 1)
        a2 = np.concatenate([p1[:, None] * g, -du[:, None]], 1)
        return np.concatenate([a1, a2]), np.concatenate([-dv * p3xy, du * p3xy])

    per_view = []
    for view in views:
        du = (view.image_points[:, 0] - cx) / scale
        dv = (view.image_points[:, 1] - cy) / scale
        c0, sigma, xy = _board_normalisation(view.board_points_m)
        x, y = xy[:, 0], xy[:, 1]
        m = np.stack([-dv * x, -dv * y, du * x, du * y, -dv, du], 1)
        h = np.linalg.svd(m)[2][-1]
        r11, r12, r21, r22, t1, t2 = h
        if (du * (r11 * x + r12 * y + t1) + dv * (r21 * x + r22 * y + t2)).sum() < 0:
            r11, r12, r21, r22, t1, t2 = -h
        b = r11 * r12 + r21 * r22
        cc = (r12**2 + r22**2) - (r11**2 + r21**2)
        p2_ = 0.5 * (cc + math.sqrt(cc * cc + 4 * b * b))
        p = math.sqrt(max(p2_, 0.0))
        q = (
            -b / p
            if p > 1e-9
            else math.sqrt(max(0.5 * (-cc + math.sqrt(cc * cc + 4 * b * b)), 0.0))
        )
        candidates = []
        for sgn in (1.0, -1.0):
            r31, r32 = sgn * p, sgn * q
            lam = 1.0 / math.sqrt(r11**2 + r21**2 + r31**2)
            e = np.array([r11, r12, r21, r22, r31, r32, t1, t2]) * lam
            p1 = e[0] * x + e[1] * y + e[6]
            p2 = e[2] * x + e[3] * y + e[7]
            p3xy = e[4] * x + e[5] * y
            a, rhs = stage2_rows(du, dv, p1, p2, p3xy)
            sol, *_ = np.linalg.lstsq(a, rhs, rcond=None)
            resid = float(np.linalg.norm(a @ sol - rhs))
            candidates.append((sol[0] <= 0, resid, e, (du, dv, p1, p2, p3xy)))
        candidates.sort(key=lambda c: (c[0], c[1]))
        per_view.append((candidates[0][2], candidates[0][3], c0, sigma))

    # Joint step 2: shared beta, one t3 per view.
    n_beta, n_views = len(powers), len(views)
    blocks, rhss = [], []
    for i, (_, rows, _, _) in enumerate(per_view):
        a, rhs = stage2_rows(*rows)
        full = np.zeros((a.shape[0], n_beta + n_views))
        full[:, :n_beta] = a[:, :n_beta]
        full[:, n_beta + i] = a[:, n_beta]
        blocks.append(full)
        rhss.append(rhs)
    sol, *_ = np.linalg.lstsq(np.concatenate(blocks), np.concatenate(rhss), rcond=None)
    beta = sol[:n_beta]
    poses = []
    for i, (e, _, c0, sigma) in enumerate(per_view):
        r1 = np.array([e[0], e[2], e[4]])
        r2 = np.array([e[1], e[3], e[5]])
        rot = _nearest_rotation(np.stack([r1, r2, np.cross(r1, r2)], axis=1))
        t_norm = np.array([e[6], e[7], sol[n_beta + i]])
        # Undo the board normalisation X = c0 + sigma * X'': t = sigma * t'' - R [c0, 0].
        t = sigma * t_norm - c0[0] * rot[:, 0] - c0[1] * rot[:, 1]
        poses.append(np.concatenate([Rotation.from_matrix(rot).as_rotvec(), t]))
    return beta, np.stack(poses)


# --------------------------------------------------------------------------- refinement


@contextmanager
def _torch_single_thread() -> Iterator[None]:
    """Run torch on one thread: the fit is many tiny ops, which threads only slow down."""
    old = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(old)


@dataclass
class _Fit:
    intrinsics: np.ndarray
    poses: np.ndarray  # (V, 6)
    residuals: np.ndarray  # (M, 2) pixels
    nfev: int
    cost: float
    status: int
    message: str


def _refine(
    model: _Model,
    views: Sequence[CornerView],
    intrinsics: np.ndarray,
    poses: np.ndarray,
    *,
    free: np.ndarray | None = None,
    max_nfev: int = 200,
    tol: float = 1e-12,
) -> _Fit:
    """Joint non-linear least squares of the reprojection error (pixels).

    Args:
        model: the camera model.
        views: the views.
        intrinsics: ``(K,)`` initial intrinsics.
        poses: ``(V, 6)`` initial poses (rotation vector, translation in metres).
        free: ``(K,)`` bool, which intrinsics are optimised (default all; the others keep
            their values). The poses are always optimised.
        max_nfev, tol: Levenberg-Marquardt limits.
    """
    board = torch.from_numpy(np.concatenate([v.board_points_m for v in views]))
    observed = torch.from_numpy(np.concatenate([v.image_points for v in views]))
    index = torch.from_numpy(np.concatenate([np.full(v.n_points, i) for i, v in enumerate(views)]))
    intrinsics = np.asarray(intrinsics, dtype=np.float64)
    k, n_views = len(intrinsics), len(views)
    free = np.ones(k, dtype=bool) if free is None else np.asarray(free, dtype=bool)
    if free.shape != (k,):
        raise ValueError(f"free must have shape ({k},), got {free.shape}")
    n_free = int(free.sum())
    # intrinsics = fixed part + S @ x[:n_free]: a linear map keeps torch.func happy.
    fixed_part = torch.from_numpy(np.where(free, 0.0, intrinsics))
    select = torch.from_numpy(np.eye(k)[:, free])

    def split(x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        return fixed_part + select @ x[:n_free], x[n_free:].reshape(n_views, 6)

    def camera_points(x: torch.Tensor) -> torch.Tensor:
        _, pose = split(x)
        rot = rotation_matrix(pose[:, :3])  # (V, 3, 3)
        # Board points have z = 0: X_cam = r1 X + r2 Y + t, with one gather of (r1, r2, t)
        # per point (elementwise arithmetic is much faster than batched 3x3 products under vmap).
        per_view = torch.cat([rot[:, :, 0], rot[:, :, 1], pose[:, 3:]], dim=1)  # (V, 9)
        g = per_view.index_select(0, index)  # (M, 9)
        return g[:, 0:3] * board[:, :1] + g[:, 3:6] * board[:, 1:2] + g[:, 6:9]

    def residual_fn(x: torch.Tensor, constants: Any) -> torch.Tensor:
        intr, _ = split(x)
        return (model.project(intr, camera_points(x), constants) - observed).reshape(-1)

    cache: dict[str, Any] = {}

    def constants_at(x: np.ndarray) -> Any:
        if cache.get("x") is None or not np.array_equal(cache["x"], x):
            with torch.no_grad():
                xt = torch.from_numpy(x)
                intr, pts = split(xt)[0].numpy(), camera_points(xt).numpy()
            cache.update(x=x.copy(), constants=model.prepare(intr, pts))
        return cache["constants"]

    def fun(x: np.ndarray) -> np.ndarray:
        consts = constants_at(x)
        with torch.no_grad():
            r = residual_fn(torch.from_numpy(x), consts).numpy()
        return np.where(np.isfinite(r), r, 1e6)

    def jac(x: np.ndarray) -> np.ndarray:
        consts = constants_at(x)
        with warnings.catch_warnings():  # torch.func's jvp decompositions call torch.jit.script
            warnings.filterwarnings(
                "ignore", message=".*torch.jit.script.*", category=FutureWarning
            )
            j = torch.func.jacfwd(lambda xt: residual_fn(xt, consts))(torch.from_numpy(x)).numpy()
        return np.where(np.isfinite(j), j, 0.0)

    x0 = np.concatenate([intrinsics[free], np.asarray(poses, dtype=np.float64).reshape(-1)])
    # Levenberg-Marquardt (MINPACK): no bounds, so each model's admissible range is checked
    # after the fit.
    res = least_squares(
        fun,
        x0,
        jac=jac,
        method="lm",
        x_scale="jac",
        ftol=tol,
        xtol=tol,
        gtol=tol,
        max_nfev=max_nfev,
    )
    with torch.no_grad():
        intr, pose = split(torch.from_numpy(res.x))
    return _Fit(
        intr.numpy().copy(),
        pose.numpy().copy(),
        res.fun.reshape(-1, 2),
        int(res.nfev),
        float(res.cost),
        int(res.status),
        str(res.message),
    )


# --------------------------------------------------------------------------- results


@dataclass(frozen=True)
class ViewResult:
    """One used view's reprojection error and pose.

    Attributes:
        image: image name.
        rms_px: RMS over its corners of the reprojection error length, pixels.
        points: number of corners.
        outlier: RMS above ``outlier_factor`` times the median view RMS.
        rotation_vector: board-to-camera rotation vector, radians.
        translation_m: board origin in the camera frame, metres.
    """

    image: str
    rms_px: float
    points: int
    outlier: bool
    rotation_vector: tuple[float, float, float]
    translation_m: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        return _plain(self)


def _plain(record: Any) -> dict[str, Any]:
    """A flat record dataclass as a JSON-ready dict (tuples become lists)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(record).items()}


@dataclass(frozen=True)
class Exclusion:
    """A view left out of the fit.

    Attributes:
        image: image name.
        reason: why (``"excluded by the user"`` or the automatic rule that dropped it).
        rms_px: its RMS in pixels under the final intrinsics with its own best pose.
        points: number of corners.
        rotation_vector, translation_m: that best pose (radians, metres).
    """

    image: str
    reason: str
    rms_px: float
    points: int
    rotation_vector: tuple[float, float, float]
    translation_m: tuple[float, float, float]

    def to_dict(self) -> dict[str, Any]:
        return _plain(self)


@dataclass(frozen=True)
class CalibrationResult:
    """A calibration: the camera, its errors and what was left out.

    Attributes:
        model: ``"unified"`` or ``"scaramuzza"``.
        camera: the calibrated camera (``camera.project`` reproduces ``rms_px``).
        rms_px: RMS reprojection error over all corners of the used views, pixels.
        per_image: the used views, in file order.
        excluded: views left out, in the order they were dropped.
        outlier_factor: a view is flagged when its RMS exceeds this times the median.
        iterations: function evaluations of the final non-linear fit.
        cost: final least-squares cost ``0.5 * sum(residual^2)``, pixels^2.
        corners_file: the corner file, if any.
        board_unit_m: metres per board unit of the corner file.
        initial_rms_px: RMS of the linear initialisation (after pose-only refinement), pixels.
    """

    model: str
    camera: UnifiedCamera | ScaramuzzaCamera
    rms_px: float
    per_image: tuple[ViewResult, ...]
    excluded: tuple[Exclusion, ...]
    outlier_factor: float
    iterations: int
    cost: float
    corners_file: str | None = None
    board_unit_m: float = DEFAULT_BOARD_UNIT_M
    initial_rms_px: float = math.nan
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def outliers(self) -> list[str]:
        return [v.image for v in self.per_image if v.outlier]

    def to_dict(self) -> dict[str, Any]:
        return {
            "model": self.model,
            "corners_file": self.corners_file,
            "camera": self.camera.to_dict(),
            "rms_px": self.rms_px,
            "per_image": [v.to_dict() for v in self.per_image],
            "excluded": [e.to_dict() for e in self.excluded],
            "outliers": self.outliers,
            "outlier_factor": self.outlier_factor,
            "iterations": self.iterations,
            "cost": self.cost,
            "initial_rms_px": self.initial_rms_px,
            "board_unit_m": self.board_unit_m,
            **self.extra,
        }

    def save(self, path: str | Path) -> None:
        """Write :meth:`to_dict` as JSON, atomically (``load_camera`` reads its ``camera``)."""
        atomic_write_text(Path(path), json.dumps(self.to_dict(), indent=2) + "\n")


def _rms(residuals: np.ndarray) -> float:
    return float(np.sqrt((residuals**2).sum(-1).mean()))


def reproject(camera: Any, view: CornerView, pose: Sequence[float]) -> np.ndarray:
    """A view's board corners through ``camera.project`` at ``pose``: pixels ``(N, 2)``.

    Args:
        camera: any camera model.
        view: the view (its ``board_points_m``).
        pose: ``(6,)`` rotation vector (radians) then translation (metres), board to camera.
    """
    pose = np.asarray(pose, dtype=np.float64)
    if pose.shape != (6,):
        raise ValueError(f"pose must have shape (6,), got {pose.shape}")
    with torch.no_grad():
        rot = rotation_matrix(torch.from_numpy(pose[:3]))
        pts = torch.from_numpy(view.board_points_m) @ rot.T + torch.from_numpy(pose[3:])
        pix, _ = camera.project(pts)
    return pix.numpy()


def _camera_residuals(camera: Any, view: CornerView, pose: np.ndarray) -> np.ndarray:
    """Reprojection residuals ``(N, 2)`` of a view through ``camera.project``, pixels."""
    return reproject(camera, view, pose) - view.image_points


def fit_view_pose(camera: Any, view: CornerView) -> tuple[np.ndarray, float]:
    """A view's pose under a fixed camera: DLT on ``camera.unproject`` rays, then LM.

    Works for any camera model with ``project`` / ``unproject``.

    Returns:
        ``pose (6,)`` (rotation vector, translation in metres) and its RMS in pixels.
    """
    rays = camera.unproject(torch.from_numpy(view.image_points)).numpy()
    pose0 = pose_from_rays(rays, view.board_points_m)

    def fun(x: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            r = _camera_residuals(camera, view, x).reshape(-1)
        return np.where(np.isfinite(r), r, 1e6)

    res = least_squares(
        fun, pose0, method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12, max_nfev=200
    )
    return res.x, _rms(res.fun.reshape(-1, 2))


# --------------------------------------------------------------------------- calibrations


@dataclass
class _Outcome:
    camera: Any
    fit: _Fit
    initial_rms_px: float
    extra: dict[str, Any]


def _fit_unified(
    views: Sequence[CornerView],
    size: tuple[int, int],
    fixed_xi: float | None = None,
    distortion: bool = True,
) -> _Outcome:
    # Step 1: linear initialisation (xi = 1, centre = image centre, gamma from board lines).
    cx, cy = (size[0] - 1) / 2.0, (size[1] - 1) / 2.0
    gamma = gamma_from_lines(views, cx, cy)
    xi0 = 1.0 if fixed_xi is None else float(fixed_xi)
    intr0 = np.array([xi0, gamma, gamma, cx, cy, 0.0, 0.0])
    cam0 = _unified_camera(intr0, size)
    poses0 = np.stack(
        [
            pose_from_rays(
                cam0.unproject(torch.from_numpy(v.image_points)).numpy(), v.board_points_m
            )
            for v in views
        ]
    )
    # Step 2a: poses alone under the initial intrinsics (brings every board near its image).
    none = np.zeros(7, dtype=bool)
    pre = _refine(_UNIFIED, views, intr0, poses0, free=none, max_nfev=50, tol=1e-8)
    # Step 2b: everything jointly (less a fixed xi, or the distortion if it is off).
    free = np.array([fixed_xi is None, True, True, True, True, distortion, distortion])
    fit = _refine(_UNIFIED, views, intr0, pre.poses, free=free)
    xi, fx, fy = fit.intrinsics[:3]
    if not (xi >= 0 and fx > 0 and fy > 0 and np.all(np.isfinite(fit.intrinsics))):
        raise ValueError(
            f"unified calibration left the admissible range (xi={xi:.4g}, fx={fx:.4g}, "
            f"fy={fy:.4g}); the corners may not come from a central catadioptric camera"
        )
    extra = {
        "initial": {"xi": xi0, "gamma": gamma, "cx": cx, "cy": cy},
        "fixed": [
            n
            for n, f in zip(("xi", "fx", "fy", "cx", "cy", "k1", "k2"), free, strict=True)
            if not f
        ],
    }
    return _Outcome(_unified_camera(fit.intrinsics, size), fit, _rms(pre.residuals), extra)


def _fit_scaramuzza(views: Sequence[CornerView], size: tuple[int, int], degree: int) -> _Outcome:
    cx, cy = (size[0] - 1) / 2.0, (size[1] - 1) / 2.0
    scale = 0.5 * math.hypot(*size)  # pixel normalisation s: half the image diagonal
    model = _scaramuzza_model(scale)
    # Step 1: Scaramuzza 2006 linear estimate (centre at the image centre, no affine part).
    beta, poses0 = scaramuzza_linear(views, cx, cy, degree, scale)
    if beta[0] <= 0:
        raise ValueError(
            f"Scaramuzza linear estimate has g(0) = {beta[0] * scale:.3g} <= 0: the corners "
            "do not fit an omnidirectional camera looking along +z (check the corner file)"
        )
    intr0 = np.concatenate([[cx, cy, 1.0, 0.0], beta])
    # Step 2: poses alone, then everything jointly (centre, affine c and d = e, polynomial, poses).
    pre = _refine(
        model, views, intr0, poses0, free=np.zeros(intr0.size, dtype=bool), max_nfev=50, tol=1e-8
    )
    fit = _refine(model, views, intr0, pre.poses)
    if not (fit.intrinsics[_SCARAMUZZA_K0] > 0 and np.all(np.isfinite(fit.intrinsics))):
        raise ValueError(
            f"Scaramuzza calibration left the admissible range (f(0) = "
            f"{-fit.intrinsics[_SCARAMUZZA_K0] * scale:.4g} must be < 0)"
        )
    # The inverse polynomial covers every corner's radius with a 25 % margin.
    ideal = []
    cxf, cyf, c, d = fit.intrinsics[:_SCARAMUZZA_K0]
    ainv = np.linalg.inv(np.array([[c, d], [d, 1.0]]))
    for v in views:
        dr_dc = np.stack([v.image_points[:, 1] - cyf, v.image_points[:, 0] - cxf])
        ideal.append(np.linalg.norm(ainv @ dr_dc, axis=0))
    rho_fit = 1.25 * float(np.concatenate(ideal).max())
    camera, invpol_err = _scaramuzza_camera(fit.intrinsics, size, scale, rho_fit)
    extra = {"degree": degree, "invpol_rho_max_px": rho_fit, "invpol_max_error_px": invpol_err}
    return _Outcome(camera, fit, _rms(pre.residuals), extra)


def resolve_view_names(names: Iterable[str], views: Sequence[CornerView]) -> list[str]:
    """Map names to view image names; a name may omit the extension (``imgMei_004``).

    Raises:
        ValueError: for a name that matches no view (or several), listing the views.
    """
    images = [v.image for v in views]
    out = []
    for name in names:
        if name in images:
            out.append(name)
            continue
        matches = [im for im in images if Path(im).stem == name]
        if len(matches) != 1:
            raise ValueError(f"exclude: no single view named {name!r}; the views are {images}")
        out.append(matches[0])
    return list(dict.fromkeys(out))


def _calibrate(
    fitter: Callable[[Sequence[CornerView], tuple[int, int]], _Outcome],
    model: str,
    views: Sequence[CornerView],
    image_size: tuple[int, int],
    *,
    exclude: Iterable[str],
    auto_exclude: bool,
    outlier_factor: float,
    min_views: int,
    corners_file: str | None,
    board_unit_m: float,
) -> CalibrationResult:
    names = [v.image for v in views]
    exclude = resolve_view_names(exclude, views)
    if not outlier_factor > 1.0:
        raise ValueError(f"outlier_factor must be > 1, got {outlier_factor}")
    if len(image_size) != 2 or min(image_size) <= 0:
        raise ValueError(f"image_size must be (width, height) > 0, got {image_size}")
    image_size = (int(image_size[0]), int(image_size[1]))
    reasons = {n: "excluded by the user" for n in exclude}
    while True:
        used = [v for v in views if v.image not in reasons]
        if len(used) < min_views:
            raise ValueError(
                f"calibration needs >= {min_views} views, {len(used)} left after exclusion"
            )
        outcome = fitter(used, image_size)
        per_view = []
        for i, v in enumerate(used):
            per_view.append(_rms(_camera_residuals(outcome.camera, v, outcome.fit.poses[i])))
        median = float(np.median(per_view))
        worst = int(np.argmax(per_view))
        threshold = outlier_factor * median
        if auto_exclude and per_view[worst] > threshold and len(used) > min_views:
            reasons[used[worst].image] = (
                f"automatic: view RMS {per_view[worst]:.3f} px > {outlier_factor:g} x median "
                f"{median:.3f} px of {len(used)} views"
            )
            continue
        break
    per_image = []
    all_res = []
    for i, v in enumerate(used):
        res = _camera_residuals(outcome.camera, v, outcome.fit.poses[i])
        all_res.append(res)
        pose = outcome.fit.poses[i]
        per_image.append(
            ViewResult(
                v.image,
                per_view[i],
                v.n_points,
                per_view[i] > threshold,
                tuple(float(x) for x in pose[:3]),
                tuple(float(x) for x in pose[3:]),
            )
        )
    excluded = []
    for name, reason in reasons.items():
        view = views[names.index(name)]
        pose, rms = fit_view_pose(outcome.camera, view)
        excluded.append(
            Exclusion(
                name,
                reason,
                rms,
                view.n_points,
                tuple(float(x) for x in pose[:3]),
                tuple(float(x) for x in pose[3:]),
            )
        )
    return CalibrationResult(
        model=model,
        camera=outcome.camera,
        rms_px=_rms(np.concatenate(all_res)),
        per_image=tuple(per_image),
        excluded=tuple(excluded),
        outlier_factor=outlier_factor,
        iterations=outcome.fit.nfev,
        cost=outcome.fit.cost,
        corners_file=corners_file,
        board_unit_m=board_unit_m,
        initial_rms_px=outcome.initial_rms_px,
        extra={**outcome.extra, "optimizer": outcome.fit.message},
    )


def calibrate_unified(
    views: Sequence[CornerView] | CornerSet,
    image_size: tuple[int, int],
    *,
    exclude: Iterable[str] = (),
    auto_exclude: bool = False,
    outlier_factor: float = DEFAULT_OUTLIER_FACTOR,
    min_views: int = MIN_VIEWS,
    fixed_xi: float | None = None,
    distortion: bool = True,
) -> CalibrationResult:
    """Calibrate the unified (Mei) model: ``xi, fx, fy, cx, cy, k1, k2`` and every view's pose.

    Args:
        views: the views (or a :class:`CornerSet`).
        image_size: ``(width, height)`` in pixels.
        exclude: image names to leave out.
        auto_exclude: drop the worst view while its RMS exceeds ``outlier_factor`` times the
            median view RMS (and more than ``min_views`` views remain), refitting each time.
        outlier_factor: threshold factor for flagging (and, with ``auto_exclude``, dropping).
        min_views: fewest views to keep.
        fixed_xi: hold ``xi`` at this value (e.g. ``1.0`` for a known paraboloid mirror)
            instead of estimating it.
        distortion: estimate ``k1, k2`` (else they stay 0).

    Returns:
        A :class:`CalibrationResult` whose camera is a :class:`UnifiedCamera` (unbounded
        annulus: the calibration does not estimate the mirror rim).
    """
    return calibrate(
        views,
        "unified",
        image_size,
        exclude=exclude,
        auto_exclude=auto_exclude,
        outlier_factor=outlier_factor,
        min_views=min_views,
        fixed_xi=fixed_xi,
        distortion=distortion,
    )


def calibrate_scaramuzza(
    views: Sequence[CornerView] | CornerSet,
    image_size: tuple[int, int],
    *,
    degree: int = DEFAULT_SCARAMUZZA_DEGREE,
    exclude: Iterable[str] = (),
    auto_exclude: bool = False,
    outlier_factor: float = DEFAULT_OUTLIER_FACTOR,
    min_views: int = MIN_VIEWS,
) -> CalibrationResult:
    """Calibrate the Scaramuzza (OCamCalib) model: centre, affine ``c d e``, ``f(rho)``, poses.

    ``f(rho) = a0 + a2 rho^2 + ... + aN rho^N`` (``a1 = 0`` as in OCamCalib). The affine part
    is fitted with ``e = d``: OCamCalib's ``c, d, e`` have one redundant degree of freedom (an
    image rotation equals a rotation of every board about the axis), and every affine matrix is
    equivalent to a symmetric one, so nothing is lost (``docs/calibration.md``). The returned
    camera has ``invpol`` fitted (degree 6-20, the smallest within 0.01 px over 1.25 x the
    largest corner radius), so ``camera.project`` works. Other arguments as
    :func:`calibrate_unified`.
    """
    return calibrate(
        views,
        "scaramuzza",
        image_size,
        exclude=exclude,
        auto_exclude=auto_exclude,
        outlier_factor=outlier_factor,
        min_views=min_views,
        degree=degree,
    )


def calibrate(
    views: Sequence[CornerView] | CornerSet,
    model: str,
    image_size: tuple[int, int],
    *,
    exclude: Iterable[str] = (),
    auto_exclude: bool = False,
    outlier_factor: float = DEFAULT_OUTLIER_FACTOR,
    min_views: int = MIN_VIEWS,
    degree: int = DEFAULT_SCARAMUZZA_DEGREE,
    fixed_xi: float | None = None,
    distortion: bool = True,
) -> CalibrationResult:
    """Calibrate ``model`` (one of :data:`MODELS`) from checkerboard views.

    See :func:`calibrate_unified` and :func:`calibrate_scaramuzza`: ``degree`` applies to the
    Scaramuzza model only, ``fixed_xi`` and ``distortion`` to the unified model only.

    Raises:
        ValueError: for an unknown model or excluded image, fewer than ``min_views`` views,
            or a bad image size.
    """
    corners_file, board_unit_m = None, DEFAULT_BOARD_UNIT_M
    if isinstance(views, CornerSet):
        corners_file, board_unit_m = str(views.path), views.board_unit_m
        views = views.views
    views = list(views)
    if model not in MODELS:
        raise ValueError(f"model must be one of {list(MODELS)}, got {model!r}")
    if model == "unified":
        if fixed_xi is not None and not fixed_xi >= 0:
            raise ValueError(f"fixed_xi must be >= 0, got {fixed_xi}")

        def fitter(vs: Sequence[CornerView], size: tuple[int, int]) -> _Outcome:
            return _fit_unified(vs, size, fixed_xi, distortion)
    else:
        if fixed_xi is not None or not distortion:
            raise ValueError("fixed_xi and distortion apply to the unified model only")

        def fitter(vs: Sequence[CornerView], size: tuple[int, int]) -> _Outcome:
            return _fit_scaramuzza(vs, size, degree)

    with _torch_single_thread():
        return _calibrate(
            fitter,
            model,
            views,
            image_size,
            exclude=exclude,
            auto_exclude=auto_exclude,
            outlier_factor=outlier_factor,
            min_views=min_views,
            corners_file=corners_file,
            board_unit_m=board_unit_m,
        )
