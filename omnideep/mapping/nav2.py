"""ROS ``map_server`` / nav2 maps: ``map.pgm`` plus ``map.yaml``.

The image is a binary PGM (P5) in ``trinary`` mode with ``negate: 0``: occupied cells are 0,
free cells 254 and unknown cells 205, the values ``map_saver`` writes. Row 0 of the image
is the top of the map (largest ``y``, docs/CONVENTIONS.md), so the grid's ``[j, i]`` array is
flipped upside down. The YAML holds ``image`` (relative to the YAML), ``mode``,
``resolution`` (metres per pixel), ``origin`` ``[x0, y0, yaw]`` (the lower-left pixel's
corner in the world frame), ``negate``, ``occupied_thresh`` and ``free_thresh``; a loader
reads a pixel ``v`` as occupancy ``(255 - v) / 255`` and calls it occupied above
``occupied_thresh``, free below ``free_thresh``, unknown between.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from omnideep.io import atomic_write_bytes, atomic_write_text
from omnideep.mapping.occupancy import GridSpec

__all__ = [
    "OCCUPIED",
    "FREE",
    "UNKNOWN",
    "Nav2Map",
    "trinary_image",
    "write_nav2_map",
    "read_nav2_map",
]

#: PGM values of the trinary image.
OCCUPIED, FREE, UNKNOWN = 0, 254, 205

#: Thresholds written to the YAML: 205 reads as (255 - 205) / 255 = 0.19608, just above
#: ``free_thresh``, hence unknown; 254 as 0.0039 (free) and 0 as 1.0 (occupied).
OCCUPIED_THRESH = 0.65
FREE_THRESH = 0.196


@dataclass(frozen=True)
class Nav2Map:
    """A map read back from ``map.yaml``.

    Attributes:
        image: ``(H, W)`` uint8 PGM pixels, row 0 at the top.
        occupancy: ``(H, W)`` int8 in the grid's ``[j, i]`` order (row 0 at the bottom):
            100 occupied, 0 free, -1 unknown (as ROS ``OccupancyGrid`` data).
        resolution: metres per pixel.
        origin: ``(x0, y0, yaw)``.
        meta: the YAML mapping.
    """

    image: np.ndarray
    occupancy: np.ndarray
    resolution: float
    origin: tuple[float, float, float]
    meta: dict


def trinary_image(
    occupancy: np.ndarray,
    observed: np.ndarray | None = None,
    occupied_thresh: float = OCCUPIED_THRESH,
    free_thresh: float = FREE_THRESH,
) -> np.ndarray:
    """The PGM image of an occupancy grid.

    Args:
        occupancy: ``(rows, cols)`` occupancy probabilities, ``[j, i]`` (row 0 at the bottom).
        observed: ``(rows, cols)`` bool known cells (default: all); others are unknown.
        occupied_thresh, free_thresh: a cell is occupied above / free below these.

    Returns:
        ``(rows, cols)`` uint8, row 0 at the top.
    """
    occupancy = np.asarray(occupancy, dtype=np.float64)
    if occupancy.ndim != 2:
        raise ValueError(f"occupancy must be (rows, cols), got shape {occupancy.shape}")
    known = (
        np.ones(occupancy.shape, dtype=bool)
        if observed is None
        else np.asarray(observed, dtype=bool)
    )
    if known.shape != occupancy.shape:
        raise ValueError(
            f"observed must have occupancy's shape {occupancy.shape}, got {known.shape}"
        )
    img = np.full(occupancy.shape, UNKNOWN, dtype=np.uint8)
    img[known & (occupancy > occupied_thresh)] = OCCUPIED
    img[known & (occupancy < free_thresh)] = FREE
    return np.ascontiguousarray(img[::-1])


def write_nav2_map(
    folder: Path,
    occupancy: np.ndarray,
    spec: GridSpec,
    observed: np.ndarray | None = None,
    name: str = "map",
    occupied_thresh: float = OCCUPIED_THRESH,
    free_thresh: float = FREE_THRESH,
) -> tuple[Path, Path]:
    """Write ``folder/<name>.pgm`` and ``folder/<name>.yaml`` atomically.

    Args:
        folder: output folder (created).
        occupancy: ``(rows, cols)`` occupancy probabilities on ``spec``.
        spec: the grid (resolution and origin).
        observed: known cells (default all).
        name: file stem.
        occupied_thresh, free_thresh: the classification thresholds (written to the YAML).

    Returns:
        The PGM and YAML paths.
    """
    if np.shape(occupancy) != spec.shape:
        raise ValueError(
            f"occupancy must have the grid's shape {spec.shape}, got {np.shape(occupancy)}"
        )
    if not 0.0 < free_thresh < occupied_thresh < 1.0:
        raise ValueError(
            f"need 0 < free_thresh < occupied_thresh < 1, got {free_thresh}, {occupied_thresh}"
        )
    folder = Path(folder)
    img = trinary_image(occupancy, observed, occupied_thresh, free_thresh)
    ok, buf = cv2.imencode(".pgm", img)
    if not ok:
        raise RuntimeError("cv2 could not encode the PGM")
    pgm, yml = folder / f"{name}.pgm", folder / f"{name}.yaml"
    atomic_write_bytes(pgm, buf.tobytes())
    meta = {
        "image": pgm.name,
        "mode": "trinary",
        "resolution": float(spec.resolution),
        "origin": [float(spec.origin[0]), float(spec.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": float(occupied_thresh),
        "free_thresh": float(free_thresh),
    }
    atomic_write_text(yml, yaml.safe_dump(meta, sort_keys=False))
    return pgm, yml


def read_nav2_map(yaml_path: Path) -> Nav2Map:
    """Load a ``map.yaml`` and its image as ``map_server`` would (trinary or scale, ``negate`` honoured).

    Raises:
        ValueError: a missing field or an unreadable image, naming the file.
    """
    yaml_path = Path(yaml_path)
    meta = yaml.safe_load(yaml_path.read_text())
    if not isinstance(meta, dict):
        raise ValueError(f"{yaml_path}: expected a mapping")
    missing = [
        k
        for k in ("image", "resolution", "origin", "occupied_thresh", "free_thresh")
        if k not in meta
    ]
    if missing:
        raise ValueError(f"{yaml_path}: missing field(s) {missing}")
    image_path = yaml_path.parent / str(meta["image"])
    img = cv2.imread(str(image_path), cv2.IMREAD_GRAYSCALE)
    if img is None:
        raise ValueError(f"{yaml_path}: cannot read the image {image_path}")
    p = (255.0 - img) / 255.0 if not meta.get("negate", 0) else img / 255.0
    occ = np.full(img.shape, -1, dtype=np.int8)
    occ[p > float(meta["occupied_thresh"])] = 100
    occ[p < float(meta["free_thresh"])] = 0
    origin = tuple(float(v) for v in meta["origin"])
    if len(origin) != 3:
        raise ValueError(f"{yaml_path}: origin must be [x, y, yaw], got {meta['origin']}")
    return Nav2Map(
        image=img,
        occupancy=occ[::-1].copy(),
        resolution=float(meta["resolution"]),
        origin=origin,
        meta=meta,
    )
