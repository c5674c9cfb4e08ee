"""``omnideep baseline fit|eval|figure``: the classical baselines of every task.

``fit --task T [--method NAME] --data DIR [--label-source S] [--max-frames N] [--set KEY=VALUE ...]
--out MODEL`` trains the method (``omnideep.baselines.<T>.METHODS``, default the task's
``DEFAULT_METHOD``) on a dataset with ground-truth or self-supervised targets and saves it as
a skops file. ``--set`` overrides one of the method's settings (the value is read as YAML).

``eval --model MODEL --data DIR [--max-frames N] --json OUT`` runs the model along the
dataset's sequences (reset at each sequence start, as on the robot), scores it with
:class:`omnideep.evaluation.Scorer` against the renderer's ground truth, adds
``ms_per_frame`` (median of predict, wall clock) and ``cpu_ms_per_frame`` (the same in process
CPU time, which a loaded machine does not inflate) and writes the JSON atomically.

``report --train DIR --data NAME=DIR ... --json OUT`` measures every free-space method of the
docs in one pass (:func:`omnideep.baselines.freespace.report.freespace_report`).

``figure --model MODEL --data DIR --frames K ... --out PNG`` draws, for the free-space
task, a figure like thesis figs. 2.9 / 3.5 (input, experts, combiners, P / I / J maps) from
dataset frames ``K`` (their sequences run from the start; simulated data only).
"""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path
from typing import Any

TASKS = ("freespace", "semantic", "layout", "place", "door")


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="action", metavar="ACTION", required=True)
    fit = sub.add_parser("fit", help="train a baseline and save it")
    fit.add_argument("--task", choices=TASKS, required=True)
    fit.add_argument("--method", default=None, help="method name (default: the task's DEFAULT_METHOD)")
    fit.add_argument("--data", type=Path, required=True, help="training dataset folder")
    fit.add_argument("--label-source", default="groundtruth", choices=("groundtruth", "rangecam", "omnidepth"))
    fit.add_argument("--max-frames", type=int, default=None, help="use at most this many frames")
    fit.add_argument("--per-sequence", type=int, default=None, metavar="N",
                     help="train on the first N frames of every sequence (more buildings for the same frames)")
    fit.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE",
                     help="override a setting of the method (repeatable; VALUE is YAML)")
    fit.add_argument("--out", type=Path, required=True, help="model file to write (.skops)")
    ev = sub.add_parser("eval", help="score a saved baseline on a dataset")
    ev.add_argument("--model", type=Path, required=True)
    ev.add_argument("--data", type=Path, required=True, help="evaluation dataset folder")
    ev.add_argument("--max-frames", type=int, default=None)
    ev.add_argument("--per-sequence", type=int, default=None, metavar="N",
                    help="score only the first N frames of every sequence (a subset covering every building)")
    ev.add_argument("--json", type=Path, required=True, help="write the metrics here")
    rep = sub.add_parser("report", help="free-space tables 2.1/2.2/3.1/3.2 in one pass (JSON)")
    rep.add_argument("--task", choices=("freespace",), default="freespace")
    rep.add_argument("--train", type=Path, required=True, help="training dataset folder")
    rep.add_argument("--data", action="append", required=True, metavar="NAME=DIR",
                     help="an evaluation split (repeatable), e.g. test=/tmp/data/test")
    rep.add_argument("--label-source", default="groundtruth", choices=("groundtruth", "rangecam", "omnidepth"))
    rep.add_argument("--max-train", type=int, default=256)
    rep.add_argument("--max-frames", type=int, default=256)
    rep.add_argument("--no-online", action="store_true", help="skip the online self-supervised method")
    rep.add_argument("--online-only", action="store_true", help="only the online method (no ensemble fit)")
    rep.add_argument("--set", dest="settings", action="append", default=[], metavar="KEY=VALUE")
    rep.add_argument("--save-model", type=Path, default=None, help="also save the fitted ensemble (stacked)")
    rep.add_argument("--json", type=Path, required=True)
    fig = sub.add_parser("figure", help="free-space figure: input, experts, combiners, P/I/J")
    fig.add_argument("--model", type=Path, required=True, help="a fitted ensemble-based freespace model (e.g. stacked)")
    fig.add_argument("--data", type=Path, required=True)
    fig.add_argument("--frames", type=int, nargs="+", default=[20], help="frame indices (within the dataset)")
    fig.add_argument("--out", type=Path, required=True, help="PNG to write")


