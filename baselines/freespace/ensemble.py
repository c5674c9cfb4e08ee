"""The ensemble of experts for free space (thesis 2.3, fig. 2.1), run frame by frame.

One :class:`ExpertEnsemble` holds five naive Bayes experts and four combiners:

- experts (:data:`EXPERTS`): ``backprojection`` (four backprojections: floor and obstacle
  models in hue-saturation and normalised r-g), ``watershed`` (the class of the pixel's
  watershed region), ``region_growing`` (floor and obstacle memberships of eq. 2.3.4),
  ``graph`` (the previous frame's floor score of the pixel's Felzenszwalb region) and
  ``sonar`` (inverse sonar model); region growing and graph segmentation are fused with the
  four line features (``lines_*`` settings);
- combiners (:data:`COMBINERS`): ``stacked``, ``bks``, ``median``, ``majority``.

Per frame, in named steps (:meth:`ExpertEnsemble.step`):

1. **colour**: hue-saturation and r-g histogram cells, the frame's histograms;
2. **observe_obstacles**: the obstacle memories take the histogram of the pixels above the
   horizon circle;
3. **backprojection**: each class scored by its best stored model (eq. 3.3.5);
4. **seeds**: the confident pixels of the previous frame's combined output (the driver,
   stacked generalisation); at the start of a sequence those of this frame's backprojection
   expert; plus the reference floor band ahead of the robot (``floor_reference``);
5. **segmentations**: watershed, region growing, graph, lines, sonar features;
6. **experts** and **combiners**: every expert's P(floor), then the combiners';
7. **observe_floor**: the floor memories take the histogram of the driver's confident floor
   pixels (and of the reference floor band ahead of the robot, ``floor_reference``); the
   driver's output becomes the next frame's seeds.

Training (:meth:`ExpertEnsemble.fit`) runs the same steps along the training sequences with
the previous frame's *targets* as seeds and its labelled floor as the floor observation
(teacher forcing), samples labelled pixels, fits the experts, and trains stacked
generalisation and BKS on held-out expert outputs (T-block scheme). The memories start each
sequence from the mean training histograms of floor and of above-horizon pixels.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import asdict, dataclass
from typing import Any

import cv2
import numpy as np
from rich.progress import Progress

from omnideep.classes import IGNORE
from omnideep.config import check_fields, config_from_dict
from omnideep.frame import Frame

from .bayes import NaiveBayes
from .combiners import (
    BehaviourKnowledgeSpace,
    StackedGeneralisation,
    majority_vote,
    median_rule,
    t_block_outputs,
)
from .histogram import ModelMemory, colour_bins, colour_histogram
from .lines import LineConfig, line_features, line_segments
from .omniview import OmniView, omni_view
from .segmentation import (
    Seeds,
    colour_gradient,
    confident_seeds,
    graph_segmentation,
    region_growing_membership,
    watershed_segmentation,
)
from .sonar import sonar_features

__all__ = ["EXPERTS", "COMBINERS", "EnsembleConfig", "FrameOutput", "ExpertEnsemble", "view_from_manifest"]

EXPERTS: tuple[str, ...] = ("backprojection", "watershed", "region_growing", "graph", "sonar")
COMBINERS: tuple[str, ...] = ("stacked", "bks", "median", "majority")
_MEMORIES = ("floor_hs", "obstacle_hs", "floor_rg", "obstacle_rg")


@dataclass(frozen=True)
class EnsembleConfig:
    """Settings of the ensemble (thesis values where it gives them).

    Attributes:
        bins: histogram cells per axis (32).
        alpha: EMA factor of the colour models (0.6).
        new_model_below: histogram intersection that starts a new model (0.4).
        max_unused: frames after which an unmatched model is dropped (30).
        floor_models, obstacle_models: memory capacities (2, 5).
        seed_confidence: P(class) from which a pixel of the previous frame is a seed.
        watershed_seeds: markers drawn per class.
        region_repetitions: ``N_i`` region growings per class.
        region_tolerance: flood-fill colour range per channel (grey levels).
        graph_scale: Felzenszwalb scale.
        lines_watershed, lines_region_growing, lines_graph: fuse the four line features into
            that expert (thesis table 2.1 has both variants; the ensemble uses lines with
            region growing and graph segmentation).
        pixels_per_frame: labelled pixels sampled per training frame.
        sonar_max_range: metres (the rig's sonar range; set from the dataset at fit).
        floor_reference: our addition: the floor just ahead of the robot (ground distance in
            ``reference_distance`` metres, within ``reference_half_angle_deg`` of forward),
            where a robot driving forward almost always sees floor, joins the floor seeds and
            the floor models' observation every frame. Without it, a floor colour the
            training priors do not know is never detected and so never learned (the seeds
            and floor models only come from the ensemble's own confident floor).
        seed: random seed of seeds and sampling.
    """

    bins: int = 32
    alpha: float = 0.6
    new_model_below: float = 0.4
    max_unused: int = 30
    floor_models: int = 2
    obstacle_models: int = 5
    seed_confidence: float = 0.85
    watershed_seeds: int = 60
    region_repetitions: int = 12
    region_tolerance: int = 10
    graph_scale: float = 120.0
    lines_watershed: bool = False
    lines_region_growing: bool = True
    lines_graph: bool = True
    pixels_per_frame: int = 1500
    sonar_max_range: float = 5.0
    floor_reference: bool = True
    reference_distance: tuple[float, float] = (0.45, 0.9)
    reference_half_angle_deg: float = 30.0
    seed: int = 0

    def __post_init__(self) -> None:
        check_fields(
            self,
            {
                "bins": 2 <= self.bins <= 256,
                "alpha": 0 < self.alpha <= 1,
                "new_model_below": 0 <= self.new_model_below <= 1,
                "max_unused": self.max_unused >= 1,
                "floor_models": self.floor_models >= 1,
                "obstacle_models": self.obstacle_models >= 1,
                "seed_confidence": 0.5 < self.seed_confidence < 1,
                "watershed_seeds": self.watershed_seeds >= 1,
                "region_repetitions": self.region_repetitions >= 1,
                "region_tolerance": 0 <= self.region_tolerance <= 255,
                "graph_scale": self.graph_scale > 0,
                "pixels_per_frame": self.pixels_per_frame >= 10,
                "sonar_max_range": self.sonar_max_range > 0,
                "reference_distance": 0 <= self.reference_distance[0] < self.reference_distance[1],
                "reference_half_angle_deg": 0 < self.reference_half_angle_deg <= 180,
            },
        )

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "ensemble config") -> EnsembleConfig:
        return config_from_dict(cls, data, source=source)


@dataclass
class FrameOutput:
    """What one step produced (``(H, W)`` maps unless noted).

    Attributes:
        prob: name (expert or combiner) -> P(floor) float32 (0.5 outside the annulus).
        backprojection: ``(H, W, 4)`` floor-hs, obstacle-hs, floor-rg, obstacle-rg (eq. 3.3.5).
        membership: ``(H, W, 2)`` region-growing membership of floor and obstacle (eq. 2.3.4).
        watershed_regions, graph_regions: int32 region ids.
        valid: the annulus.
    """

    prob: dict[str, np.ndarray]
    backprojection: np.ndarray
    membership: np.ndarray
    watershed_regions: np.ndarray
    graph_regions: np.ndarray
    valid: np.ndarray


def view_from_manifest(manifest: dict[str, Any]) -> tuple[dict[str, Any], float, float]:
    """``(camera dict, camera height m, sonar max range m)`` of a dataset manifest."""
    try:
        camera = dict(manifest["camera"])
        rig = manifest["config"]["rig"]
        height = float(rig["camera_height"])
        sonar_range = float(rig.get("sonar", {}).get("max_range", 5.0))
    except (KeyError, TypeError) as exc:
        raise ValueError(f"dataset manifest lacks the camera or rig entry {exc}") from exc
    return camera, height, sonar_range


def _targets_prob(freespace: np.ndarray) -> np.ndarray:
    return np.where(freespace == IGNORE, 0.5, freespace == 1).astype(np.float32)


class ExpertEnsemble:
    """Experts, combiners and the per-sequence state (see the module docstring)."""

    def __init__(self, config: EnsembleConfig = EnsembleConfig()) -> None:
        self.config = config
        self.lines = LineConfig()
        self.experts: dict[str, NaiveBayes] = {}
        self.stacked = StackedGeneralisation()
        self.bks = BehaviourKnowledgeSpace()
        self.priors: dict[str, np.ndarray] = {}
        self.camera: dict[str, Any] | None = None
        self.camera_height = 0.0
        self.reset()

    # ---------------------------------------------------------------- state
    def reset(self) -> None:
        """Start of a sequence: memories back to the training priors, no seeds."""
        c = self.config
        self.memories = {
            name: ModelMemory(
                c.floor_models if name.startswith("floor") else c.obstacle_models,
                alpha=c.alpha,
                new_model_below=c.new_model_below,
                max_unused=c.max_unused,
            )
            for name in _MEMORIES
        }
        for name, prior in self.priors.items():
            self.memories[name].observe(prior)
        self.seeds: Seeds | None = None
        self.rng = np.random.default_rng(c.seed)

    @property
    def view(self) -> OmniView:
        if self.camera is None:
            raise RuntimeError("ExpertEnsemble: no camera (fit first)")
        return omni_view(self.camera, self.camera_height)

    def use_camera(self, manifest: dict[str, Any]) -> None:
        """Run on the omni camera of another dataset (its manifest): the experts' features are
        colours, memberships, pixel-scale line features and metric sonar features, so the
        fitted models carry over; the horizon circle, radii and floor geometry are rebuilt."""
        self.camera, self.camera_height, _ = view_from_manifest(manifest)
        self.reset()

    def get_state(self) -> dict[str, Any]:
        return {
            "camera": self.camera,
            "camera_height": self.camera_height,
            "experts": {k: v.get_state() for k, v in self.experts.items()},
            "stacked": self.stacked.meta,
            "bks": self.bks.get_state(),
            "priors": dict(self.priors),
        }

    def set_state(self, state: dict[str, Any]) -> None:
        self.camera = dict(state["camera"])
        self.camera_height = float(state["camera_height"])
        self.experts = {k: NaiveBayes.from_state(v) for k, v in state["experts"].items()}
        self.stacked.meta = state["stacked"]
        self.bks.set_state(state["bks"])
        self.priors = {k: np.asarray(v, np.float64) for k, v in state["priors"].items()}
        self.reset()

    # ---------------------------------------------------------------- features
    def _colour(self, rgb: np.ndarray, valid: np.ndarray) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        out = {}
        for space in ("hs", "rg"):
            cells = colour_bins(rgb, space, self.config.bins)  # type: ignore[arg-type]
            out[space] = (cells, colour_histogram(cells, valid, self.config.bins))
        return out

    def _observe(self, kind: str, colour: dict, mask: np.ndarray) -> None:
        for space, (cells, _) in colour.items():
            self.memories[f"{kind}_{space}"].observe(colour_histogram(cells, mask, self.config.bins))

    def reference_floor(self) -> np.ndarray:
        """``(H, W)`` bool: the floor band just ahead of the robot (empty if disabled)."""
        view, c = self.view, self.config
        if not c.floor_reference:
            return np.zeros(view.shape, bool)
        near, far = c.reference_distance
        ahead = np.abs(view.azimuth) <= np.radians(c.reference_half_angle_deg)
        return view.valid & ahead & (view.ground_distance >= near) & (view.ground_distance <= far)

    def _with_reference(self, seeds: Seeds) -> Seeds:
        band = self.reference_floor()
        return Seeds(floor=seeds.floor | band, obstacle=seeds.obstacle & ~band, prob=seeds.prob)

    def _backprojection(self, colour: dict) -> np.ndarray:
        maps = [self.memories[name].backproject(colour[name.split("_")[1]][1], colour[name.split("_")[1]][0]) for name in _MEMORIES]
        return np.stack(maps, axis=-1)

    def _features(self, frame: Frame, bp: np.ndarray, seeds: Seeds) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
        """Per-expert feature images ``(H, W, F)`` (except backprojection) and the raw segmentations."""
        c, view = self.config, self.view
        valid = view.valid
        rgb = np.asarray(frame.omni_rgb)
        gradient = colour_gradient(rgb)
        ws_regions, ws_floor = watershed_segmentation(gradient, seeds, valid, self.rng, seeds_per_class=c.watershed_seeds)
        smooth = cv2.GaussianBlur(rgb, (5, 5), 1.0)
        mu = np.stack(
            [
                region_growing_membership(smooth, seeds.floor, valid, self.rng, repetitions=c.region_repetitions, tolerance=c.region_tolerance),
                region_growing_membership(smooth, seeds.obstacle, valid, self.rng, repetitions=c.region_repetitions, tolerance=c.region_tolerance),
            ],
            axis=-1,
        )
        gc_regions, gc_floor = graph_segmentation(rgb, seeds, valid, scale=c.graph_scale)
        lines = line_features(line_segments(rgb, valid, view.cx, view.cy, self.lines), view.radius, view.cx, view.cy, self.lines)
        sonar = sonar_features(frame.sonar, view, max_range=c.sonar_max_range)

        def with_lines(x: np.ndarray, use: bool) -> np.ndarray:
            return np.concatenate([x, lines], axis=-1) if use else x

        feats = {
            "backprojection": bp,
            "watershed": with_lines((2 * ws_floor)[..., None], c.lines_watershed),  # 0 obstacle, 1 no marker, 2 floor
            "region_growing": with_lines(mu, c.lines_region_growing),
            "graph": with_lines(gc_floor[..., None], c.lines_graph),
            "sonar": sonar,
        }
        raw = {"membership": mu, "watershed_regions": ws_regions, "graph_regions": gc_regions}
        return feats, raw

    def _discrete(self, name: str, columns: int) -> tuple[tuple[int, ...], tuple[int, ...]]:
        """Discrete columns of an expert's features and their number of values."""
        if name == "sonar":
            return (0, 1), (10, 2)
        if name == "backprojection":
            return (), ()
        base = {"watershed": 1, "region_growing": 2, "graph": 1}[name]
        disc, cats = [], []
        if name == "watershed":
            disc, cats = [0], [3]  # 0 obstacle, 1 no marker, 2 floor
        if columns > base:  # line features (a)-(c) are 0/1
            disc += [base, base + 1, base + 2]
            cats += [2, 2, 2]
        return tuple(disc), tuple(cats)

    # ---------------------------------------------------------------- run
    def _seeds_or_backprojection(self, bp: np.ndarray) -> Seeds:
        if self.seeds is not None:
            return self.seeds
        valid = self.view.valid
        p = np.full(valid.shape, 0.5, np.float32)
        p[valid] = self.experts["backprojection"].predict_proba(bp[valid])
        return confident_seeds(p, valid, confidence=self.config.seed_confidence)

    def step(self, frame: Frame) -> FrameOutput:
        """Steps 1-7 for the next frame of the current sequence (after :meth:`fit`)."""
        if not self.experts:
            raise RuntimeError("ExpertEnsemble.step before fit")
        view = self.view
        valid = view.valid
        rgb = np.asarray(frame.omni_rgb)
        if rgb.shape[:2] != valid.shape:
            raise ValueError(f"frame omni_rgb {rgb.shape} does not match the model's camera {valid.shape}")
        colour = self._colour(rgb, valid)
        self._observe("obstacle", colour, view.above_horizon)
        bp = self._backprojection(colour)
        seeds = self._with_reference(self._seeds_or_backprojection(bp))
        feats, raw = self._features(frame, bp, seeds)
        post = np.stack([self.experts[n].predict_proba(feats[n][valid]) for n in EXPERTS], axis=1)
        combined = {
            "stacked": self.stacked(post),
            "bks": self.bks(post),
            "median": median_rule(post),
            "majority": majority_vote(post),
        }
        prob = {}
        for k, name in enumerate(EXPERTS):
            prob[name] = self._image(post[:, k], valid)
        for name, p in combined.items():
            prob[name] = self._image(p, valid)
        # Step 7: the driver (stacked generalisation) seeds the next frame and the floor models.
        self.seeds = confident_seeds(prob["stacked"], valid, confidence=self.config.seed_confidence)
        self._observe("floor", colour, (self.seeds.floor | self.reference_floor()) & ~view.above_horizon)
        return FrameOutput(prob=prob, backprojection=bp, valid=valid, **raw)

    @staticmethod
    def _image(values: np.ndarray, valid: np.ndarray) -> np.ndarray:
        out = np.full(valid.shape, 0.5, np.float32)
        out[valid] = values
        return out

    def fit(self, sequences: Iterable[list], manifest: dict[str, Any], *, total: int | None = None) -> dict[str, Any]:
        """Train on ``sequences`` of ``(Frame, Targets)`` (``LabelledDataset.sequences()``).

        Returns:
            a summary: frames used and sampled pixels.
        """
        self.camera, self.camera_height, sonar_range = view_from_manifest(manifest)
        if sonar_range != self.config.sonar_max_range:
            self.config = EnsembleConfig(**{**asdict(self.config), "sonar_max_range": sonar_range})
        view = self.view
        valid = view.valid
        rng = np.random.default_rng(self.config.seed + 1)
        samples: dict[str, list[np.ndarray]] = {n: [] for n in EXPERTS}
        labels: list[np.ndarray] = []
        frame_ids: list[np.ndarray] = []
        floor_sum = {s: np.zeros((self.config.bins,) * 2) for s in ("hs", "rg")}
        above_sum = {s: np.zeros((self.config.bins,) * 2) for s in ("hs", "rg")}
        n_frames = 0
        with Progress(transient=True) as progress:
            task = progress.add_task("fit experts", total=total)
            for seq in sequences:
                self.priors = {}
                self.reset()
                prev: Seeds | None = None
                for frame, targets in seq:
                    progress.advance(task)
                    rgb = np.asarray(frame.omni_rgb)
                    if rgb.shape[:2] != valid.shape:
                        raise ValueError(f"frame {frame.index}: omni_rgb {rgb.shape} does not match the camera {valid.shape}")
                    fs = np.where(valid, targets.freespace, IGNORE)
                    colour = self._colour(rgb, valid)
                    floor_mask = (fs == 1) & ~view.above_horizon
                    for s in ("hs", "rg"):
                        floor_sum[s] += colour_histogram(colour[s][0], floor_mask, self.config.bins)
                        above_sum[s] += colour_histogram(colour[s][0], view.above_horizon, self.config.bins)
                    self._observe("obstacle", colour, view.above_horizon)
                    bp = self._backprojection(colour)
                    if prev is not None and len(self.memories["floor_hs"]):
                        feats, _ = self._features(frame, bp, self._with_reference(prev))
                        idx = np.flatnonzero(fs.ravel() != IGNORE)
                        if idx.size:
                            pick = rng.choice(idx, size=min(self.config.pixels_per_frame, idx.size), replace=False)
                            for n in EXPERTS:
                                samples[n].append(feats[n].reshape(-1, feats[n].shape[-1])[pick])
                            labels.append(fs.ravel()[pick].astype(np.int64))
                            frame_ids.append(np.full(pick.size, n_frames))
                    self._observe("floor", colour, floor_mask)
                    prev = confident_seeds(_targets_prob(fs), valid, confidence=self.config.seed_confidence)
                    n_frames += 1
        if not labels:
            raise ValueError("ExpertEnsemble.fit: no labelled pixels in frames after the first of a sequence (need sequences of >= 2 frames)")
        y = np.concatenate(labels)
        if set(np.unique(y)) != {0, 1}:
            raise ValueError(f"ExpertEnsemble.fit: the training targets need floor and obstacle pixels, got classes {np.unique(y).tolist()}")
        x = {n: np.concatenate(samples[n]) for n in EXPERTS}
        frames = np.concatenate(frame_ids)
        t = len(EXPERTS)
        blocks = (frames * t // max(n_frames, 1)).clip(0, t - 1)

        def fit_predict(train: np.ndarray, test: np.ndarray) -> np.ndarray:
            out = []
            for n in EXPERTS:
                if len(np.unique(y[train])) < 2:
                    out.append(np.full(int(test.sum()), float(y[train].mean()) if train.any() else 0.5))
                    continue
                nb = NaiveBayes(*self._discrete(n, x[n].shape[1])).fit(x[n][train], y[train])
                out.append(nb.predict_proba(x[n][test]))
            return np.stack(out, axis=1)

        held_out = t_block_outputs(blocks, fit_predict, t)
        self.stacked.fit(held_out, y)
        self.bks.fit(held_out, y)
        self.experts = {n: NaiveBayes(*self._discrete(n, x[n].shape[1])).fit(x[n], y) for n in EXPERTS}
        self.priors = {}
        for s in ("hs", "rg"):
            for kind, acc in (("floor", floor_sum), ("obstacle", above_sum)):
                h = acc[s]
                self.priors[f"{kind}_{s}"] = h / h.sum() if h.sum() > 0 else h
        self.reset()
        return {"frames": n_frames, "pixels": int(y.size), "floor_fraction": float(y.mean())}
