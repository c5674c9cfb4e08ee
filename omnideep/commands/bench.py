"""``omnideep bench sim|onnx|run|localise|metric|perception|report``: simulator throughput on one core;
exported-model latency; the main job over many buildings; its localisation phase replayed on
their maps (:mod:`omnideep.runtime.localisation_replay`); the calibrated camera model
against the laser-fitted regression of thesis 8.3.2 (:mod:`omnideep.runtime.metric_study`);
learned vs engineered perception (:mod:`omnideep.commands.bench_perception`) and its report.

``onnx MODEL [--threads N ...] [--json OUT]`` times an exported perception model with
onnxruntime (median ms per frame at 1 and 2 threads by default, :func:`bench_onnx`).

``sim`` renders the default rig (256x256 omni frame with every ground-truth channel, the
range camera, laser and sonar) along a tour of a default building, with every library held
to one thread (Open3D ray casting, torch, OpenCV), and reports the median frames per second
over ``--repeats`` runs of ``--frames`` frames, plus the median milliseconds per frame of each
stage the simulator times. A benchmark, not a test: nothing asserts a speed.
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import sys
import time
from pathlib import Path
from typing import Any


def configure(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="benchmark", metavar="BENCHMARK", required=True)
    sim = sub.add_parser("sim", help="simulator frames per second on one core", description=__doc__.splitlines()[0])
    sim.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the result as JSON")
    sim.add_argument("--frames", type=int, default=20, help="frames per repeat (default 20)")
    sim.add_argument("--repeats", type=int, default=5, help="timed repeats (default 5); the median is reported")
    sim.add_argument("--seed", type=int, default=0, help="building and trajectory seed")
    onnx = sub.add_parser(
        "onnx", help="median latency of an exported model (onnxruntime, CPU)", description=bench_onnx.__doc__.splitlines()[0]
    )
    onnx.add_argument("model", type=Path, metavar="MODEL", help="an .onnx file from omnideep export")
    onnx.add_argument(
        "--threads", type=int, nargs="+", default=[1, 2], metavar="N", help="onnxruntime thread counts (default 1 2)"
    )
    onnx.add_argument("--runs", type=int, default=50, help="timed runs per thread count (default 50)")
    onnx.add_argument("--warmup", type=int, default=5, help="untimed runs first (default 5)")
    onnx.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the result as JSON")
    runs = sub.add_parser(
        "run", help="the main job over many unseen buildings, figures beside the targets",
        description="omnideep run over --buildings unseen buildings (omnideep/runtime/benchmark.py)",
    )
    runs.add_argument("--config", type=Path, default=None, help="run config YAML (default configs/run/default.yaml when present)")
    runs.add_argument("--buildings", type=int, default=20, help="unseen buildings (default 20)")
    runs.add_argument("--first-seed", type=int, default=10_000, help="seed of the first building (default 10000)")
    runs.add_argument("--perception", choices=("onnx", "groundtruth"), default=None, help="perception source")
    runs.add_argument("--out", type=Path, default=Path("out/bench-run"), help="per-building outputs (default out/bench-run)")
    runs.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the summary as JSON")
    loc = sub.add_parser(
        "localise", help="global localisation replayed on the maps and routes of earlier bench run outputs",
        description="the localisation phase of omnideep run on recorded runs (omnideep/runtime/localisation_replay.py)",
    )
    loc.add_argument("runs", type=Path, nargs="+", metavar="DIR",
                     help="bench run outputs (--out) or their building-NNN directories")
    loc.add_argument("--config", type=Path, default=None,
                     help="run config YAML, e.g. with mcl settings to compare (default configs/run/default.yaml when present)")
    loc.add_argument("--perception", choices=("onnx", "groundtruth"), default=None, help="perception source")
    loc.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the summary as JSON")
    metric = sub.add_parser(
        "metric", help="calibrated model vs the laser-fitted image-to-metric regression (thesis 8.3.2)",
        description="fit the robust regression of border radius to laser range, score it and the calibrated model",
    )
    metric.add_argument("--config", type=Path, default=None, help="run config YAML (the rig and model; default configs/run/default.yaml)")
    metric.add_argument("--fit-frames", type=int, default=50, help="frames to fit on (default 50, the thesis's)")
    metric.add_argument("--test-frames", type=int, default=50, help="frames to score on (default 50)")
    metric.add_argument("--fit-seeds", type=int, nargs="+", default=[30000, 30001, 30002, 30003, 30004],
                        help="buildings to fit on")
    metric.add_argument("--test-seeds", type=int, nargs="+", default=[31000, 31001, 31002, 31003, 31004],
                        help="unseen buildings to score on")
    metric.add_argument("--save", type=Path, default=None, metavar="JSON", help="write the fitted regression here")
    metric.add_argument("--json", type=Path, default=None, metavar="OUT", help="also write the figures as JSON")
    from omnideep.commands import bench_perception

    bench_perception.configure(sub)


def cpu_name() -> str:
    """The CPU's model name (``/proc/cpuinfo`` on Linux, else ``platform.processor()``)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def bench_sim(*, frames: int = 20, repeats: int = 5, seed: int = 0) -> dict[str, Any]:
    """Time the default rig on one core (see the module docstring).

    Two rates, each the median over the repeats: ``frames_per_s`` divides the frames by the
    wall-clock time (``time.perf_counter``), which on a shared machine includes waiting for
    the core; ``frames_per_cpu_s`` divides them by the CPU time the process spent
    (``time.process_time``, all its threads), which a loaded machine does not inflate, so
    with one thread it is the compute cost itself. On an idle core the two agree.

    Args:
        frames: frames per repeat.
        repeats: timed repeats after one warm-up frame.
        seed: seed of the building and of the tour.

    Returns:
        JSON-ready result: ``frames_per_s`` (median, wall clock), ``frames_per_s_repeats``,
        ``frames_per_cpu_s`` (median, process CPU time), ``frames_per_cpu_s_repeats``,
        ``ms_per_frame`` and ``cpu_ms_per_frame`` (medians), ``stages_ms`` (median CPU ms
        per stage), ``load_average_1min`` (before the run; ``None`` where unknown), ``cpu``,
        ``threads``, ``repeats``, ``frames``, image and range camera sizes, triangles.
    """
    if frames < 1 or repeats < 1:
        raise ValueError(f"--frames and --repeats must be >= 1, got {frames} and {repeats}")
    import cv2
    import torch

    saved = torch.get_num_threads(), cv2.getNumThreads()
    torch.set_num_threads(1)
    cv2.setNumThreads(1)
    try:
        return _time_default_rig(frames, repeats, seed)
    finally:
        torch.set_num_threads(saved[0])
        cv2.setNumThreads(saved[1])


