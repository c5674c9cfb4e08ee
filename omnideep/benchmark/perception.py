"""``omnideep bench perception``: learned models against the engineered baselines, same data.

One YAML config (:class:`PerceptionBenchConfig`, ``configs/bench/perception.yaml``) names the
evaluation splits (``test``, ``shift``: generated datasets), the real ZInD tour, the learned
models (training checkpoints, each with the label source it was trained on) and the baselines
(task, method, training split and label source). :func:`run_perception_bench` then, in a work
folder that makes the job resumable (every step whose output exists is skipped; outputs are
written atomically and named by a digest of their inputs, so a changed config recomputes only
what it changes):

1. fits each baseline (``omnideep baseline fit``) -> ``WORK/models/<name>-<digest>.skops``;
2. exports each learned checkpoint for the camera of every split (``omnideep export
   --camera``) -> ``WORK/onnx/<name>-<digest>.onnx``;
3. scores every model and baseline on every split with the code of ``omnideep eval`` /
   ``omnideep baseline eval`` (the first ``per_sequence`` frames of every sequence, so every
   unseen building counts) and on the converted ZInD tour with that of ``omnideep eval-real
   zind`` -> ``WORK/results/<name>/<split>-<digest>.json``;
4. gathers the per-task tables (:func:`summarise`): each entry's task metrics per split, its
   milliseconds per frame (median; wall clock and process CPU time, all threads summed), its file size,
   the best learned and best engineered entry per task and split, the speed-up of learned over
   engineered, and the thesis's figure beside them (:data:`omnideep.benchmark.thesis.THESIS`).

Missing inputs (a split folder not generated, the real tour absent, a checkpoint not trained)
are skipped with a note in the result, never silently.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from omnideep.config import config_from_dict, config_to_dict

__all__ = [
    "BaselineEntry",
    "LearnedEntry",
    "PerceptionBenchConfig",
    "TASK_METRICS",
    "load_bench_config",
    "run_perception_bench",
    "summarise",
    "task_metrics",
]

#: Tasks of the benchmark (``rejection`` is the free-space decision under rejection).
TASKS: tuple[str, ...] = ("freespace", "semantic", "layout", "place", "door", "rejection")
#: The metric each task ranks entries by, and whether higher is better.
TASK_METRICS: dict[str, tuple[str, bool]] = {
    "freespace": ("f", False),
    "semantic": ("pixel_accuracy", True),
    "layout": ("pixel_accuracy", True),
    "place": ("accuracy", True),
    "door": ("ap", True),
    "rejection": ("error_at_0.2", False),
}


@dataclass(frozen=True)
class LearnedEntry:
    """A trained perception network.

    Attributes:
        name: row name in the tables.
        checkpoint: the PerceptionModule checkpoint (exported per camera; MC-dropout runs it).
        label_source: the labels it was trained on (``omnidepth``, ``rangecam``, ``groundtruth``).
        description: training data and schedule, for the label-source study.
        mc_dropout: also score rejection by MC-dropout on the simulated splits.
    """

    name: str
    checkpoint: str
    label_source: str = "omnidepth"
    description: str = ""
    mc_dropout: bool = True


@dataclass(frozen=True)
class BaselineEntry:
    """An engineered baseline, fitted by the benchmark.

    Attributes:
        task: ``freespace``, ``semantic``, ``layout``, ``place`` or ``door``.
        method: a name of ``omnideep.baselines.<task>.METHODS``.
        train: the training split's key in :attr:`PerceptionBenchConfig.train`.
        label_source: training labels.
        max_frames: training frames (at most).
        per_sequence: train on the first this many frames of every sequence (``None``: all).
        settings: the method's settings (``omnideep baseline fit --set``).
        name: row name (default ``<task>-<method>``).
        features, classifier: what the method is made of, for the feature study.
        kind: ``engineered``, or ``learned-features`` for a classical classifier on learned
            features (table 6.5; not ranked as engineered).
    """

    task: str
    method: str
    train: str = "train"
    label_source: str = "groundtruth"
    max_frames: int = 256
    per_sequence: int | None = None
    settings: dict = field(default_factory=dict)
    name: str = ""
    features: str = ""
    classifier: str = ""
    kind: str = "engineered"

    @property
    def key(self) -> str:
        return self.name or f"{self.task}-{self.method}"


@dataclass(frozen=True)
class PerceptionBenchConfig:
    """The benchmark's inputs (``configs/bench/perception.yaml``; paths relative to the working
    directory).

    Attributes:
        splits: evaluation split name -> dataset folder (``test``, ``shift``).
        train: training split name -> dataset folder (for the baselines).
        zind: a ZInD tour folder (real panoramas; evaluation only), or empty.
        zind_max_panos: convert at most this many panoramas (``None``: all).
        per_sequence: frames scored from the start of every sequence of a split.
        mc_samples: MC-dropout passes per frame.
        learned: the networks.
        baselines: the engineered methods.
    """

    splits: dict = field(default_factory=dict)
    train: dict = field(default_factory=dict)
    zind: str = ""
    zind_max_panos: int | None = None
    per_sequence: int = 16
    mc_samples: int = 8
    learned: tuple[LearnedEntry, ...] = ()
    baselines: tuple[BaselineEntry, ...] = ()

    def __post_init__(self) -> None:
        from omnideep.commands.baseline import TASKS as BASELINE_TASKS

        names = [e.name for e in self.learned] + [b.key for b in self.baselines]
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValueError(f"entry names must be unique, repeated: {dup}")
        for b in self.baselines:
            if b.task not in BASELINE_TASKS:
                raise ValueError(f"baseline {b.key}: unknown task {b.task!r} (known: {list(BASELINE_TASKS)})")
            if b.kind not in ("engineered", "learned-features"):
                raise ValueError(f"baseline {b.key}: kind must be 'engineered' or 'learned-features', got {b.kind!r}")
            if b.train not in self.train:
                raise ValueError(f"baseline {b.key}: train split {b.train!r} is not in train {sorted(self.train)}")
        if self.per_sequence < 1 or self.mc_samples < 2:
            raise ValueError(f"per_sequence must be >= 1 and mc_samples >= 2, got {self.per_sequence}, {self.mc_samples}")


def load_bench_config(path: str | Path) -> PerceptionBenchConfig:
    """Read a benchmark YAML (``yaml.safe_load``); unknown fields are named in the error."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no such benchmark config")
    data = yaml.safe_load(path.read_text()) or {}
    return config_from_dict(PerceptionBenchConfig, data, source=str(path))


