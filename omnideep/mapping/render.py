"""PNG renderings of the maps: occupancy, semantic places, trajectories.

Images are ``(H, W, 3)`` uint8 RGB with row 0 at the top of the map (largest ``y``,
docs/CONVENTIONS.md); ``scale`` repeats each cell ``scale x scale`` times. Place colours
follow figure 8.8: corridor red, room blue, doorway green, open space yellow.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import cv2
import numpy as np

from omnideep.classes import IGNORE, PLACE
from omnideep.io import atomic_write_bytes
from omnideep.mapping.occupancy import GridSpec

__all__ = [
    "PLACE_COLORS",
    "occupancy_image",
    "semantic_image",
    "draw_trajectories",
    "write_png",
]

#: RGB per place class (figure 8.8).
PLACE_COLORS: dict[str, tuple[int, int, int]] = {
    "room": (40, 90, 230),
    "corridor": (220, 40, 40),
    "doorway": (40, 180, 60),
    "open_space": (235, 200, 30),
}

#: Grey of unknown cells.
_UNKNOWN_GREY = 160


def _upscale(img: np.ndarray, scale: int) -> np.ndarray:
    if scale < 1:
        raise ValueError(f"scale must be >= 1, got {scale}")
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1) if scale > 1 else img


def occupancy_image(
    occupancy: np.ndarray, observed: np.ndarray | None = None, scale: int = 1
) -> np.ndarray:
    """Occupancy probabilities as grey levels: free white, occupied black, unknown grey.

    Args:
        occupancy: ``(rows, cols)`` probabilities, ``[j, i]`` (row 0 at the bottom).
        observed: ``(rows, cols)`` bool known cells (default all).
        scale: pixels per cell.

    Returns:
        ``(rows * scale, cols * scale, 3)`` uint8 RGB.
    """
    occupancy = np.asarray(occupancy, dtype=np.float64)
    if occupancy.ndim != 2:
        raise ValueError(f"occupancy must be (rows, cols), got shape {occupancy.shape}")
    grey = np.rint(255.0 * (1.0 - np.clip(occupancy, 0.0, 1.0))).astype(np.uint8)
    if observed is not None:
        observed = np.asarray(observed, dtype=bool)
        if observed.shape != occupancy.shape:
            raise ValueError(
                f"observed must have occupancy's shape {occupancy.shape}, got {observed.shape}"
            )
        grey[~observed] = _UNKNOWN_GREY
    return _upscale(np.repeat(grey[::-1, :, None], 3, axis=2), scale)


def semantic_image(
    labels: np.ndarray,
    occupancy: np.ndarray | None = None,
    observed: np.ndarray | None = None,
    alpha: float = 0.7,
    scale: int = 1,
) -> np.ndarray:
    """Place labels coloured over the occupancy map (figure 8.8).

    Args:
        labels: ``(rows, cols)`` uint8 :data:`PLACE` ids, ``IGNORE`` for none.
        occupancy: optional ``(rows, cols)`` occupancy probabilities for the background
            (default white).
        observed: known cells of ``occupancy``.
        alpha: opacity of the colours.
        scale: pixels per cell.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        raise ValueError(f"labels must be (rows, cols), got shape {labels.shape}")
    if occupancy is None:
        base = np.full((*labels.shape, 3), 255, dtype=np.uint8)
    else:
        if np.shape(occupancy) != labels.shape:
            raise ValueError(
                f"occupancy must have labels' shape {labels.shape}, got {np.shape(occupancy)}"
            )
        base = occupancy_image(occupancy, observed)
    out = base.astype(np.float64)
    flipped = labels[::-1]
    for k, name in enumerate(PLACE):
        m = flipped == k
        out[m] = (1.0 - alpha) * out[m] + alpha * np.asarray(PLACE_COLORS[name], dtype=np.float64)
    bad = (flipped != IGNORE) & (flipped >= len(PLACE))
    if bad.any():
        raise ValueError(f"labels hold ids outside PLACE (0..{len(PLACE) - 1}) and IGNORE")
    return _upscale(np.rint(out).astype(np.uint8), scale)


def draw_trajectories(
    image: np.ndarray,
    spec: GridSpec,
    tracks: Mapping[str, np.ndarray] | Sequence[tuple[np.ndarray, tuple[int, int, int]]],
    scale: int = 1,
    thickness: int = 1,
) -> np.ndarray:
    """Draw world-frame paths over a map image (a copy).

    Args:
        image: ``(rows * scale, cols * scale, 3)`` uint8 RGB of ``spec`` (row 0 at the top).
        spec: the map grid.
        tracks: ``name -> (N, 2+)`` world ``x, y`` paths drawn in a fixed palette, or a
            sequence of ``(path, rgb)`` pairs.
        scale: the image's pixels per cell.
        thickness: line width, pixels.

    Returns:
        The image with the paths (start marked with a circle).
    """
    image = np.asarray(image)
    expected = (spec.rows * scale, spec.cols * scale, 3)
    if image.shape != expected:
        raise ValueError(f"image must be {expected} for this grid and scale, got {image.shape}")
    palette = [(0, 160, 255), (255, 120, 0), (200, 0, 200), (0, 200, 120)]
    pairs = (
        [(p, palette[k % len(palette)]) for k, p in enumerate(tracks.values())]
        if isinstance(tracks, Mapping)
        else list(tracks)
    )
    out = np.ascontiguousarray(image.copy())
    for path, color in pairs:
        path = np.asarray(path, dtype=np.float64)
        if path.ndim != 2 or path.shape[1] < 2:
            raise ValueError(f"a path must be (N, 2+) world metres, got {path.shape}")
        if len(path) == 0:
            continue
        u = (path[:, 0] - spec.origin[0]) / spec.resolution * scale
        v = (spec.rows - (path[:, 1] - spec.origin[1]) / spec.resolution) * scale
        pts = np.rint(np.stack([u, v], axis=1)).astype(np.int32).reshape(-1, 1, 2)
        color = tuple(int(c) for c in color)
        cv2.polylines(
            out, [pts], isClosed=False, color=color, thickness=thickness, lineType=cv2.LINE_AA
        )
        cv2.circle(out, tuple(int(c) for c in pts[0, 0]), max(2, 2 * thickness), color, -1)
    return out


def write_png(path: Path, rgb: np.ndarray) -> None:
    """Write an ``(H, W, 3)`` uint8 RGB image as PNG, atomically."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise ValueError(f"expected (H, W, 3) uint8 RGB, got {rgb.shape} {rgb.dtype}")
    ok, buf = cv2.imencode(".png", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    if not ok:
        raise RuntimeError(f"cv2 could not encode {path}")
    atomic_write_bytes(Path(path), buf.tobytes())
