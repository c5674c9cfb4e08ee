"""``omnideep eval-real``: evaluation on real photographs (evaluation only: never train or tune on them).

``omnideep eval-real zind --data TOUR --json OUT [--model M.onnx ...] [--baseline B.skops ...]``
converts a ZInD tour (:mod:`omnideep.realdata.zind`: each equirectangular panorama seen through
the omni camera at the tour's camera height, ground truth from the annotated layout; panoramas
whose image is absent are skipped with a note) and scores every given exported model (run as
``omnideep eval`` runs it: :class:`~omnideep.export.runtime.PerceptionRuntime`,
:func:`~omnideep.export.runtime.decisions`, :class:`omnideep.commands.eval.SemanticRejection`)
and every given baseline (as ``omnideep baseline eval``: each panorama is a sequence of one
frame) with :class:`omnideep.evaluation.Scorer`. The JSON has ``data`` (the conversion: frames,
skipped panoramas, warnings, camera heights), ``models`` and ``baselines`` (file stem -> the
same keys as ``omnideep eval`` / ``omnideep baseline eval``, or ``{"error": ...}`` when the
file does not fit the camera). ZInD has no door states: predicted door states are not scored.

``omnideep eval-real ocamcalib --data FOLDER --out DIR [--model M.onnx ...]`` runs the models on
the real catadioptric images of the OCamCalib sample sets with each set's calibration and writes
one qualitative sheet per camera (input | free space | semantic) and the bird's-eye checkerboard
check (straightness and square size, measured) into DIR, with ``checkerboard.json``
(:mod:`omnideep.realdata.ocamcalib`).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="source", metavar="SOURCE", required=True)
    z = sub.add_parser(
        "zind", help="score models and baselines on a ZInD tour converted to omni frames"
    )
    z.add_argument(
        "--data", type=Path, required=True, help="a ZInD tour folder (zind_data.json, panos/)"
    )
    z.add_argument(
        "--json", type=Path, required=True, metavar="OUT", help="where to write the scores"
    )
    z.add_argument(
        "--model",
        type=Path,
        action="append",
        default=[],
        help="an .onnx from omnideep export (repeatable)",
    )
    z.add_argument(
        "--baseline",
        type=Path,
        action="append",
        default=[],
        help="a .skops from omnideep baseline fit (repeatable)",
    )
    z.add_argument(
        "--camera",
        type=Path,
        default=None,
        help="omni camera JSON (default: the rig camera of configs/data/test.yaml)",
    )
    z.add_argument("--max-panos", type=int, default=None, help="convert only the first N panoramas")
    z.add_argument(
        "--supersample",
        type=int,
        default=3,
        help="rays per omni pixel along each axis for the image",
    )
    z.add_argument("--threads", type=int, default=1, help="onnxruntime threads (default 1)")
    o = sub.add_parser(
        "ocamcalib",
        help="qualitative sheets and checkerboard bird's-eye checks on real mirror images",
    )
    o.add_argument("--data", type=Path, required=True, help="the ocamcalib-omni folder")
    o.add_argument("--out", type=Path, required=True, help="output folder (outside the repository)")
    o.add_argument(
        "--model",
        type=Path,
        action="append",
        default=[],
        help="an .onnx from omnideep export (repeatable)",
    )
    o.add_argument(
        "--max-views", type=int, default=None, help="measure only the first N views of each camera"
    )


def _camera(path: Path | None) -> Any:
    if path is not None:
        from omnideep.geometry.camera import load_camera

        return load_camera(path)
    from omnideep.sim.simulator import RigConfig

    return RigConfig().camera


def _unique_name(path: Path, taken: dict[str, Any]) -> str:
    name, k = path.stem, 2
    while name in taken:
        name, k = f"{path.stem}-{k}", k + 1
    return name


def score_model(model: Path, frames: list[Any], camera: Any, *, threads: int = 1) -> dict[str, Any]:
    """Score an exported model on converted frames; the keys of ``omnideep eval``."""
    from omnideep.commands.eval import SemanticRejection, TimedModel
    from omnideep.evaluation import Scorer
    from omnideep.export.runtime import PerceptionRuntime, decisions

    runtime = PerceptionRuntime(model, camera=camera, threads=threads)
    scorer = Scorer(runtime.tasks)  # door visibility is checked on the layout by the converter
    semantic = SemanticRejection() if "semantic" in runtime.tasks else None
    timed = TimedModel(runtime)
    for frame in frames:
        x, _ = runtime.prepare(frame.omni_rgb)
        pred = decisions(timed.probabilities(x))
        pred.pop("door_state", None)  # ZInD does not annotate door states
        scorer.update(frame, pred)
        if semantic is not None:
            semantic.update(frame, pred)
    result = scorer.result()
    if semantic is not None:
        result["semantic_rejection"] = semantic.result()
    return result | timed.result_fields(model, threads)


def score_baseline(path: Path, frames: list[Any], camera: Any) -> dict[str, Any]:
    """Score a saved baseline on converted frames; the keys of ``omnideep baseline eval``."""
    import numpy as np

    from omnideep.baselines.interface import load_baseline
    from omnideep.commands.baseline import _model_task, task_package
    from omnideep.evaluation import Scorer

    task = _model_task(path)
    model, trained_on = load_baseline(path, task_package(task).METHODS)
    trained_camera = trained_on.get("camera")
    if trained_camera and trained_camera != camera.to_dict():
        raise ValueError(
            f"{path}: trained for camera {trained_camera}, the converted frames have {camera.to_dict()}"
        )
    scorer = Scorer([task])
    times, cpu = [], []
    for frame in frames:
        model.reset()  # every panorama is a sequence of one frame
        start, c0 = time.perf_counter(), time.process_time()
        pred = model.predict(frame)
        times.append(time.perf_counter() - start)
        cpu.append(time.process_time() - c0)
        pred.pop("door_state", None)
        scorer.update(frame, pred)
    result = scorer.result()
    result["task"], result["method"] = task, model.method
    result["ms_per_frame"] = float(np.median(times) * 1000.0) if times else None
    result["cpu_ms_per_frame"] = float(np.median(cpu) * 1000.0) if cpu else None
    result["trained_on"] = {k: v for k, v in trained_on.items() if k != "camera"}
    return result


def evaluate_zind(
    data: Path,
    models: list[Path],
    baselines: list[Path],
    *,
    camera_path: Path | None = None,
    max_panos: int | None = None,
    supersample: int = 3,
    threads: int = 1,
) -> dict[str, Any]:
    """Convert the tour at ``data`` and score every model and baseline (module docstring)."""
    import numpy as np

    from omnideep.realdata.zind import convert_tour

    camera = _camera(camera_path)
    conv = convert_tour(data, camera, supersample=supersample, max_panos=max_panos, progress=True)
    if not conv.frames:
        raise ValueError(f"{data}: no panorama image could be read ({len(conv.skipped)} skipped)")
    heights = np.asarray(conv.camera_heights)
    out: dict[str, Any] = {
        "data": {
            "path": str(data),
            "source": "zind",
            "frames": len(conv.frames),
            "panoramas": conv.names,
            "skipped": conv.skipped,
            "warnings": conv.warnings,
            "camera": camera.to_dict(),
            "camera_height_m": {
                "min": float(heights.min()),
                "max": float(heights.max()),
                "mean": float(heights.mean()),
            },
        },
        "models": {},
        "baselines": {},
    }
    for path in models:
        name = _unique_name(path, out["models"])
        try:
            out["models"][name] = score_model(path, conv.frames, camera, threads=threads) | {
                "data": {"path": str(data), "frames": len(conv.frames)}
            }
        except (FileNotFoundError, ValueError) as exc:
            out["models"][name] = {"error": str(exc), "path": str(path)}
    for path in baselines:
        name = _unique_name(path, out["baselines"])
        try:
            out["baselines"][name] = score_baseline(path, conv.frames, camera) | {
                "data": {"path": str(data), "frames": len(conv.frames)}
            }
        except (FileNotFoundError, ValueError) as exc:
            out["baselines"][name] = {"error": str(exc), "path": str(path)}
    return out


def _summary(name: str, result: dict[str, Any]) -> str:
    if "error" in result:
        return f"  {name}: error: {result['error']}"

    from omnideep.evaluation import HEADLINE, headline

    return f"  {name}: " + headline(result, [k for k in HEADLINE if not k.startswith("rejection")])


def run(args: argparse.Namespace) -> int:
    from omnideep.io import atomic_write_text

    if args.source == "zind":
        try:
            result = evaluate_zind(
                args.data,
                args.model,
                args.baseline,
                camera_path=args.camera,
                max_panos=args.max_panos,
                supersample=args.supersample,
                threads=args.threads,
            )
        except (FileNotFoundError, ValueError) as e:
            print(f"eval-real: {e}", file=sys.stderr)
            return 2
        atomic_write_text(args.json, json.dumps(result, indent=2, sort_keys=True) + "\n")
        d = result["data"]
        print(f"eval-real zind: {d['frames']} frames, {len(d['skipped'])} panoramas skipped")
        for w in d["warnings"]:
            print(f"  note: {w}")
        for group in ("models", "baselines"):
            for name, r in result[group].items():
                print(_summary(name, r))
        print(f"  wrote {args.json}")
        failed = [n for g in ("models", "baselines") for n, r in result[g].items() if "error" in r]
        return 1 if failed else 0
    from omnideep.realdata.ocamcalib import ocamcalib_report

    try:
        report = ocamcalib_report(args.data, args.out, args.model, max_views=args.max_views)
    except (FileNotFoundError, ValueError) as e:
        print(f"eval-real: {e}", file=sys.stderr)
        return 2
    for line in report["summary"]:
        print(line)
    print(f"  wrote {args.out}")
    return 0