def _time_default_rig(frames: int, repeats: int, seed: int) -> dict[str, Any]:
    import os

    import numpy as np

    from omnideep.sim.building import BuildingConfig, generate_building
    from omnideep.sim.simulator import (
        RigConfig,
        Simulator,
        TrajectoryConfig,
        frame_rng,
        sequence_trajectory,
    )

    building = generate_building(BuildingConfig(), seed=seed, style="office")
    rig = RigConfig()
    sim = Simulator(building, rig, nthreads=1)
    root = np.random.SeedSequence([seed, 0])
    poses = sequence_trajectory(building, TrajectoryConfig(num_frames=frames), seed=root).poses
    sim.render(poses[0], rng=frame_rng(root, 0))  # warm-up: caches, first-call costs
    try:
        load: float | None = os.getloadavg()[0]
    except (AttributeError, OSError):
        load = None
    rates, cpu_rates, per_frame, cpu_per_frame, stages = [], [], [], [], []
    for _ in range(repeats):
        timings: dict[str, float] = {}
        c0, t0 = time.process_time(), time.perf_counter()
        for k, pose in enumerate(poses):
            sim.render(pose, rng=frame_rng(root, k), timings=timings)
        dt = time.perf_counter() - t0
        dc = max(time.process_time() - c0, 1e-9)
        rates.append(len(poses) / dt)
        cpu_rates.append(len(poses) / dc)
        per_frame.append(dt * 1e3 / len(poses))
        cpu_per_frame.append(dc * 1e3 / len(poses))
        stages.append({key: v / len(poses) for key, v in timings.items()})
    stage_names = sorted({k for s in stages for k in s})
    camera = rig.camera
    return {
        "benchmark": "sim",
        "frames_per_s": statistics.median(rates),
        "frames_per_s_repeats": rates,
        "frames_per_cpu_s": statistics.median(cpu_rates),
        "frames_per_cpu_s_repeats": cpu_rates,
        "ms_per_frame": statistics.median(per_frame),
        "cpu_ms_per_frame": statistics.median(cpu_per_frame),
        "load_average_1min": load,
        "stages_ms": {k: statistics.median(s.get(k, 0.0) for s in stages) for k in stage_names},
        "repeats": repeats,
        "frames": len(poses),
        "threads": 1,
        "cpu": cpu_name(),
        "omni_image": [camera.height, camera.width],
        "rangecam_image": [rig.rangecam.height, rig.rangecam.width],
        "triangles": sim.scene.num_triangles,
        "python": platform.python_version(),
    }


