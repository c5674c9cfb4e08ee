"""The camera interface shared by the renderer, the warps, the labels and the runtime.

Every camera model in omnideep is a frozen dataclass of plain floats (so it is data: it
round-trips through JSON and ONNX metadata) with three batched, differentiable torch
methods:

* ``project(points (..., 3)) -> (pixels (..., 2), valid (...))``: camera-frame points in
  metres (or any unit: only directions matter) to pixel coordinates ``(u, v)``;
* ``unproject(pixels (..., 2)) -> rays (..., 3)``: pixels to unit rays in the camera frame;
* ``valid_pixels(pixels (..., 2)) -> (...)``: whether a pixel lies in the mirror's useful
  annulus (inside the outer circle, outside the inner blind spot, inside the image).

Frames and pixel conventions are in ``docs/CONVENTIONS.md``: the omni camera frame has
``z`` along the optical axis (towards the floor for a robot's upward-looking mirror rig),
``x`` along image columns and ``y`` along image rows; pixel ``(u, v) = (0, 0)`` is the
centre of the top-left pixel.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

import torch

__all__ = [
    "CameraModel",
    "ImageAnnulus",
    "check_last_dim",
    "camera_from_dict",
    "load_camera",
    "save_camera",
    "pixel_grid",
]


def check_last_dim(x: torch.Tensor, size: int, name: str) -> None:
    """Raise a ``ValueError`` naming ``name`` unless ``x`` has shape ``(..., size)``."""
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if x.ndim < 1 or x.shape[-1] != size:
        raise ValueError(f"{name} must have shape (..., {size}), got {tuple(x.shape)}")


@dataclass(frozen=True)
class ImageAnnulus:
    """The useful image region of a catadioptric camera.

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        cx: column of the mirror centre in pixels.
        cy: row of the mirror centre in pixels.
        r_min: radius of the inner blind spot (the camera's own reflection), pixels.
        r_max: radius of the outer mirror rim, pixels.
    """

    width: int
    height: int
    cx: float
    cy: float
    r_min: float
    r_max: float

    def contains(self, pixels: torch.Tensor) -> torch.Tensor:
        """Whether pixels ``(..., 2)`` lie in the annulus and inside the image. Returns ``(...)``."""
        check_last_dim(pixels, 2, "pixels")
        du = pixels[..., 0] - self.cx
        dv = pixels[..., 1] - self.cy
        r2 = du * du + dv * dv
        inside = (
            (pixels[..., 0] > -0.5)
            & (pixels[..., 0] < self.width - 0.5)
            & (pixels[..., 1] > -0.5)
            & (pixels[..., 1] < self.height - 0.5)
        )
        return inside & (r2 >= self.r_min**2) & (r2 <= self.r_max**2)


@runtime_checkable
class CameraModel(Protocol):
    """What every camera model offers (see the module docstring)."""

    width: int
    height: int

    def project(self, points: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]: ...

    def unproject(self, pixels: torch.Tensor) -> torch.Tensor: ...

    def valid_pixels(self, pixels: torch.Tensor) -> torch.Tensor: ...

    def to_dict(self) -> dict[str, Any]: ...


def pixel_grid(
    height: int, width: int, *, dtype: torch.dtype = torch.float32, device: torch.device | None = None
) -> torch.Tensor:
    """Pixel-centre coordinates ``(H, W, 2)`` as ``(u, v)``, origin at the top-left pixel centre."""
    v, u = torch.meshgrid(
        torch.arange(height, dtype=dtype, device=device),
        torch.arange(width, dtype=dtype, device=device),
        indexing="ij",
    )
    return torch.stack([u, v], dim=-1)


def dataclass_to_dict(obj: Any, model: str) -> dict[str, Any]:
    """A camera dataclass as a JSON-ready dict with its ``model`` discriminator first."""
    d: dict[str, Any] = {"model": model}
    for k, v in asdict(obj).items():
        if isinstance(v, float) and math.isinf(v):
            v = None  # JSON has no infinity; None reads back as the field's default
        d[k] = list(v) if isinstance(v, tuple) else v
    return d


def camera_from_dict(data: dict[str, Any], *, source: str = "camera") -> CameraModel:
    """Build a camera model from its JSON dict, dispatching on the ``model`` field.

    Args:
        data: a dict as written by ``camera.to_dict()``.
        source: where the dict came from, for error messages.

    Raises:
        ValueError: for an unknown ``model`` or a missing/unknown field.
    """
    from omnideep.geometry.catadioptric import UnifiedCamera
    from omnideep.geometry.scaramuzza import ScaramuzzaCamera

    kinds = {"unified": UnifiedCamera, "scaramuzza": ScaramuzzaCamera}
    kind = data.get("model")
    if kind not in kinds:
        raise ValueError(f"{source}: field 'model' must be one of {sorted(kinds)}, got {kind!r}")
    from omnideep.config import config_from_dict

    # None stands for infinity in JSON (see dataclass_to_dict): let the field's default apply.
    fields_ = {k: v for k, v in data.items() if k != "model" and v is not None}
    return config_from_dict(kinds[kind], fields_, source=source)


def load_camera(path: str | Path) -> CameraModel:
    """Read a camera JSON file (a bare camera dict, or a calibration file with a ``camera`` key)."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not valid JSON ({e})") from e
    if "camera" in data and isinstance(data["camera"], dict):
        data = data["camera"]
    return camera_from_dict(data, source=str(path))


def save_camera(camera: CameraModel, path: str | Path) -> None:
    """Write ``camera.to_dict()`` as JSON, atomically."""
    from omnideep.io import atomic_write_text

    atomic_write_text(Path(path), json.dumps(camera.to_dict(), indent=2) + "\n")