def _digest(*parts: Any) -> str:
    text = json.dumps(parts, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:10]


def _file_digest(path: Path) -> str:
    from omnideep.io import sha256_file

    return sha256_file(path)[:16]


def _write_json(path: Path, data: dict[str, Any]) -> None:
    from omnideep.io import atomic_write_text

    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(_clean(data), indent=1, sort_keys=True, allow_nan=False) + "\n")


def _clean(value: Any) -> Any:
    """NaN -> None, recursively (strict JSON)."""
    if isinstance(value, float) and value != value:
        return None
    if isinstance(value, dict):
        return {k: _clean(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_clean(v) for v in value]
    return value


def _camera_of(folder: Path) -> dict[str, Any]:
    from omnideep.data.manifest import read_manifest
    from omnideep.sim.simulator import RigConfig

    return RigConfig.from_dict(read_manifest(folder)["config"]["rig"]).camera.to_dict()


class _Job:
    """The steps of :func:`run_perception_bench` with their shared state (notes, progress)."""

    def __init__(self, config: PerceptionBenchConfig, work: Path, log: Any) -> None:
        self.config, self.work, self.log = config, Path(work), log
        self.notes: list[str] = []
        self.splits: dict[str, Path] = {}
        for name, folder in config.splits.items():
            folder = Path(folder)
            if (folder / "manifest.json").is_file():
                self.splits[name] = folder
            else:
                self.note(f"split {name}: {folder} has no manifest.json (generate it with `omnideep generate`); skipped")

    def note(self, text: str) -> None:
        self.notes.append(text)
        self.log(f"bench perception: {text}")

    # -- 1. baselines ---------------------------------------------------------------------

    def fit(self, entry: BaselineEntry) -> Path | None:
        from omnideep.commands.baseline import fit_baseline

        train = Path(self.config.train[entry.train])
        if not (train / "manifest.json").is_file():
            self.note(f"{entry.key}: training split {train} is missing; not fitted")
            return None
        digest = _digest(dataclasses.asdict(entry), str(train.resolve()), _manifest_checksum(train))
        path = self.work / "models" / f"{entry.key}-{digest}.skops"
        if path.is_file():
            return path
        self.log(f"bench perception: fitting {entry.key} on {train} ({entry.label_source}, {entry.max_frames} frames)")
        path.parent.mkdir(parents=True, exist_ok=True)
        try:
            summary = fit_baseline(entry.task, entry.method, train, entry.label_source, entry.max_frames,
                                   dict(entry.settings), path, per_sequence=entry.per_sequence)
        except (ValueError, FileNotFoundError) as exc:
            self.note(f"{entry.key}: fit failed: {exc}")
            return None
        self.log(f"bench perception: fitted {entry.key} in {summary['fit_seconds']} s")
        return path

    # -- 2. learned -----------------------------------------------------------------------

    def onnx_for(self, entry: LearnedEntry, camera: dict[str, Any]) -> Path | None:
        from omnideep.export.onnx import export_onnx
        from omnideep.models.perception_module import net_from_checkpoint

        ckpt = Path(entry.checkpoint)
        if not ckpt.is_file():
            return None
        path = self.work / "onnx" / f"{entry.name}-{_digest(_file_digest(ckpt), camera)}.onnx"
        if not path.is_file():
            self.log(f"bench perception: exporting {entry.name} for a {camera['width']}x{camera['height']} camera")
            path.parent.mkdir(parents=True, exist_ok=True)
            export_onnx(net_from_checkpoint(ckpt, camera=camera), path, opset=17, dynamo=True)
        return path

    # -- 3. scores ------------------------------------------------------------------------

    def cached(self, name: str, split: str, digest: str, compute: Any) -> dict[str, Any]:
        path = self.work / "results" / name / f"{split}-{digest}.json"
        if path.is_file():
            return json.loads(path.read_text())
        self.log(f"bench perception: scoring {name} on {split}")
        start = time.perf_counter()
        try:
            result = _clean(compute())
        except (ValueError, FileNotFoundError, KeyError) as exc:
            result = {"error": str(exc)}
            self.note(f"{name} on {split}: {exc}")
        result["bench_seconds"] = round(time.perf_counter() - start, 1)
        _write_json(path, result)
        return result

    def score_learned(self, entry: LearnedEntry, zind: Any) -> dict[str, Any]:
        from omnideep.commands.eval import evaluate

        ckpt = Path(entry.checkpoint)
        if not ckpt.is_file():
            self.note(f"{entry.name}: checkpoint {ckpt} not found (train it: docs/benchmark.md); skipped")
            return {}
        out: dict[str, Any] = {}
        for split, folder in self.splits.items():
            camera = _camera_of(folder)
            model = self.onnx_for(entry, camera)
            mc = ckpt if entry.mc_dropout else None
            digest = _digest(_file_digest(ckpt), str(folder.resolve()), _manifest_checksum(folder),
                             self.config.per_sequence, self.config.mc_samples if mc else 0)
            out[split] = self.cached(entry.name, split, digest, lambda m=model, f=folder, c=mc: evaluate(
                m, f, per_sequence=self.config.per_sequence, mc_dropout=c, mc_samples=self.config.mc_samples))
            out[split]["size_bytes"] = model.stat().st_size
        if zind is not None:
            model = self.onnx_for(entry, zind.camera.to_dict())
            digest = _digest(_file_digest(ckpt), zind.digest)
            out["zind"] = self.cached(entry.name, "zind", digest, lambda: zind.score_model(model))
        return out

    def score_baseline(self, entry: BaselineEntry, path: Path | None, zind: Any) -> dict[str, Any]:
        from omnideep.commands.baseline import evaluate_baseline

        if path is None:
            return {}
        out: dict[str, Any] = {}
        for split, folder in self.splits.items():
            digest = _digest(path.name, str(folder.resolve()), _manifest_checksum(folder), self.config.per_sequence)
            out[split] = self.cached(entry.key, split, digest, lambda f=folder: evaluate_baseline(
                path, f, None, per_sequence=self.config.per_sequence))
            out[split]["size_bytes"] = path.stat().st_size
        if zind is not None:
            out["zind"] = self.cached(entry.key, "zind", _digest(path.name, zind.digest), lambda: zind.score_baseline(path))
        return out


def _manifest_checksum(folder: Path) -> str:
    from omnideep.data.manifest import read_manifest

    return str(read_manifest(folder).get("checksum", ""))


class _Zind:
    """The ZInD tour converted once, lazily (only when some result is not cached yet)."""

    def __init__(self, root: Path, max_panos: int | None, log: Any) -> None:
        from omnideep.sim.simulator import RigConfig

        self.root, self.max_panos, self.log = root, max_panos, log
        self.camera = RigConfig().camera
        listing = sorted(p.name for p in (root / "panos").glob("*")) if (root / "panos").is_dir() else []
        self.digest = _digest(str(root.resolve()), listing, max_panos, self.camera.to_dict())
        self._frames: list[Any] | None = None
        self.info: dict[str, Any] = {}

    @property
    def frames(self) -> list[Any]:
        if self._frames is None:
            from omnideep.realdata.zind import convert_tour

            self.log(f"bench perception: converting the ZInD tour {self.root}")
            conv = convert_tour(self.root, self.camera, max_panos=self.max_panos, progress=True)
            if not conv.frames:
                raise ValueError(f"{self.root}: no panorama image could be read ({len(conv.skipped)} skipped)")
            self._frames = conv.frames
            self.info = {"frames": len(conv.frames), "skipped": conv.skipped}
        return self._frames

    def score_model(self, model: Path) -> dict[str, Any]:
        from omnideep.commands.eval_real import score_model

        return score_model(model, self.frames, self.camera) | {"data": {"path": str(self.root), **self.info}}

    def score_baseline(self, path: Path) -> dict[str, Any]:
        from omnideep.commands.eval_real import score_baseline

        return score_baseline(path, self.frames, self.camera) | {"data": {"path": str(self.root), **self.info}}


def run_perception_bench(config: PerceptionBenchConfig, work: str | Path, *, log: Any = None) -> dict[str, Any]:
    """Fit, export, score and summarise (see the module docstring). Returns the summary JSON."""
    log = log or (lambda text: print(text, file=sys.stderr))
    job = _Job(config, Path(work), log)
    zind = None
    if config.zind:
        root = Path(config.zind)
        if (root / "zind_data.json").is_file():
            zind = _Zind(root, config.zind_max_panos, log)
        else:
            job.note(f"zind: {root} has no zind_data.json (the real tour is absent); real-image columns skipped")
    results: dict[str, dict[str, Any]] = {}
    entries: dict[str, dict[str, Any]] = {}
    for entry in config.learned:
        results[entry.name] = job.score_learned(entry, zind)
        entries[entry.name] = {"kind": "learned", "label_source": entry.label_source,
                               "description": entry.description, "features": "learned CNN",
                               "classifier": "CNN heads"}
    for entry in config.baselines:
        path = job.fit(entry)
        results[entry.key] = job.score_baseline(entry, path, zind)
        entries[entry.key] = {"kind": entry.kind, "task": entry.task, "method": entry.method,
                              "label_source": entry.label_source, "train_frames": entry.max_frames,
                              "features": entry.features, "classifier": entry.classifier}
    splits = list(job.splits) + (["zind"] if zind is not None else [])
    summary = summarise(results, entries, splits)
    from omnideep.commands.bench import cpu_name

    summary.update({
        "benchmark": "perception",
        "date": time.strftime("%Y-%m-%d"),
        "cpu": cpu_name(),
        "python": platform.python_version(),
        "config": config_to_dict(config),
        "notes": job.notes,
        "splits": splits,
        "entries": entries,
    })
    return _clean(summary)


def task_metrics(task: str, result: dict[str, Any]) -> list[dict[str, Any]]:
    """The figures of ``task`` in one scored result (one dict; several for ``rejection``, one
    per rejection score). Empty when the result does not cover the task."""
    if not result or "error" in result:
        return []
    if task == "rejection":
        rej = result.get("rejection") or {}
        rows = []
        for score, table in (rej.get("by") or {}).items():
            rows.append({"score": score, **{k: table.get(k) for k in ("error_at_0", "error_at_0.1", "error_at_0.2",
                                                                       "error_at_0.3", "error_at_0.4", "aurc")}})
        return rows
    block = result.get(task)
    if not isinstance(block, dict):
        return []
    if task == "freespace":
        fpr, tpr = block.get("fpr"), block.get("tpr")
        f = None if fpr is None or tpr is None else (2.0 * fpr + (1.0 - tpr)) / 3.0
        out = {"fpr": fpr, "tpr": tpr, "f": f, "auc": block.get("auc"), "roc": block.get("roc")}
    elif task in ("semantic", "layout"):
        out = {k: block.get(k) for k in ("pixel_accuracy", "miou", "iou", "confusion")}
    elif task == "place":
        out = {k: block.get(k) for k in ("accuracy", "per_class", "confusion")}
    else:
        out = {k: block.get(k) for k in ("ap", "state_accuracy", "door_columns")}
    primary = TASK_METRICS[task][0]
    return [out] if out.get(primary) is not None else []


def _speed(result: dict[str, Any]) -> dict[str, Any]:
    wall = result.get("latency_ms", result.get("ms_per_frame"))
    cpu = result.get("latency_cpu_ms", result.get("cpu_ms_per_frame"))
    return {"ms": wall, "cpu_ms": cpu, "size_bytes": result.get("size_bytes"), "frames": result.get("frames")}


def summarise(results: dict[str, dict[str, Any]], entries: dict[str, dict[str, Any]], splits: list[str]) -> dict[str, Any]:
    """Per-task tables from the scored results.

    Args:
        results: entry name -> split -> a result of ``omnideep eval`` / ``baseline eval``.
        entries: entry name -> its description (``kind`` learned / engineered, ...).
        splits: the splits, in column order.

    Returns:
        ``{"tasks": {task: {"metric", "higher_is_better", "thesis", "rows", "best", "speedup"}}}``;
        each row has ``name``, the entry's description, per split its task figures
        (:func:`task_metrics`) and speed (``ms``, ``cpu_ms``: median per frame, wall clock and CPU;
        ``size_bytes``). ``best[kind][split]`` names the best row; ``speedup`` is the best
        engineered row's CPU milliseconds over the best learned row's, on the first split.
    """
    from omnideep.benchmark.thesis import THESIS

    tasks: dict[str, Any] = {}
    for task in TASKS:
        metric, higher = TASK_METRICS[task]
        base_task = "freespace" if task == "rejection" else task
        rows = []
        for name, by_split in results.items():
            info = entries[name]
            if info["kind"] != "learned" and info.get("task") != base_task:
                continue
            variants: dict[str, list[dict[str, Any]]] = {s: task_metrics(task, by_split.get(s, {})) for s in splits}
            scores = sorted({v.get("score", "") for vs in variants.values() for v in vs})
            for score in scores:
                row = {"name": name if not score else f"{name} [{score}]", "entry": name, **info}
                if score:
                    row["score"] = score
                for s in splits:
                    match = [v for v in variants[s] if v.get("score", "") == score]
                    if match:
                        row[s] = {k: v for k, v in match[0].items() if k != "score"} | _speed(by_split[s])
                if any(s in row for s in splits):
                    rows.append(row)
        best: dict[str, dict[str, str]] = {"learned": {}, "engineered": {}}
        for kind in best:
            for s in splits:
                cands = [(r[s][metric], r["name"]) for r in rows if r["kind"] == kind and s in r and r[s].get(metric) is not None]
                if cands:
                    best[kind][s] = (max if higher else min)(cands)[1]
        speedup = None
        first = splits[0] if splits else None
        if first and first in best["learned"] and first in best["engineered"]:
            by_name = {r["name"]: r for r in rows}
            fast, slow = by_name[best["learned"][first]][first].get("cpu_ms"), by_name[best["engineered"][first]][first].get("cpu_ms")
            if fast and slow:
                speedup = slow / fast
        thesis = THESIS[task]
        tasks[task] = {"metric": metric, "higher_is_better": higher, "rows": rows, "best": best, "speedup": speedup,
                       "thesis": dataclasses.asdict(thesis)}
    return {"tasks": tasks}
