"""``omnideep calibrate``: calibrate a catadioptric camera from checkerboard corners.

Reads a corner JSON file (``../shared/realdata/ocamcalib-omni/corners/json/*.json`` layout),
fits the unified or the Scaramuzza model (``omnideep.geometry.calibration``), prints the
per-view reprojection error and writes the calibration JSON (its ``camera`` entry is what
``omnideep.geometry.camera.load_camera`` reads)::

    omnideep calibrate --corners VMRImagePts.json --model unified --out calib.json
    omnideep calibrate --corners imgParaPts.json --model unified --out calib.json \\
        --exclude imgMei_004 imgMei_008          # or --auto-exclude

Every view is kept unless ``--exclude`` or ``--auto-exclude`` says otherwise; views whose
RMS exceeds ``--outlier-factor`` times the median are flagged in the table and the JSON.
"""

from __future__ import annotations

import argparse
import io
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["configure", "run", "plot_reprojection"]


def configure(parser: argparse.ArgumentParser) -> None:
    """Add the ``calibrate`` options to ``parser``."""
    from omnideep.geometry.calibration import (
        DEFAULT_BOARD_UNIT_M,
        DEFAULT_OUTLIER_FACTOR,
        DEFAULT_SCARAMUZZA_DEGREE,
        MODELS,
    )

    parser.add_argument(
        "--corners",
        type=Path,
        required=True,
        metavar="FILE.json",
        help="corner file (a 'sets' list with image, image_points_uv_1based, board_points_xyz)",
    )
    parser.add_argument("--model", choices=MODELS, required=True, help="camera model to fit")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="CALIB.json",
        help="where to write the calibration JSON (atomically)",
    )
    parser.add_argument(
        "--exclude",
        nargs="+",
        default=[],
        metavar="NAME",
        help="views to leave out (image name, with or without extension)",
    )
    parser.add_argument(
        "--auto-exclude",
        action="store_true",
        help="drop the worst view while its RMS exceeds --outlier-factor x the median, refitting each time",
    )
    parser.add_argument(
        "--outlier-factor",
        type=float,
        default=DEFAULT_OUTLIER_FACTOR,
        metavar="K",
        help=f"flag (and with --auto-exclude drop) views above K x median RMS (default {DEFAULT_OUTLIER_FACTOR:g})",
    )
    parser.add_argument(
        "--image-size",
        type=int,
        nargs=2,
        metavar=("W", "H"),
        help="image size in pixels (default: from MANIFEST.tsv or the image files)",
    )
    parser.add_argument(
        "--images",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="folder holding the images (for their size and --figure); may repeat",
    )
    parser.add_argument(
        "--board-unit-m",
        type=float,
        default=DEFAULT_BOARD_UNIT_M,
        metavar="M",
        help=f"metres per unit of board_points_xyz (default {DEFAULT_BOARD_UNIT_M:g}: millimetres)",
    )
    parser.add_argument(
        "--degree",
        type=int,
        default=DEFAULT_SCARAMUZZA_DEGREE,
        help=f"Scaramuzza polynomial degree (default {DEFAULT_SCARAMUZZA_DEGREE})",
    )
    parser.add_argument(
        "--fix-xi",
        type=float,
        metavar="XI",
        help="unified model: hold xi at XI (e.g. 1 for a known paraboloid) instead of estimating it",
    )
    parser.add_argument(
        "--no-distortion", action="store_true", help="unified model: keep k1 = k2 = 0"
    )
    parser.add_argument(
        "--figure",
        type=Path,
        metavar="PNG",
        help="also write a figure of the reprojected corners over the images",
    )


def _print_table(result: Any) -> None:
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"{result.model} calibration of {Path(result.corners_file or 'corners').name}"
    )
    table.add_column("image")
    table.add_column("points", justify="right")
    table.add_column("rms px", justify="right")
    table.add_column("status")
    for v in result.per_image:
        status = (
            f"[red]outlier (> {result.outlier_factor:g} x median)[/red]" if v.outlier else "used"
        )
        table.add_row(v.image, str(v.points), f"{v.rms_px:.3f}", status)
    for e in result.excluded:
        table.add_row(
            e.image, str(e.points), f"{e.rms_px:.3f}", f"[yellow]excluded: {e.reason}[/yellow]"
        )
    console = Console()
    console.print(table)
    console.print(
        f"rms_px = {result.rms_px:.4f} over {sum(v.points for v in result.per_image)} corners "
        f"of {len(result.per_image)} views"
    )