def bench_onnx(model: Path, *, threads: tuple[int, ...] = (1, 2), runs: int = 50, warmup: int = 5) -> dict[str, Any]:
    """Median milliseconds per batch-1 call of an exported perception model, per thread count.

    Each thread count gets its own onnxruntime session (``intra_op_num_threads = N``, sequential
    execution) fed one uniform-random image of the model's input size, ``warmup`` untimed calls,
    then ``runs`` timed ones.

    Wall-clock times include waiting for a core on a loaded machine; ``median_cpu_ms`` (process
    CPU time per call, all threads summed) does not, so at one thread it is the compute cost
    itself. ``load_average_1min`` records how loaded the machine was.

    Returns:
        JSON-ready: ``median_ms`` (wall, at ``threads[0]``), ``by_threads`` ``{N: {median_ms,
        p10_ms, p90_ms, min_ms, median_cpu_ms}}``, ``runs``, ``cpu``, the model's input size,
        backbone and tasks.
    """
    import numpy as np

    from omnideep.export.runtime import PerceptionRuntime

    if runs < 1 or warmup < 0 or not threads or min(threads) < 1:
        raise ValueError(f"need --runs >= 1, --warmup >= 0 and --threads >= 1, got {runs}, {warmup}, {threads}")
    by_threads: dict[str, dict[str, float]] = {}
    meta: dict[str, Any] = {}
    for n in threads:
        rt = PerceptionRuntime(model, threads=n)
        meta = rt.metadata
        h, w = rt.input_size
        x = np.random.default_rng(0).random((1, 3, h, w), dtype=np.float32)
        for _ in range(warmup):
            rt.logits(x)
        times, cpu = [], []
        for _ in range(runs):
            c0, t0 = time.process_time(), time.perf_counter()
            rt.logits(x)
            times.append((time.perf_counter() - t0) * 1e3)
            cpu.append((time.process_time() - c0) * 1e3)
        q = np.percentile(times, [10, 50, 90])
        by_threads[str(n)] = {
            "median_ms": float(q[1]),
            "p10_ms": float(q[0]),
            "p90_ms": float(q[2]),
            "min_ms": min(times),
            "median_cpu_ms": float(np.median(cpu)),
        }
    return {
        "benchmark": "onnx",
        "model": str(model),
        "median_ms": by_threads[str(threads[0])]["median_ms"],
        "threads": threads[0],
        "by_threads": by_threads,
        "runs": runs,
        "input": meta.get("input", {}).get("shape"),
        "backbone": meta.get("backbone"),
        "tasks": meta.get("tasks"),
        "num_parameters": meta.get("num_parameters"),
        "cpu": cpu_name(),
        "load_average_1min": _load_average(),
    }


def _load_average() -> float | None:
    """The 1-minute load average (other processes skew timings), or None where unavailable."""
    try:
        import os

        return os.getloadavg()[0]
    except (AttributeError, OSError):
        return None


def run(args: argparse.Namespace) -> int:
    if args.benchmark in ("perception", "report"):
        from omnideep.commands import bench_perception

        return bench_perception.run_perception(args) if args.benchmark == "perception" else bench_perception.run_report(args)
    if args.benchmark == "onnx":
        return _run_onnx(args)
    if args.benchmark == "run":
        return _run_runs(args)
    if args.benchmark == "metric":
        return _run_metric(args)
    if args.benchmark == "localise":
        return _run_localise(args)
    if args.benchmark != "sim":  # argparse offers only "sim", "onnx", "run", "localise", "metric", "perception", "report"
        print(f"bench: unknown benchmark {args.benchmark!r}", file=sys.stderr)
        return 2
    try:
        result = bench_sim(frames=args.frames, repeats=args.repeats, seed=args.seed)
    except ValueError as e:
        print(f"bench: {e}", file=sys.stderr)
        return 2
    stages = ", ".join(f"{k} {v:.1f}" for k, v in result["stages_ms"].items())
    print(
        f"sim: {result['frames_per_s']:.1f} frames/s on one core ({result['ms_per_frame']:.1f} ms/frame, median of "
        f"{result['repeats']} x {result['frames']} frames) on {result['cpu']}; "
        f"{result['frames_per_cpu_s']:.1f} frames per CPU second ({result['cpu_ms_per_frame']:.1f} CPU ms/frame)\n"
        f"  stages (CPU ms/frame): {stages}"
    )
    if args.json is not None:
        from omnideep.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(result, indent=2) + "\n")
    return 0


