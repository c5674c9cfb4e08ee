"""Online self-supervised free space with range-camera data (thesis 2.4).

Per frame, in named steps (:meth:`OnlineSelection.predict`):

1. **frontal_labels**: the frame's own range image labelled into floor / obstacle and
   projected into the omni view (:func:`omnideep.labels.rangecam.rangecam_labels`; depth
   only, never ground truth): the narrow frontal region both cameras see;
2. **validate** (every ``reselect_every`` = 5th frame): the labelled pixels are split into
   two halves by azimuth (left / right of their median azimuth); each candidate
   segmentation (:data:`CANDIDATES`) is trained on one half and scored on the other, and
   vice versa (two-fold cross-validation), by ``f = (2 FPR + FNR) / 3`` (eq. 2.4.1);
3. **segment**: the candidate with the lowest mean ``f`` is trained on all labelled pixels
   and applied to the whole omni view;
4. **median_filter**: a 5 x 5 median filter removes isolated pixels.

Candidates (table 2.2): histogram backprojection in hue-saturation or r-g with models of
floor only (``F``: floor where ``B_F >= 0.5``), floor and obstacles (``FO``: ``B_F > B_O``)
or floor, obstacles and background (``FOB``: ``B_F > max(B_O, B_B)``, background = pixels
above the horizon circle); marker-based watershed seeded with ``seed_fraction`` (1 %) of
the training pixels (plus as many obstacle markers above the horizon: ``background_seeds``,
our addition); region growing from the training pixels (floor where the floor
membership exceeds the obstacle membership). When a frame has no floor or no obstacle
label, the last frame's labels that had both are used.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, ClassVar

import cv2
import numpy as np

from omnideep.classes import IGNORE
from omnideep.frame import Frame

from ..interface import Baseline
from .histogram import backproject, colour_bins, colour_histogram
from .methods import freespace_outputs
from .omniview import omni_view
from .segmentation import Seeds, colour_gradient, region_growing_membership, watershed_segmentation

__all__ = ["CANDIDATES", "selection_error", "split_by_azimuth", "segment_candidate", "OnlineSelection"]

#: The segmentations the online method chooses among.
CANDIDATES: tuple[str, ...] = ("hs-F", "hs-FO", "hs-FOB", "rg-F", "rg-FO", "rg-FOB", "watershed", "region_growing")


def selection_error(pred_floor: np.ndarray, labels: np.ndarray, mask: np.ndarray) -> float:
    """Eq. 2.4.1 on the pixels of ``mask``: ``(2 FPR + FNR) / 3`` (a rate without pixels of its
    class counts 0). ``labels``: 1 floor, 0 obstacle."""
    gt = labels[mask] == 1
    pr = pred_floor[mask]
    neg, pos = int((~gt).sum()), int(gt.sum())
    fpr = float((pr & ~gt).sum()) / neg if neg else 0.0
    fnr = float((~pr & gt).sum()) / pos if pos else 0.0
    return (2.0 * fpr + fnr) / 3.0


def split_by_azimuth(labelled: np.ndarray, azimuth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two halves of the ``labelled`` pixels: left and right of their median azimuth."""
    if not labelled.any():
        return labelled.copy(), labelled.copy()
    # Measure azimuth about the labelled region's mean direction (no wrap at +-pi).
    mean = np.angle(np.exp(1j * azimuth[labelled]).mean())
    rel = np.angle(np.exp(1j * (azimuth - mean)))
    median = np.median(rel[labelled])
    return labelled & (rel >= median), labelled & (rel < median)