def plot_reprojection(
    result: Any, corners: Any, out: Path, image_dirs: list[Path] | tuple[Path, ...] = ()
) -> None:
    """Write a PNG: one view's full image, then a crop per view with observed corners (green
    circles), reprojected corners (red crosses) and residuals magnified 20 x (yellow).

    Views whose image is not found are drawn on a blank background.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image

    from omnideep.geometry.calibration import locate_image, reproject
    from omnideep.io import atomic_write_bytes

    by_name = {v.image: v for v in corners.views}
    entries = [
        (v.image, v.rms_px, v.rotation_vector + v.translation_m, "outlier" if v.outlier else "")
        for v in result.per_image
    ]
    entries += [
        (e.image, e.rms_px, e.rotation_vector + e.translation_m, "excluded")
        for e in result.excluded
    ]
    entries.sort(key=lambda e: corners.names.index(e[0]))

    def load(name: str) -> np.ndarray | None:
        path = locate_image(corners.path, name, image_dirs)
        if path is None:
            return None
        with Image.open(path) as im:
            return np.asarray(im.convert("L"))

    cols = 5
    rows = math.ceil(len(entries) / cols)
    fig = plt.figure(figsize=(3.0 * cols + 4.5, 2.9 * rows + 0.6), dpi=80)
    grid = fig.add_gridspec(rows, cols + 2)
    magnify = 20.0
    for k, (name, rms, pose, flag) in enumerate(entries):
        view = by_name[name]
        pred = reproject(result.camera, view, pose)
        obs = view.image_points
        image = load(name)
        if k == 0:  # the first view in full, to show where the board sits in the mirror image
            ax0 = fig.add_subplot(grid[:, :2])
            if image is not None:
                ax0.imshow(image, cmap="gray", vmin=0, vmax=255)
            ax0.plot(obs[:, 0], obs[:, 1], "o", ms=2, mfc="none", mec="lime")
            ax0.set_title(f"{name} (full frame)", fontsize=9)
            ax0.set_axis_off()
        ax = fig.add_subplot(grid[k // cols, 2 + k % cols])
        lo, hi = obs.min(0) - 25, obs.max(0) + 25
        if image is not None:
            ax.imshow(image, cmap="gray", vmin=0, vmax=255)
        ax.plot(obs[:, 0], obs[:, 1], "o", ms=5, mfc="none", mec="lime", mew=1.0)
        ax.plot(pred[:, 0], pred[:, 1], "+", ms=5, color="red", mew=1.0)
        tip = obs + magnify * (pred - obs)
        for a, b in zip(obs, tip, strict=True):
            ax.plot([a[0], b[0]], [a[1], b[1]], "-", color="yellow", lw=0.8)
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(hi[1], lo[1])
        ax.set_title(
            f"{Path(name).stem}: {rms:.2f} px" + (f" ({flag})" if flag else ""),
            fontsize=9,
            color="red" if flag else "black",
        )
        ax.set_axis_off()
    used = len(result.per_image)
    fig.suptitle(
        f"{Path(corners.path).name}, {result.model} model: rms {result.rms_px:.3f} px over {used} views"
        f"{f', {len(result.excluded)} excluded' if result.excluded else ''}. "
        f"Green: detected corners, red: reprojected, yellow: residual x {magnify:g}",
        fontsize=10,
    )
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    # A 64-colour palette keeps the figure small (photographic crops compress poorly).
    buf.seek(0)
    with Image.open(buf) as im:
        small = im.convert("RGB").quantize(colors=64)
    out_buf = io.BytesIO()
    small.save(out_buf, format="PNG", optimize=True)
    atomic_write_bytes(out, out_buf.getvalue())


def run(args: argparse.Namespace) -> int:
    """Calibrate, print the per-view table and write ``--out``. Returns 0, or 2 on bad input."""
    from omnideep.geometry.calibration import calibrate, find_image_size, read_corners

    try:
        corners = read_corners(args.corners, board_unit_m=args.board_unit_m)
        size = tuple(args.image_size) if args.image_size else find_image_size(corners, args.images)
        if size is None:
            raise ValueError(
                f"{args.corners}: image size unknown (no MANIFEST.tsv or image files found); "
                "pass --image-size W H or --images DIR"
            )
        result = calibrate(
            corners,
            args.model,
            size,
            exclude=args.exclude,
            auto_exclude=args.auto_exclude,
            outlier_factor=args.outlier_factor,
            degree=args.degree,
            fixed_xi=args.fix_xi,
            distortion=not args.no_distortion,
        )
    except (ValueError, OSError) as e:
        print(f"omnideep calibrate: error: {e}", file=sys.stderr)
        return 2
    result.save(args.out)
    _print_table(result)
    print(f"wrote {args.out}")
    if args.figure is not None:
        plot_reprojection(result, corners, args.figure, args.images)
        print(f"wrote {args.figure}")
    return 0
