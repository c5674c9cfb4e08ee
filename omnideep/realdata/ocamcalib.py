"""Real catadioptric images of the OCamCalib sample sets: qualitative sheets and the checkerboard check.

There are no navigation labels on these images, so this is a qualitative look plus a geometric
measurement, per calibrated camera (:data:`CAMERAS`: the sets with corner files; KaidanOmni and
MiniOmni have none and are not calibrated):

1. **calibrate** the unified model on the set's corner file with the true board unit
   (:func:`omnideep.realdata.checkerboard.calibrate_board`);
2. **checkerboard**: every calibrated view rectified onto its board plane and measured
   (:func:`omnideep.realdata.checkerboard.measure_view`: straightness of the detected rows and
   columns, square size against ``calib/boards.json``), plus a bird's-eye figure of one view;
3. **sheet**: each model's input is the real image resampled into the model's camera
   (:func:`resample_to_camera`: every model pixel's ray, in the camera frame with the optical
   axis towards the blind spot, projected into the calibrated real camera), and a row per image
   shows input | free space | semantic.

Everything is written into an output folder that must lie outside the repository.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

__all__ = ["CameraSet", "CAMERAS", "resample_to_camera", "overlay", "ocamcalib_report"]


@dataclass(frozen=True)
class CameraSet:
    """A real catadioptric camera of the OCamCalib folder and its calibration inputs."""

    name: str
    corners: str  # file under corners/json
    board: str  # key of calib/boards.json
    exclude: tuple[str, ...] = ()
    sheet_images: int = 3  # images on the qualitative sheet


#: The catadioptric sets with corner files (exclusions as tests/geometry/test_checkerboard_realdata.py).
CAMERAS: tuple[CameraSet, ...] = (
    CameraSet("VMR", "VMRImagePts.json", "VMRImage"),
    CameraSet("Mei", "imgParaPts.json", "imgMei_", exclude=("imgMei_004", "imgMei_008")),
)
_FREE_RGB = np.array([0, 200, 0], np.uint8)
_SEMANTIC_RGB = np.array(
    [[0, 200, 0], [220, 40, 40], [40, 80, 230]], np.uint8
)  # floor, vertical, clutter


def resample_to_camera(image: np.ndarray, source: Any, target: Any) -> np.ndarray:
    """The image ``target`` would see, from ``image`` taken by ``source`` (same viewpoint).

    Args:
        image: ``(H, W, 3)`` or ``(H, W)`` uint8 from the ``source`` camera.
        source, target: camera models (:mod:`omnideep.geometry.camera`); the camera frames are
            taken as the same (optical axis towards the mirror's blind spot).

    Returns:
        ``(target.height, target.width, 3)`` uint8, black where the ray leaves the source image
        or the target's annulus.
    """
    from omnideep.geometry.camera import pixel_grid
    from omnideep.geometry.sampling import remap

    img = np.asarray(image)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, axis=2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise ValueError(f"image must be (H, W) or (H, W, 3), got {image.shape}")
    if img.shape[:2] != (source.height, source.width):
        raise ValueError(
            f"image is {img.shape[1]}x{img.shape[0]}, the source camera {source.width}x{source.height}"
        )
    pixels = pixel_grid(target.height, target.width, dtype=torch.float64)
    rays = target.unproject(pixels)
    uv, ok = source.project(rays)
    ok = ok & target.valid_pixels(pixels) & torch.isfinite(uv).all(-1)
    src = torch.from_numpy(img.astype(np.float64)).permute(2, 0, 1)[None]
    out = remap(src, torch.nan_to_num(uv), ok)[0].permute(1, 2, 0).numpy()
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def overlay(
    rgb: np.ndarray, classes: np.ndarray, colours: np.ndarray, mask: np.ndarray, alpha: float = 0.5
) -> np.ndarray:
    """``rgb`` with ``colours[classes]`` blended in where ``mask`` (classes beyond ``colours`` untouched)."""
    out = rgb.astype(np.float64).copy()
    on = mask & (classes < len(colours))
    out[on] = (1 - alpha) * out[on] + alpha * colours[classes[on]]
    return out.astype(np.uint8)


def _check_outside_repo(out: Path) -> None:
    import omnideep

    repo = Path(omnideep.__file__).resolve().parents[1]
    target = out.resolve()
    if (repo / ".git").exists() and (target == repo or repo in target.parents):
        raise ValueError(
            f"{out}: real-data figures must not be written into the repository ({repo})"
        )


def _read(path: Path) -> np.ndarray:
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{path}: not a readable image")
    return np.ascontiguousarray(img[..., ::-1])


def _sheet_rows(runtime: Any, images: Sequence[np.ndarray], source: Any) -> list[np.ndarray]:
    """One row per image: the model's input | its free space (green) | its semantic classes."""
    from omnideep.export.runtime import decisions
    from omnideep.geometry.camera import pixel_grid

    cam = runtime.camera
    valid = cam.valid_pixels(pixel_grid(cam.height, cam.width, dtype=torch.float64)).numpy()
    rows = []
    for image in images:
        x = resample_to_camera(image, source, cam)
        pred = decisions(runtime.probabilities(x))
        blank = np.zeros_like(x)
        free = (
            overlay(
                x, np.zeros(valid.shape, int), _FREE_RGB[None], valid & (pred["freespace"] == 1)
            )
            if "freespace" in pred
            else blank
        )
        sem = (
            overlay(x, pred["semantic"].astype(int), _SEMANTIC_RGB, valid)
            if "semantic" in pred
            else blank
        )
        rows.append(np.concatenate([x, free, sem], axis=1))
    return rows


class _Runtime:
    """An exported model with the camera it was exported for."""

    def __init__(self, path: Path) -> None:
        from omnideep.export.runtime import PerceptionRuntime
        from omnideep.geometry.camera import camera_from_dict

        self.runtime = PerceptionRuntime(path)
        self.camera = camera_from_dict(
            dict(self.runtime.metadata["camera"]), source=f"{path} metadata"
        )
        self.name = path.stem

    def probabilities(self, rgb: np.ndarray) -> dict[str, np.ndarray]:
        return self.runtime.probabilities(rgb)


def _board_figure(measurement: Any) -> np.ndarray:
    """The rectified board (bird's-eye of its plane) with the detected corners in red."""
    import cv2

    from omnideep.realdata.checkerboard import RESOLUTION_M

    grey = np.clip(np.rint(measurement.rectified.image), 0, 255).astype(np.uint8)
    fig = cv2.cvtColor(grey, cv2.COLOR_GRAY2RGB)
    origin = np.asarray(measurement.rectified.origin)
    for p in (measurement.detected_m - origin) / RESOLUTION_M:
        cv2.circle(fig, (int(round(p[0])), int(round(p[1]))), 3, (230, 40, 40), -1)
    return fig


def ocamcalib_report(
    data: str | Path,
    out: str | Path,
    models: Sequence[str | Path] = (),
    *,
    max_views: int | None = None,
) -> dict[str, Any]:
    """Calibrate each camera of :data:`CAMERAS`, measure its checkerboard views and write the
    sheets and figures into ``out`` (module docstring). Returns the report (also
    ``out/checkerboard.json``) with a ``summary`` of printable lines.

    Args:
        data: the ``ocamcalib-omni`` folder.
        out: output folder, outside the repository.
        models: exported ``.onnx`` models; each gets a sheet per camera.
        max_views: measure only the first N calibrated views of each camera (all by default).

    Raises:
        FileNotFoundError: the folder is absent.
        ValueError: ``out`` inside the repository, or an unreadable model.
    """
    import cv2

    from omnideep.geometry.calibration import locate_image
    from omnideep.io import atomic_write_bytes, atomic_write_text
    from omnideep.realdata.checkerboard import calibrate_board, measure_view, rms

    data, out = Path(data), Path(out)
    if not data.is_dir():
        raise FileNotFoundError(f"{data}: no such OCamCalib folder")
    _check_outside_repo(out)
    out.mkdir(parents=True, exist_ok=True)
    runtimes = [_Runtime(Path(m)) for m in models]
    report: dict[str, Any] = {
        "data": str(data),
        "cameras": {},
        "models": [r.name for r in runtimes],
        "summary": [],
    }
    for spec in CAMERAS:
        try:
            cal = calibrate_board(
                data / "corners" / "json" / spec.corners,
                data / "calib" / "boards.json",
                spec.board,
                exclude=spec.exclude,
            )
        except FileNotFoundError as exc:
            report["cameras"][spec.name] = {"skipped": str(exc)}
            report["summary"].append(f"{spec.name}: skipped ({exc})")
            continue
        views: dict[str, Any] = {}
        images: list[np.ndarray] = []
        figure_written = False
        for p in cal.result.per_image[:max_views]:
            path = locate_image(cal.corners.path, p.image)
            if path is None:
                views[p.image] = {"error": "image absent"}
                continue
            rgb = _read(path)
            if len(images) < spec.sheet_images:
                images.append(rgb)
            grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY).astype(np.float64)
            try:
                m = measure_view(
                    cal.camera, cal.view(p.image), cal.pose(p.image), grey, cal.square_m
                )
            except ValueError as exc:
                views[p.image] = {"error": str(exc)}
                continue
            views[p.image] = {
                "landing_rms_mm": rms(m.landing_mm),
                "landing_max_mm": float(m.landing_mm.max()),
                "line_rms_mm": rms(m.line_mm),
                "line_max_mm": float(np.abs(m.line_mm).max()),
                "square_x_mm": m.square_x_mm,
                "square_y_mm": m.square_y_mm,
            }
            if not figure_written:
                fig = _board_figure(m)
                _, buf = cv2.imencode(".png", fig[..., ::-1])
                atomic_write_bytes(out / f"checkerboard_{spec.name}.png", buf.tobytes())
                figure_written = True
        measured = [v for v in views.values() if "line_rms_mm" in v]
        entry: dict[str, Any] = {
            "calibration_rms_px": float(cal.result.rms_px),
            "camera": cal.camera.to_dict(),
            "true_square_mm": cal.square_m * 1e3,
            "views": views,
        }
        if measured:
            entry["line_rms_mm_median"] = float(np.median([v["line_rms_mm"] for v in measured]))
            entry["square_mm_mean"] = float(
                np.mean([0.5 * (v["square_x_mm"] + v["square_y_mm"]) for v in measured])
            )
            report["summary"].append(
                f"{spec.name}: {len(measured)} views, calibration {entry['calibration_rms_px']:.3f} px, "
                f"line RMS median {entry['line_rms_mm_median']:.3f} mm, squares {entry['square_mm_mean']:.2f} mm "
                f"(true {entry['true_square_mm']:g} mm)"
            )
        for rt in runtimes:
            rows = _sheet_rows(rt, images, cal.camera)
            if rows:
                _, buf = cv2.imencode(".png", np.concatenate(rows, axis=0)[..., ::-1])
                name = f"sheet_{spec.name}_{rt.name}.png"
                atomic_write_bytes(out / name, buf.tobytes())
                entry.setdefault("sheets", []).append(name)
        report["cameras"][spec.name] = entry
    atomic_write_text(
        out / "checkerboard.json", json.dumps(report, indent=2, sort_keys=True) + "\n"
    )
    return report
