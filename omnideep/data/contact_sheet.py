"""The preview figure: one row per frame with every view a person checks a dataset by.

Columns: the omni RGB image; range along each ray (metres); semantic and layout classes
over the image; the polar panorama and the metric bird's-eye view of the RGB image (through
:mod:`omnideep.geometry.panorama` / :mod:`omnideep.geometry.birdseye` and the dataset's camera);
and the building's top-down place map with the sequence's path and the robot's pose. Legends
for every class colour sit under the rows. Drawn with matplotlib's Agg canvas (no display).
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from omnideep.classes import IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.data.manifest import FloorPlan
from omnideep.frame import Frame
from omnideep.geometry.camera import CameraModel
from omnideep.io import atomic_write_bytes

__all__ = [
    "SEMANTIC_COLORS",
    "LAYOUT_COLORS",
    "PLACE_COLORS",
    "colorize",
    "elevation_band",
    "contact_sheet",
    "write_contact_sheet",
    "Preview",
    "select_diverse",
    "preview_from_config",
    "preview_from_dataset",
]

#: RGB in [0, 1] per class id.
SEMANTIC_COLORS = np.array(
    [
        [0.20, 0.80, 0.25],  # floor
        [0.20, 0.45, 0.95],  # vertical
        [0.95, 0.45, 0.10],  # clutter
        [0.75, 0.35, 0.85],  # ceiling
        [0.15, 0.15, 0.15],  # void
    ]
)
LAYOUT_COLORS = np.array(
    [
        [0.90, 0.20, 0.20],  # plane-x
        [0.20, 0.75, 0.25],  # plane-y
        [0.25, 0.40, 0.95],  # plane-z
    ]
)
PLACE_COLORS = np.array(
    [
        [0.96, 0.80, 0.52],  # room
        [0.55, 0.78, 0.96],  # corridor
        [0.92, 0.30, 0.62],  # doorway
        [0.60, 0.88, 0.55],  # open_space
    ]
)
assert len(SEMANTIC_COLORS) == len(SEMANTIC) and len(LAYOUT_COLORS) == len(LAYOUT)
assert len(PLACE_COLORS) == len(PLACE)

#: Opacity of class colours over the RGB image.
OVERLAY_ALPHA = 0.55
#: Bird's-eye view: half-width of the square around the robot (metres) and cell size (metres).
BIRDSEYE_HALF_M = 4.0
BIRDSEYE_RES_M = 0.04


def colorize(labels: np.ndarray, colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Class ids ``(H, W)`` -> RGB ``(H, W, 3)`` in [0, 1] and a mask of labelled pixels."""
    known = labels < len(colors)
    rgb = colors[np.where(known, labels, 0)]
    rgb[~known] = 0.0
    return rgb, known & (labels != IGNORE)


def _overlay(rgb: np.ndarray, labels: np.ndarray, valid: np.ndarray, colors: np.ndarray) -> np.ndarray:
    base = rgb.astype(np.float64) / 255.0
    color, labelled = colorize(labels, colors)
    mask = (labelled & valid)[..., None]
    out = np.where(mask, (1 - OVERLAY_ALPHA) * base + OVERLAY_ALPHA * color, 0.35 * base)
    return np.clip(out, 0.0, 1.0)


def elevation_band(camera: CameraModel) -> tuple[float, float]:
    """Elevations (radians) seen at the inner and outer radius of the camera's annulus.

    Returns:
        ``(elevation_min, elevation_max)``; the omni camera looks down its ``z`` axis, so a
        pixel at angle ``theta`` from the axis has elevation ``theta - pi/2``.
    """
    ann = camera.annulus
    r_out = min(ann.r_max, ann.cx + 0.5, ann.width - 0.5 - ann.cx, ann.cy + 0.5, ann.height - 0.5 - ann.cy)
    r_in = max(ann.r_min, 1.0)
    pix = torch.tensor([[ann.cx + r_in, ann.cy], [ann.cx + r_out - 0.5, ann.cy]], dtype=torch.float64)
    rays = camera.unproject(pix)
    theta = torch.acos(rays[:, 2].clamp(-1.0, 1.0))
    e = (theta - math.pi / 2).tolist()
    return min(e), max(e)