def segment_candidate(
    name: str, context: dict[str, Any], labels: np.ndarray, train: np.ndarray, rng: np.random.Generator,
    *, seed_fraction: float = 0.01, repetitions: int = 12, tolerance: int = 10, background_seeds: bool = True
) -> np.ndarray:
    """Floor map ``(H, W)`` bool of candidate ``name`` trained on the ``train`` pixels.

    Args:
        name: one of :data:`CANDIDATES`.
        context: per-frame data: ``cells_hs``, ``cells_rg``, ``hist_hs``, ``hist_rg``,
            ``valid``, ``above``, ``gradient``, ``smooth`` (see :meth:`OnlineSelection.context`).
        labels: ``(H, W)`` 1 floor, 0 obstacle, other values unlabelled.
        train: ``(H, W)`` bool, the training pixels.
        background_seeds: the watershed also gets as many obstacle markers drawn above the
            horizon circle as it has training seeds per class (without them, markers from the
            frontal sector alone flood the whole view).
    """
    valid = context["valid"]
    floor_train = train & (labels == 1)
    obst_train = train & (labels == 0)
    if name in CANDIDATES[:6]:
        space, models = name.split("-")
        cells, hist = context[f"cells_{space}"], context[f"hist_{space}"]

        def score(mask: np.ndarray) -> np.ndarray:
            return backproject(colour_histogram(cells, mask), hist, cells)

        b_floor = score(floor_train)
        if models == "F":
            return valid & (b_floor >= 0.5)
        rival = score(obst_train)
        if models == "FOB":
            rival = np.maximum(rival, score(context["above"]))
        return valid & (b_floor > rival)
    if name == "watershed":
        n = max(1, int(round(seed_fraction * int(train.sum()))))
        obstacle, n_obst = obst_train.copy(), n
        if background_seeds:  # as many markers again above the horizon (certainly not floor)
            above = np.flatnonzero(context["above"])
            if above.size:
                n_obst = min(n, int(obst_train.sum())) + min(n, above.size)
                obstacle.ravel()[rng.choice(above, min(n, above.size), replace=False)] = True
        seeds = Seeds(floor=floor_train, obstacle=obstacle, prob=np.full(valid.shape, 0.5, np.float32))
        _, floor = watershed_segmentation(context["gradient"], seeds, valid, rng, seeds_per_class=n, obstacle_seeds=n_obst)
        return valid & (floor > 0.5)
    if name == "region_growing":
        grow: Callable[[np.ndarray], np.ndarray] = lambda m: region_growing_membership(  # noqa: E731
            context["smooth"], m, valid, rng, repetitions=repetitions, tolerance=tolerance
        )
        mu_f, mu_o = grow(floor_train), grow(obst_train)
        return valid & (mu_f > mu_o)
    raise ValueError(f"unknown candidate {name!r} (known: {list(CANDIDATES)})")


