"""``omnideep eval --model M.onnx --data DIR --json OUT [--max-frames N]``: score an exported model.

Runs the model with :class:`~omnideep.export.runtime.PerceptionRuntime` (one thread by default)
on the frames of a dataset, turns its probabilities into the per-frame prediction dict
(:func:`~omnideep.export.runtime.decisions`: the most probable class per task; with preference
heads, the fuzzy conflict and ignorance of free space as rejection scores, else max-softmax) and
scores it on the renderer's ground truth with :class:`omnideep.evaluation.Scorer`. The JSON is the
Scorer's nested result (``freespace.fpr``, ``freespace.tpr``, ``semantic.pixel_accuracy``,
``semantic.miou``, ``layout.pixel_accuracy``, ``place.accuracy``, ``door.ap``,
``rejection.error_at_0``, ``rejection.error_at_0.2``, ...) plus ``latency_ms`` (median
milliseconds per frame of the model call; ``latency_cpu_ms`` the same in process CPU time, which a
loaded machine does not inflate), ``semantic_rejection`` (the same rejection table on
the semantic decision, by the fuzzy ignorance / conflict of ``semantic_pref`` or max-softmax:
:class:`SemanticRejection`), ``model`` (its metadata) and ``data``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--model", type=Path, required=True, help="an .onnx file from omnideep export"
    )
    parser.add_argument(
        "--data", type=Path, required=True, help="a dataset split folder (with manifest.json)"
    )
    parser.add_argument(
        "--json", type=Path, required=True, metavar="OUT", help="where to write the scores"
    )
    parser.add_argument(
        "--max-frames", type=int, default=None, help="score only the first N frames"
    )
    parser.add_argument(
        "--per-sequence", type=int, default=None, metavar="N",
        help="score only the first N frames of every sequence (a subset covering every building)",
    )
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime threads (default 1)")
    parser.add_argument(
        "--regions",
        action="store_true",
        help="also score region-wise rejection (watershed regions, 0.2-quantile; thesis table 3.2)",
    )
    parser.add_argument(
        "--fuzzy-decision",
        action="store_true",
        help="decide free space / semantic by the preference structure",
    )
    parser.add_argument(
        "--mc-dropout",
        type=Path,
        default=None,
        metavar="CKPT",
        help="also score rejection by MC-dropout, running this checkpoint (the one MODEL was exported from) "
        "with dropout on",
    )
    parser.add_argument("--mc-samples", type=int, default=8, help="dropout passes per frame (default 8)")


def evaluate(
    model: Path,
    data: Path,
    *,
    max_frames: int | None = None,
    threads: int = 1,
    fuzzy_decision: bool = False,
    regions: bool = False,
    mc_dropout: Path | None = None,
    mc_samples: int = 8,
    per_sequence: int | None = None,
) -> dict[str, Any]:
    """Score ``model`` on the dataset at ``data`` (see the module docstring). Returns the JSON dict.

    With ``mc_dropout`` (a training checkpoint of the same network), each frame also gets the
    ``mc_dropout`` rejection score: the predictive entropy of ``mc_samples`` torch passes with
    dropout on (:func:`omnideep.models.mc_dropout.mc_dropout_entropy`); the decision stays the
    ONNX model's.
    """
    from rich.progress import Progress

    from omnideep.data.labelled import LabelledDataset
    from omnideep.evaluation import Scorer
    from omnideep.export.runtime import PerceptionRuntime, decisions
    from omnideep.sim.simulator import RigConfig

    dataset = LabelledDataset(data, "groundtruth", max_frames=max_frames, per_sequence=per_sequence)
    rig = RigConfig.from_dict(dataset.manifest["config"]["rig"])
    runtime = PerceptionRuntime(model, camera=rig.camera, threads=threads)
    scorer = Scorer.for_dataset(dataset, runtime.tasks)
    semantic = SemanticRejection() if "semantic" in runtime.tasks else None
    region = None
    if regions:
        if "freespace_pref" not in runtime.output_names:
            raise ValueError(
                f"{model}: --regions needs a model with preference heads (freespace_pref)"
            )
        region = RegionRejection()
    mc_net = None
    if mc_dropout is not None:
        from omnideep.models.perception_module import net_from_checkpoint

        if not mc_dropout.is_file():
            raise FileNotFoundError(f"{mc_dropout}: checkpoint not found (--mc-dropout)")
        mc_net = net_from_checkpoint(mc_dropout, camera=rig.camera.to_dict())
        if "freespace" not in mc_net.tasks:
            raise ValueError(f"{mc_dropout}: MC-dropout scores free space, but the network has tasks {mc_net.tasks}")
    timed = TimedModel(runtime)
    total = len(dataset)
    with Progress(transient=True) as progress:
        job = progress.add_task(f"eval {model.name}", total=total)
        for frame, _targets in dataset:
            x, _ = runtime.prepare(frame.omni_rgb)
            frame_probs = timed.probabilities(x)
            pred = decisions(frame_probs, fuzzy_decision=fuzzy_decision)
            if mc_net is not None:
                import torch

                from omnideep.models.mc_dropout import mc_dropout_entropy

                pred["mc_dropout"] = mc_dropout_entropy(mc_net, torch.from_numpy(x), samples=mc_samples)[0].numpy()
            scorer.update(frame, pred)
            if semantic is not None:
                semantic.update(frame, pred)
            if region is not None:
                region.update(frame, frame_probs)
            progress.advance(job)
    if not timed.wall_ms:
        raise ValueError(f"{data}: no frames to score")
    result = scorer.result()
    if semantic is not None:
        result["semantic_rejection"] = semantic.result()
    if region is not None:
        result["region_rejection"] = region.result()
    result |= timed.result_fields(model, threads)
    result["data"] = {"path": str(data), "frames": len(timed.wall_ms)}
    return result


class TimedModel:
    """Runs an exported model frame by frame, timing each call (wall clock and process CPU).

    Shared by ``omnideep eval`` and ``omnideep eval-real``: :meth:`probabilities` is the
    timed call, :meth:`result_fields` the ``latency_ms`` (median wall-clock milliseconds per
    call), ``latency_cpu_ms`` (the same in process CPU time), ``threads`` and ``model`` keys.
    """

    def __init__(self, runtime: Any) -> None:
        self.runtime = runtime
        self.wall_ms: list[float] = []
        self.cpu_ms: list[float] = []

    def probabilities(self, x: Any) -> dict[str, Any]:
        """One prepared frame ``x (1, 3, H, W)`` -> probabilities without the batch axis."""
        from omnideep.export.runtime import to_probabilities

        t0, c0 = time.perf_counter(), time.process_time()
        logits = self.runtime.logits(x)
        self.wall_ms.append((time.perf_counter() - t0) * 1e3)
        self.cpu_ms.append((time.process_time() - c0) * 1e3)
        return {k: v[0] for k, v in to_probabilities(logits).items()}

    def result_fields(self, model: Path, threads: int) -> dict[str, Any]:
        return {
            "latency_ms": statistics.median(self.wall_ms),
            "latency_cpu_ms": statistics.median(self.cpu_ms),
            "threads": threads,
            "model": {k: v for k, v in self.runtime.metadata.items() if k != "camera"} | {"path": str(model)},
        }


class SemanticRejection:
    """Error of the semantic decision at rejection rates, by fuzzy ignorance / conflict and max-softmax.

    The Scorer's ``rejection`` block is about free-space pixels; this one is the same analysis on
    the semantic (floor / vertical / clutter) decision of each labelled pixel: a seeded sample of
    ``samples`` pixels per frame, scores ``ignorance`` and ``conflict`` (from ``semantic_pref``,
    when the model has it) and ``confidence`` (``1 - max softmax``).
    """

    SCORES = ("ignorance", "conflict", "confidence")

    def __init__(self, samples: int = 4096, seed: int = 0) -> None:
        import numpy as np

        self.samples = samples
        self._rng = np.random.default_rng(seed)
        self._errors: list[Any] = []
        self._scores: dict[str, list[Any]] = {k: [] for k in self.SCORES}

    def update(self, frame: Any, pred: dict[str, Any]) -> None:
        import numpy as np

        from omnideep.classes import IGNORE
        from omnideep.data.labelled import groundtruth_targets

        gt = groundtruth_targets(frame).semantic
        known = np.flatnonzero(
            np.asarray(frame.omni_valid, bool).ravel() & (gt.ravel() != IGNORE) & (gt.ravel() < 3)
        )
        if known.size == 0:
            return
        if known.size > self.samples:
            known = self._rng.choice(known, self.samples, replace=False)
        self._errors.append(pred["semantic"].ravel()[known] != gt.ravel()[known])
        prob = pred["semantic_prob"].reshape(3, -1)[:, known]
        self._scores["confidence"].append(1.0 - prob.max(axis=0))
        for key in ("ignorance", "conflict"):
            if f"semantic_{key}" in pred:
                self._scores[key].append(pred[f"semantic_{key}"].ravel()[known])

    def result(self) -> dict[str, Any]:
        if not self._errors:
            return {"score": None, "samples": 0}
        by = _rejection_table(self._errors, self._scores)
        primary = next(k for k in self.SCORES if k in by)
        samples = int(sum(e.size for e in self._errors))
        return {"score": primary, **by[primary], "by": by, "samples": samples}


def _rejection_table(errors: Any, scores: dict[str, list[Any]]) -> dict[str, Any]:
    """``{score: {error_at_<rate>..., aurc}}`` for every score with one array per frame."""
    import numpy as np

    from omnideep.fuzzy.rejection import REJECTION_RATES, aurc, error_at_rejection

    by = {}
    for key, parts in scores.items():
        if len(parts) != len(errors) or not parts:
            continue
        e, sc = np.concatenate(errors), np.concatenate(parts)
        table = error_at_rejection(e, sc, REJECTION_RATES)
        by[key] = {f"error_at_{r:g}": v for r, v in table.items()} | {"aurc": aurc(e, sc)}
    return by


class RegionRejection:
    """Region-wise free-space decision and rejection (thesis 3.3.2, table 3.2 "region-wise").

    Per frame: watershed regions of the omni image's gradient (``markers`` seeds, inside the
    annulus); each region's weak preference ``r_ij`` is the ``alpha``-quantile of its pixels'
    ``freespace_pref`` probabilities (:func:`omnideep.fuzzy.rejection.region_quantile`); the
    min/max structure of that gives the region's decision (weighted voting) and its conflict and
    ignorance, which every pixel of the region inherits. Scored on a seeded sample of labelled
    free-space pixels per frame.
    """

    SCORES = ("ignorance", "conflict")

    def __init__(
        self, *, alpha: float = 0.2, markers: int = 400, samples: int = 4096, seed: int = 0
    ):
        import numpy as np

        self.alpha, self.markers, self.samples = alpha, markers, samples
        self._rng = np.random.default_rng(seed)
        self._errors: list[Any] = []
        self._scores: dict[str, list[Any]] = {k: [] for k in self.SCORES}

    def regions(self, rgb: Any, valid: Any) -> Any:
        """``(H, W)`` int64 watershed labels from 0, -1 outside ``valid``."""
        from skimage.color import rgb2gray
        from skimage.filters import sobel
        from skimage.segmentation import watershed

        labels = watershed(
            sobel(rgb2gray(rgb)), markers=self.markers, compactness=0.001, mask=valid
        )
        return labels.astype("int64") - 1

    def update(self, frame: Any, probs: dict[str, Any]) -> None:
        import numpy as np

        from omnideep.classes import IGNORE
        from omnideep.data.labelled import groundtruth_targets
        from omnideep.fuzzy.preference import (
            conflict,
            decide,
            decompose_minmax,
            ignorance,
            pairwise_matrix,
        )
        from omnideep.fuzzy.rejection import region_quantile

        valid = np.asarray(frame.omni_valid, bool)
        labels = self.regions(frame.omni_rgb, valid)
        r = region_quantile(probs["freespace_pref"], labels, alpha=self.alpha)
        strict, indiff, incomp = decompose_minmax(pairwise_matrix(np.moveaxis(r, 0, -1)))
        k = decide(strict)
        gt = groundtruth_targets(frame).freespace.ravel()
        known = np.flatnonzero(valid.ravel() & (labels.ravel() >= 0) & (gt != IGNORE))
        if known.size == 0:
            return
        if known.size > self.samples:
            known = self._rng.choice(known, self.samples, replace=False)
        self._errors.append(k.ravel()[known] != gt[known])
        self._scores["ignorance"].append(ignorance(incomp, k).ravel()[known])
        self._scores["conflict"].append(conflict(indiff, k).ravel()[known])

    def result(self) -> dict[str, Any]:
        if not self._errors:
            return {"score": None, "samples": 0}
        by = _rejection_table(self._errors, self._scores)
        samples = int(sum(e.size for e in self._errors))
        return {
            "score": "ignorance",
            **by["ignorance"],
            "by": by,
            "alpha": self.alpha,
            "samples": samples,
        }


def run(args: argparse.Namespace) -> int:
    from omnideep.io import atomic_write_text

    try:
        result = evaluate(
            args.model,
            args.data,
            max_frames=args.max_frames,
            threads=args.threads,
            fuzzy_decision=args.fuzzy_decision,
            regions=args.regions,
            mc_dropout=args.mc_dropout,
            mc_samples=args.mc_samples,
            per_sequence=args.per_sequence,
        )
    except (FileNotFoundError, ValueError) as e:
        print(f"eval: {e}", file=sys.stderr)
        return 2
    atomic_write_text(args.json, json.dumps(result, indent=2, sort_keys=True) + "\n")

    print(
        f"eval: {result['data']['frames']} frames, {result['latency_ms']:.1f} ms/frame (median, {args.threads} thread)"
    )
    from omnideep.evaluation import headline

    print("  " + headline(result))
    print(f"  wrote {args.json}")
    return 0