def _warp(warp: torch.nn.Module, rgb: np.ndarray) -> np.ndarray:
    x = torch.from_numpy(rgb.astype(np.float32) / 255.0).permute(2, 0, 1)[None]
    with torch.no_grad():
        y = warp(x)[0].permute(1, 2, 0).numpy()
    return np.clip(y, 0.0, 1.0)


def _place_image(plan: FloorPlan) -> np.ndarray:
    """RGB of the floor plan: place colours on free floor, darker where blocked, white outside."""
    rgb, placed = colorize(plan.place_map, PLACE_COLORS)
    rgb = np.where(placed[..., None], rgb, 1.0)
    blocked = placed & ~plan.free_map
    rgb[blocked] *= 0.45
    return rgb


def contact_sheet(
    frames: Sequence[Frame],
    *,
    camera: CameraModel,
    camera_height: float,
    floor_plans: Mapping[int, FloorPlan],
    frame_buildings: Sequence[int],
    paths: Mapping[int, np.ndarray] | None = None,
    title: str = "",
):
    """Build the contact-sheet figure.

    Args:
        frames: the frames to show, one row each (their omni images of ``camera``'s size).
        camera: the omni camera the frames were taken with.
        camera_height: its viewpoint above the floor, metres (for the bird's-eye view).
        floor_plans: building number -> floor plan.
        frame_buildings: building number of each frame.
        paths: optional sequence number -> ``(P, 3)`` poses to draw as the robot's path.
        title: figure title.

    Returns:
        A ``matplotlib.figure.Figure`` (Agg canvas).
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.patches import Patch

    from omnideep.geometry.birdseye import BirdsEyeWarp
    from omnideep.geometry.panorama import PolarPanoramaWarp

    if not frames:
        raise ValueError("contact_sheet needs at least one frame")
    if len(frame_buildings) != len(frames):
        raise ValueError(f"frame_buildings has {len(frame_buildings)} entries for {len(frames)} frames")
    h, w = camera.height, camera.width
    for i, f in enumerate(frames):
        if f.omni_rgb.shape != (h, w, 3):
            raise ValueError(f"frame {i}: omni_rgb is {f.omni_rgb.shape}, the camera gives ({h}, {w}, 3)")

    e_min, e_max = elevation_band(camera)
    pano_w = max(128, w)
    pano_h = max(24, int(round(pano_w * (e_max - e_min) / (2 * math.pi))))
    pano = PolarPanoramaWarp(camera, height=pano_h, width=pano_w, elevation_min=e_min, elevation_max=e_max)
    cells = int(round(2 * BIRDSEYE_HALF_M / BIRDSEYE_RES_M))
    bev = BirdsEyeWarp(camera, camera_height=camera_height, size=(cells, cells), resolution=BIRDSEYE_RES_M)

    valid_ranges = [f.omni_range[f.omni_valid & (f.omni_range > 0)] for f in frames]
    vmax = max([float(np.percentile(r, 98)) for r in valid_ranges if r.size] or [1.0])

    n = len(frames)
    widths = [1.0, 1.0, 1.0, 1.0, 2.6, 1.0, 1.25]
    fig = Figure(figsize=(sum(widths) * 2.25, n * 2.45 + 1.35), dpi=110)
    FigureCanvasAgg(fig)
    top = 1.0 - 0.55 / fig.get_figheight()
    bottom = 1.0 / fig.get_figheight()
    left = 0.5 / fig.get_figwidth()
    grid = fig.add_gridspec(n, len(widths), width_ratios=widths, left=left, right=0.995,
                            top=top, bottom=bottom, wspace=0.08, hspace=0.28)
    columns = ["omni RGB", "range along ray", "semantic", "layout (robot frame)",
               "polar panorama (behind | left | forward | right | behind)",
               f"bird's-eye ({2 * BIRDSEYE_HALF_M:.0f} m, forward up)", "map: place, path, pose"]
    range_image = None
    for row, (frame, building) in enumerate(zip(frames, frame_buildings, strict=True)):
        valid = frame.omni_valid.astype(bool)
        axes = [fig.add_subplot(grid[row, c]) for c in range(len(widths))]
        for ax in axes:
            ax.set_xticks([])
            ax.set_yticks([])
        if row == 0:
            for ax, name in zip(axes, columns, strict=True):
                ax.set_title(name, fontsize=8.5)
        place = PLACE[frame.place] if frame.place < len(PLACE) else "?"
        axes[0].set_ylabel(f"seq {frame.sequence} frame {frame.index}, building {building}\n"
                           f"t = {frame.time:.1f} s, place: {place}", fontsize=8)
        axes[0].imshow(frame.omni_rgb, interpolation="nearest")
        rng = np.where(valid & (frame.omni_range > 0), frame.omni_range, np.nan)
        range_image = axes[1].imshow(rng, cmap="turbo", vmin=0.0, vmax=vmax, interpolation="nearest")
        axes[1].set_facecolor("black")
        axes[2].imshow(_overlay(frame.omni_rgb, frame.omni_semantic, valid, SEMANTIC_COLORS), interpolation="nearest")
        axes[3].imshow(_overlay(frame.omni_rgb, frame.omni_layout, valid, LAYOUT_COLORS), interpolation="nearest")
        axes[4].imshow(_warp(pano, frame.omni_rgb), aspect="auto", interpolation="bilinear")
        axes[4].axvline(pano_w / 2 - 0.5, color="w", lw=0.6, ls=":")
        axes[5].imshow(_warp(bev, frame.omni_rgb), interpolation="bilinear")
        axes[5].plot([(cells - 1) / 2], [(cells - 1) / 2], marker="^", color="red", ms=5)
        _draw_map(axes[6], floor_plans.get(building), frame, (paths or {}).get(frame.sequence))

    cax = fig.add_axes((0.30, 0.35 / fig.get_figheight(), 0.12, 0.12 / fig.get_figheight()))
    cb = fig.colorbar(range_image, cax=cax, orientation="horizontal")
    cb.set_label("range [m]", fontsize=8)
    cb.ax.tick_params(labelsize=7)
    legends = [
        ("semantic", SEMANTIC, SEMANTIC_COLORS, 0.45),
        ("layout", LAYOUT, LAYOUT_COLORS, 0.66),
        ("place", PLACE, PLACE_COLORS, 0.82),
    ]
    for name, names, colors, x in legends:
        handles = [Patch(facecolor=c, edgecolor="k", lw=0.4, label=lab) for lab, c in zip(names, colors, strict=True)]
        fig.legend(handles=handles, title=name, loc="lower left", bbox_to_anchor=(x, 0.0), ncol=len(names),
                   fontsize=7.5, title_fontsize=8, frameon=False, handlelength=1.2, columnspacing=0.8)
    if title:
        fig.suptitle(title, fontsize=10, y=1.0 - 0.12 / fig.get_figheight(), va="top")
    return fig


def _draw_map(ax, plan: FloorPlan | None, frame: Frame, path: np.ndarray | None) -> None:
    if plan is None:
        ax.text(0.5, 0.5, "no floor plan", ha="center", va="center", transform=ax.transAxes, fontsize=8)
        return
    ax.imshow(_place_image(plan), origin="lower", extent=plan.extent, interpolation="nearest")
    if path is not None and len(path) > 1:
        ax.plot(path[:, 0], path[:, 1], color="k", lw=0.8, alpha=0.7)
    x, y, yaw = (float(v) for v in frame.pose)
    span = max(plan.extent[1] - plan.extent[0], plan.extent[3] - plan.extent[2])
    arrow = 0.06 * span
    ax.annotate("", xy=(x + arrow * math.cos(yaw), y + arrow * math.sin(yaw)), xytext=(x, y),
                arrowprops={"arrowstyle": "-|>", "color": "red", "lw": 1.6, "mutation_scale": 10})
    ax.plot([x], [y], marker="o", ms=6, mfc="red", mec="k", mew=0.8)
    ax.set_xlim(plan.extent[0], plan.extent[1])
    ax.set_ylim(plan.extent[2], plan.extent[3])
    ax.set_aspect("equal")


def write_contact_sheet(path: Path, frames: Sequence[Frame], **kwargs) -> Path:
    """Draw :func:`contact_sheet` (same keyword arguments) and write it as PNG, atomically."""
    fig = contact_sheet(frames, **kwargs)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", metadata={"Software": None})
    atomic_write_bytes(Path(path), buf.getvalue())
    return Path(path)


# --------------------------------------------------------------------------------------
# what to show
# --------------------------------------------------------------------------------------


@dataclass
class Preview:
    """Everything :func:`contact_sheet` draws (its keyword arguments plus the frames)."""

    frames: list[Frame]
    camera: CameraModel
    camera_height: float
    floor_plans: dict[int, FloorPlan]
    frame_buildings: list[int]
    paths: dict[int, np.ndarray]
    title: str

    def write(self, path: Path) -> Path:
        """Draw and write the sheet as PNG."""
        return write_contact_sheet(
            path,
            self.frames,
            camera=self.camera,
            camera_height=self.camera_height,
            floor_plans=self.floor_plans,
            frame_buildings=self.frame_buildings,
            paths=self.paths,
            title=self.title,
        )


def select_diverse(places: np.ndarray, groups: np.ndarray, n: int) -> list[int]:
    """Pick ``n`` of ``M`` candidate frames that show every place category and many sequences.

    Steps: (1) for each place category present, the middle candidate of that category from a
    sequence (``groups``) not picked yet, if any; (2) fill up with the candidate farthest (in
    scan order) from every pick, preferring unpicked sequences.

    Args:
        places: ``(M,)`` place id of each candidate, in scan order.
        groups: ``(M,)`` sequence number of each candidate.
        n: how many to pick.

    Returns:
        Candidate indices in scan order (fewer than ``n`` only if ``M < n``).
    """
    places, groups = np.asarray(places), np.asarray(groups)
    picks: list[int] = []
    for p in range(len(PLACE)):
        if len(picks) >= n:
            break
        cand = np.flatnonzero(places == p)
        fresh = cand[~np.isin(groups[cand], groups[picks])] if picks else cand
        pool = fresh if fresh.size else cand
        if pool.size:
            picks.append(int(pool[pool.size // 2]))
    while len(picks) < min(n, len(places)):
        rest = np.setdiff1d(np.arange(len(places)), picks)
        fresh = rest[~np.isin(groups[rest], groups[picks])] if picks else rest
        pool = fresh if fresh.size else rest
        dist = np.min(np.abs(pool[:, None] - np.asarray(picks)[None, :]), axis=1) if picks else -pool
        picks.append(int(pool[int(np.argmax(dist))]))
    return sorted(picks)


def _title(split: str, seed: int, camera: CameraModel, camera_height: float, styles: Sequence[str]) -> str:
    xi = getattr(camera, "xi", None)
    mirror = f", xi {xi:g}" if xi is not None else ""
    return (
        f"split '{split}' (seed {seed}): {camera.width}x{camera.height} omni camera{mirror} at "
        f"{camera_height:g} m; styles {', '.join(styles)}"
    )


def preview_from_config(config: Any, n: int = 6, *, nthreads: int = 0) -> Preview:
    """Simulate ``n`` frames of a split config (the very frames ``generate`` writes), chosen
    by :func:`select_diverse` from the first sequences."""
    from omnideep.data.generate import SplitWorld, plan_dataset

    plan = plan_dataset(config)
    sequences = plan.sequences[: max(2 * n, 4)]
    world = SplitWorld(config, nthreads=nthreads, cache=len(sequences))
    trajectories, places, groups, index = {}, [], [], []
    for seq in sequences:
        tr = world.trajectory(seq)
        trajectories[seq.index] = tr
        k = np.arange(seq.frames)
        places.append(np.asarray(world.building(seq.building).place_at(tr.poses[k, :2])))
        groups.append(np.full(seq.frames, seq.index))
        index.append(k)
    places_a, groups_a, index_a = np.concatenate(places), np.concatenate(groups), np.concatenate(index)
    frames, buildings, plans = [], [], {}
    for c in select_diverse(places_a, groups_a, n):
        seq = plan.sequences[int(groups_a[c])]
        k = int(index_a[c])
        frames.append(next(world.frames(seq, k, k + 1)))
        buildings.append(seq.building)
        plans.setdefault(seq.building, FloorPlan.from_building(world.building(seq.building)))
    paths = {s: trajectories[s].poses[: plan.sequences[s].frames] for s in {f.sequence for f in frames}}
    rig = config.rig
    return Preview(frames, rig.camera, rig.camera_height, plans, buildings, paths,
                   _title(config.name, config.seed, rig.camera, rig.camera_height, config.styles))


#: Shards a dataset preview scans at most (evenly spaced over the dataset).
PREVIEW_MAX_SHARDS = 32


def preview_from_dataset(root: Path, n: int = 6) -> Preview:
    """``n`` frames of the dataset at ``root`` chosen by :func:`select_diverse` (no simulation)."""
    from omnideep.data.manifest import read_floor_plan, read_manifest
    from omnideep.data.shards import read_npz_entries, read_shard
    from omnideep.geometry.camera import camera_from_dict

    root = Path(root)
    manifest = read_manifest(root)
    rows = [s for s in manifest["shards"] if (root / s["file"]).is_file()]
    if not rows:
        raise ValueError(f"{root}: no shard files to preview")
    take = np.unique(np.linspace(0, len(rows) - 1, min(len(rows), PREVIEW_MAX_SHARDS)).round().astype(int))
    places, groups, where, poses = [], [], [], {}
    for r in (rows[i] for i in take):
        small = read_npz_entries(root / r["file"], ["place", "sequence", "pose"])
        places.append(small["place"])
        groups.append(small["sequence"])
        where += [(r["file"], i) for i in range(len(small["place"]))]
        for s in np.unique(small["sequence"]):
            poses.setdefault(int(s), []).append(small["pose"][small["sequence"] == s])
    picks = select_diverse(np.concatenate(places), np.concatenate(groups), n)
    cache: dict[str, list[Frame]] = {}
    frames = []
    for c in picks:
        file, i = where[c]
        if file not in cache:
            cache[file] = read_shard(root / file)
        frames.append(cache[file][i])
    seq_building = {s["index"]: s["building"] for s in manifest["sequences"]}
    buildings = [int(seq_building[f.sequence]) for f in frames]
    by_index = {b["index"]: b for b in manifest["buildings"]}
    plans = {b: read_floor_plan(root / by_index[b]["file"]) for b in sorted(set(buildings))}
    paths = {s: np.concatenate(poses[s]) for s in {f.sequence for f in frames}}
    camera = camera_from_dict(manifest["camera"], source=f"{root}/manifest.json camera")
    height = float(manifest["rig"]["camera_height"])
    styles = sorted({b["style"] for b in manifest["buildings"]})
    return Preview(frames, camera, height, plans, buildings, paths,
                   _title(manifest["split"], manifest["seed"], camera, height, styles) + f" — {root}")