class OnlineSelection(Baseline):
    """The online self-supervised free-space detector (see the module docstring).

    Args:
        reselect_every: frames between validations (thesis 5).
        median_size: median filter size, pixels (thesis 5).
        seed_fraction: share of the training pixels that seed the watershed (thesis 1 %).
        region_repetitions, region_tolerance: region growing settings.
        candidates: the candidates to choose among (default all of :data:`CANDIDATES`).
        background_seeds: watershed obstacle markers above the horizon too (see
            :func:`segment_candidate`).
        seed: random seed.
    """

    task: ClassVar[str] = "freespace"
    method: ClassVar[str] = "online"

    def __init__(
        self,
        reselect_every: int = 5,
        median_size: int = 5,
        seed_fraction: float = 0.01,
        region_repetitions: int = 12,
        region_tolerance: int = 10,
        candidates: list[str] | tuple[str, ...] = CANDIDATES,
        background_seeds: bool = True,
        seed: int = 0,
    ) -> None:
        bad = [c for c in candidates if c not in CANDIDATES]
        if bad or not candidates:
            raise ValueError(f"online: unknown candidates {bad} (known: {list(CANDIDATES)})")
        if reselect_every < 1 or median_size < 1 or median_size % 2 == 0 or not 0 < seed_fraction <= 1:
            raise ValueError(
                f"online: need reselect_every >= 1, odd median_size >= 1, 0 < seed_fraction <= 1; "
                f"got {reselect_every}, {median_size}, {seed_fraction}"
            )
        self.settings = {
            "reselect_every": int(reselect_every),
            "median_size": int(median_size),
            "seed_fraction": float(seed_fraction),
            "region_repetitions": int(region_repetitions),
            "region_tolerance": int(region_tolerance),
            "candidates": list(candidates),
            "background_seeds": bool(background_seeds),
            "seed": int(seed),
        }
        self.rig: dict[str, Any] | None = None
        self.reset()

    def config(self) -> dict[str, Any]:
        return dict(self.settings)

    def fit(self, data: Any) -> None:
        """Nothing is learned offline: keeps the dataset's rig (range camera extrinsics, omni
        camera) for the frontal labels at run time."""
        self.use_camera(data.manifest)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on another dataset's rig (omni camera and range camera; nothing is learned)."""
        try:
            self.rig = dict(manifest["config"]["rig"])
        except (KeyError, TypeError) as exc:
            raise ValueError(f"online: the dataset manifest has no rig entry ({exc})") from exc

    def get_state(self) -> dict[str, Any]:
        return {"rig": self.rig}

    def set_state(self, state: dict[str, Any]) -> None:
        self.rig = dict(state["rig"])
        self.reset()

    def reset(self) -> None:
        self.frame_count = 0
        self.selected: str | None = None
        self.errors: dict[str, float] = {}
        self.last_labels: np.ndarray | None = None
        self.rng = np.random.default_rng(self.settings["seed"])

    def _rig(self) -> Any:
        from omnideep.sim.simulator import RigConfig

        if self.rig is None:
            raise RuntimeError("online: predict before fit (no rig)")
        return RigConfig.from_dict(self.rig, source="online rig")

    def context(self, rgb: np.ndarray) -> dict[str, Any]:
        """Per-frame images every candidate reads."""
        rig = self._rig()
        view = omni_view(rig.omni_camera, rig.camera_height)
        ctx: dict[str, Any] = {"valid": view.valid, "above": view.above_horizon, "azimuth": view.azimuth}
        for space in ("hs", "rg"):
            cells = colour_bins(rgb, space)  # type: ignore[arg-type]
            ctx[f"cells_{space}"], ctx[f"hist_{space}"] = cells, colour_histogram(cells, view.valid)
        ctx["gradient"] = colour_gradient(rgb)
        ctx["smooth"] = cv2.GaussianBlur(rgb, (5, 5), 1.0)
        return ctx

    def frontal_labels(self, frame: Frame) -> np.ndarray:
        """Step 1: ``(H, W)`` uint8 floor (1) / obstacle (0) / unknown (255) from the range image."""
        from omnideep.labels.rangecam import rangecam_labels

        return rangecam_labels(frame, self._rig()).freespace

    def _segment(self, name: str, ctx: dict[str, Any], labels: np.ndarray, train: np.ndarray) -> np.ndarray:
        s = self.settings
        return segment_candidate(name, ctx, labels, train, self.rng, seed_fraction=s["seed_fraction"],
                                 repetitions=s["region_repetitions"], tolerance=s["region_tolerance"],
                                 background_seeds=s["background_seeds"])

    def predict(self, frame: Frame) -> dict[str, np.ndarray]:
        ctx = self.context(np.asarray(frame.omni_rgb))
        floor = self.select_and_segment(ctx, self.frontal_labels(frame))
        return freespace_outputs(floor.astype(np.float32), ctx["valid"])

    def usable_labels(self, ctx: dict[str, Any], labels: np.ndarray) -> np.ndarray:
        """This frame's frontal labels inside the annulus, or the last ones with both classes."""
        labels = np.where(ctx["valid"], labels, IGNORE)
        if (labels == 1).any() and (labels == 0).any():
            self.last_labels = labels
        elif self.last_labels is not None:
            labels = self.last_labels
        return labels

    def apply(self, name: str, ctx: dict[str, Any], labels: np.ndarray) -> np.ndarray:
        """Steps 3-4: candidate ``name`` trained on all labelled pixels, median filtered."""
        labelled = (labels == 0) | (labels == 1)
        floor = self._segment(name, ctx, labels, labelled)
        k = self.settings["median_size"]
        if k > 1:
            floor = cv2.medianBlur(floor.astype(np.uint8) * 255, k) > 127
        return floor & ctx["valid"]

    def select_and_segment(self, ctx: dict[str, Any], frontal: np.ndarray) -> np.ndarray:
        """Steps 2-4 on a frame's context and frontal labels: ``(H, W)`` bool floor."""
        labels = self.usable_labels(ctx, frontal)
        labelled = (labels == 0) | (labels == 1)
        if not labelled.any():  # nothing seen yet this sequence: call everything an obstacle
            self.frame_count += 1
            return np.zeros(ctx["valid"].shape, bool)
        # Step 2: validation and selection every reselect_every frames.
        if self.selected is None or self.frame_count % self.settings["reselect_every"] == 0:
            half_a, half_b = split_by_azimuth(labelled, ctx["azimuth"])
            self.errors = {}
            for name in self.settings["candidates"]:
                e_ab = selection_error(self._segment(name, ctx, labels, half_a), labels, half_b)
                e_ba = selection_error(self._segment(name, ctx, labels, half_b), labels, half_a)
                self.errors[name] = (e_ab + e_ba) / 2.0
            self.selected = min(self.errors, key=self.errors.__getitem__)
        self.frame_count += 1
        return self.apply(self.selected, ctx, labels)