def task_package(task: str) -> Any:
    """The package ``omnideep.baselines.<task>`` with its ``METHODS`` and ``DEFAULT_METHOD``."""
    if task not in TASKS:
        raise ValueError(f"unknown task {task!r} (known: {list(TASKS)})")
    package = importlib.import_module(f"omnideep.baselines.{task}")
    if not hasattr(package, "METHODS"):
        raise ValueError(f"task {task!r} has no baselines yet (omnideep.baselines.{task}.METHODS is missing)")
    return package


def parse_settings(items: list[str]) -> dict[str, Any]:
    """``["key=value", ...]`` -> dict, values read as YAML (``true``, ``3``, ``0.5``, text)."""
    import yaml

    out: dict[str, Any] = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--set expects KEY=VALUE, got {item!r}")
        out[key.strip()] = yaml.safe_load(value)
    return out


def fit_baseline(task: str, method: str | None, data: Path, label_source: str, max_frames: int | None,
                 settings: dict[str, Any], out: Path, *, per_sequence: int | None = None) -> dict[str, Any]:
    """Train and save a baseline; returns a summary."""
    from omnideep.baselines.interface import save_baseline
    from omnideep.data.labelled import LabelledDataset

    package = task_package(task)
    method = method or package.DEFAULT_METHOD
    if method not in package.METHODS:
        raise ValueError(f"unknown method {method!r} for task {task!r} (known: {sorted(package.METHODS)})")
    try:
        model = package.METHODS[method](**settings)
    except TypeError as exc:
        raise ValueError(f"{method}: {exc}") from exc
    dataset = LabelledDataset(data, label_source, max_frames=max_frames, per_sequence=per_sequence)
    start = time.perf_counter()
    model.fit(dataset)
    seconds = time.perf_counter() - start
    info = {"path": str(data), "split": dataset.manifest.get("split"), "label_source": label_source,
            "max_frames": max_frames, "per_sequence": per_sequence, "camera": dataset.manifest.get("camera")}
    save_baseline(model, out, data=info)
    return {"task": task, "method": method, "out": str(out), "fit_seconds": round(seconds, 2), **info}


def evaluate_baseline(
    model_path: Path, data: Path, max_frames: int | None, *, per_sequence: int | None = None
) -> dict[str, Any]:
    """Run a saved baseline along a dataset's sequences and score it (see module docstring)."""
    import numpy as np
    from rich.progress import Progress

    from omnideep.baselines.interface import load_baseline
    from omnideep.data.labelled import LabelledDataset
    from omnideep.evaluation import Scorer

    task = _model_task(model_path)
    model, trained_on = load_baseline(model_path, task_package(task).METHODS)
    dataset = LabelledDataset(data, "groundtruth", max_frames=max_frames, per_sequence=per_sequence)
    camera = dataset.manifest.get("camera")
    camera_changed = bool(trained_on.get("camera") and camera and trained_on["camera"] != camera)
    if camera_changed:
        # A method whose features do not depend on the camera geometry can be moved to another
        # camera (``use_camera(manifest)``); any other refuses a camera it was not trained for.
        if not callable(getattr(model, "use_camera", None)):
            raise ValueError(f"{model_path}: trained for camera {trained_on['camera']}, but {data} has camera {camera}")
        model.use_camera(dataset.manifest)
    scorer = Scorer.for_dataset(dataset, [task])
    times: list[float] = []
    cpu: list[float] = []
    with Progress(transient=True) as progress:
        bar = progress.add_task(f"eval {model.method}", total=len(dataset))
        for sequence in dataset.sequences():
            model.reset()
            for frame, _ in sequence:
                start, c0 = time.perf_counter(), time.process_time()
                pred = model.predict(frame)
                times.append(time.perf_counter() - start)
                cpu.append(time.process_time() - c0)
                scorer.update(frame, pred)
                progress.advance(bar)
    result = scorer.result()
    result["task"], result["method"] = task, model.method
    result["ms_per_frame"] = float(np.median(times) * 1000.0) if times else None
    result["cpu_ms_per_frame"] = float(np.median(cpu) * 1000.0) if cpu else None
    result["data"] = {"path": str(data), "split": dataset.manifest.get("split"), "max_frames": max_frames,
                      "per_sequence": per_sequence, "camera_changed": camera_changed}
    result["trained_on"] = {k: v for k, v in trained_on.items() if k != "camera"}
    return result