def _run_onnx(args: argparse.Namespace) -> int:
    try:
        result = bench_onnx(args.model, threads=tuple(args.threads), runs=args.runs, warmup=args.warmup)
    except (FileNotFoundError, ValueError) as e:
        print(f"bench: {e}", file=sys.stderr)
        return 2
    per = ", ".join(
        f"{n} thread{'s' if n != '1' else ''} {r['median_ms']:.2f} ms (cpu {r['median_cpu_ms']:.2f} ms)"
        for n, r in result["by_threads"].items()
    )
    load = result["load_average_1min"]
    print(
        f"onnx: {args.model.name} median per frame: {per} ({result['runs']} runs) on {result['cpu']}"
        + ("" if load is None else f", load average {load:.1f}")
    )
    if args.json is not None:
        from omnideep.io import atomic_write_text

        atomic_write_text(args.json, json.dumps(result, indent=2) + "\n")
    return 0


def _run_metric(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from omnideep.commands.run import config_path
    from omnideep.io import atomic_write_text
    from omnideep.runtime.config import load_run_config
    from omnideep.runtime.metric_study import metric_study

    path = config_path(args.config)
    try:
        config = load_run_config(path)
        with Progress(transient=True) as bar:
            tasks = {"fit": bar.add_task("fit frames", total=args.fit_frames),
                     "test": bar.add_task("test frames", total=args.test_frames)}
            result, regression = metric_study(
                config, fit_seeds=args.fit_seeds, test_seeds=args.test_seeds, fit_frames=args.fit_frames,
                test_frames=args.test_frames, progress=lambda phase, k, n: bar.update(tasks[phase], completed=k),
            )
    except ValueError as e:
        print(f"bench: {e}", file=sys.stderr)
        return 2
    for name in ("calibrated", "regression_errors"):
        e = result[name]
        print(f"  {name.replace('_errors', ''):11s} |range error| median {e['median_abs_m']:.3f} m, "
              f"p75 {e['p75_abs_m']:.3f} m, within 0.1 m {e['within_0.1m']:.1%} ({e['beams']} beams)")
    if args.save is not None:
        regression.save(args.save)
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(result, indent=2) + "\n")
    return 0


def _run_runs(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from omnideep.commands.run import config_path
    from omnideep.io import atomic_write_text
    from omnideep.runtime.benchmark import bench_runs
    from omnideep.runtime.config import load_run_config

    path = config_path(args.config)
    try:
        config = load_run_config(path, perception=args.perception)
        with Progress(transient=True) as bar:
            task = bar.add_task("buildings", total=args.buildings)
            summary = bench_runs(
                config, args.out, buildings=args.buildings, first_seed=args.first_seed,
                progress=lambda k, n, m: bar.update(task, completed=k),
            )
    except ValueError as e:
        print(f"bench: {e}", file=sys.stderr)
        return 2
    for name, row in summary["targets"].items():
        value = "n/a" if row["value"] is None else f"{row['value']:.3f}"
        mark = "?" if row["met"] is None else ("ok" if row["met"] else "MISSED")
        print(f"  {name:34s} {value:>8s}  target {row['target']:8s} {mark}")
    f = summary["figures"]
    print(f"  behaviors retried {f['behaviors_retried']:.0f}, of them succeeded {f['behaviors_succeeded_on_retry']:.0f}")
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(summary, indent=2) + "\n")
    return 0


def _run_localise(args: argparse.Namespace) -> int:
    from rich.progress import Progress

    from omnideep.commands.run import config_path
    from omnideep.io import atomic_write_text
    from omnideep.runtime.benchmark import TARGETS
    from omnideep.runtime.config import load_run_config
    from omnideep.runtime.localisation_replay import replay_runs

    dirs = []
    for path in args.runs:
        inner = sorted(path.glob("building-*")) if path.is_dir() else []
        dirs.extend(inner if inner else [path])
    try:
        config = load_run_config(config_path(args.config), perception=args.perception)
        with Progress(transient=True) as bar:
            task = bar.add_task("buildings", total=len(dirs))
            summary = replay_runs(dirs, config, progress=lambda k, n, m: bar.update(task, completed=k))
    except ValueError as e:
        print(f"bench: {e}", file=sys.stderr)
        return 2
    for name, value in summary["figures"].items():
        shown = "n/a" if value is None else f"{value:.3f}"
        target = " ".join(map(str, TARGETS[name])) if name in TARGETS else ""
        print(f"  {name:34s} {shown:>8s}  {('target ' + target) if target else ''}")
    if args.json is not None:
        atomic_write_text(args.json, json.dumps(summary, indent=2) + "\n")
    return 0