def _model_task(path: Path) -> str:
    """The task a saved baseline belongs to, read from the file without building the model."""
    import skops.io as sio

    from omnideep.baselines.interface import TRUSTED_TYPES

    if not path.is_file():
        raise ValueError(f"{path}: no such baseline model file")
    blob = path.read_bytes()
    try:
        untrusted = [t for t in sio.get_untrusted_types(data=blob) if t not in TRUSTED_TYPES]
    except Exception as exc:
        raise ValueError(f"{path}: not a skops baseline file ({exc})") from exc
    if untrusted:
        raise ValueError(f"{path}: refusing to load untrusted types {untrusted}")
    payload = sio.loads(blob, trusted=list(TRUSTED_TYPES))
    task = payload.get("task") if isinstance(payload, dict) else None
    if task not in TASKS:
        raise ValueError(f"{path}: not an omnideep baseline file (task {task!r})")
    return task


def run(args: argparse.Namespace) -> int:
    from omnideep.io import atomic_write_text

    try:
        if args.action == "fit":
            summary = fit_baseline(args.task, args.method, args.data, args.label_source, args.max_frames,
                                   parse_settings(args.settings), args.out, per_sequence=args.per_sequence)
            print(json.dumps({k: v for k, v in summary.items() if k != "camera"}, indent=2))
            return 0
        if args.action == "eval":
            result = evaluate_baseline(args.model, args.data, args.max_frames, per_sequence=args.per_sequence)
            text = json.dumps(result, indent=2) + "\n"
            atomic_write_text(args.json, text)
            head = {k: result.get(k) for k in ("method", "frames", "ms_per_frame")}
            head.update({f"{result['task']}.{k}": v for k, v in result.get(result["task"], {}).items()
                         if isinstance(v, float)})
            print(json.dumps(head, indent=2))
            return 0
        if args.action == "report":
            from omnideep.baselines.freespace.report import freespace_report

            splits = {}
            for item in args.data:
                name, sep, folder = item.partition("=")
                if not sep:
                    raise ValueError(f"--data expects NAME=DIR, got {item!r}")
                splits[name] = Path(folder)
            report = freespace_report(args.train, splits, label_source=args.label_source, max_train=args.max_train,
                                      max_frames=args.max_frames, config=parse_settings(args.settings),
                                      online=not args.no_online, ensemble_outputs=not args.online_only,
                                      save_model=args.save_model)
            atomic_write_text(args.json, json.dumps(report, indent=2) + "\n")
            print(f"baseline: report written to {args.json}", file=sys.stderr)
            return 0
        if args.action == "figure":
            from omnideep.baselines.freespace.figure import write_freespace_figure

            path = write_freespace_figure(args.model, args.data, args.frames, args.out)
            print(f"baseline: figure written to {path}", file=sys.stderr)
            return 0
    except (ValueError, FileNotFoundError) as exc:
        print(f"baseline: {exc}", file=sys.stderr)
        return 2
    raise AssertionError(args.action)
