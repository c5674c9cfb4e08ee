"""``omnideep bench report``: the markdown report of a ``bench perception`` JSON, with figures.

Every number in the report is read from the JSON the benchmark wrote; nothing is typed in
(the thesis's figures come from :data:`omnideep.benchmark.thesis.THESIS` through the JSON).
Figures (matplotlib, ``Agg``): free-space ROC curves, confusion matrices of the best learned
and best engineered entry, risk–coverage curves of the rejection scores, and speed against
accuracy. :func:`headline_rows` is the table the README quotes.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

__all__ = ["headline_rows", "render_markdown", "write_report"]

_TASK_TITLES = {
    "freespace": "Free space",
    "semantic": "Semantic segmentation (floor / vertical / clutter)",
    "layout": "Surface layout (plane-x / plane-y / plane-z)",
    "place": "Place category (corridor / doorway / open space / room)",
    "door": "Doors (per-azimuth presence)",
    "rejection": "Free space under rejection",
}
#: Task order of the report (the JSON's keys are sorted).
_ORDER = ("freespace", "semantic", "layout", "place", "door", "rejection")
_METRIC_TITLES = {"f": "f = (2 FPR + FNR) / 3", "pixel_accuracy": "pixel accuracy", "accuracy": "accuracy",
                  "ap": "AP", "error_at_0.2": "error at 20 % rejection"}
_SPLIT_TITLES = {"test": "test (unseen buildings)", "shift": "shift (held-out styles, camera)", "zind": "ZInD (real)"}


def _ordered(tasks: dict[str, Any]) -> list[tuple[str, Any]]:
    return [(t, tasks[t]) for t in _ORDER if t in tasks]


def _num(value: Any, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}f}"


def _cell(task: str, cell: dict[str, Any] | None) -> str:
    """One split's figures of one row, as the thesis's tables state them."""
    if not cell:
        return "—"
    if task == "freespace":
        return f"{_num(cell.get('fpr'))} / {_num(cell.get('tpr'))}"
    if task in ("semantic", "layout"):
        return f"{_num(cell.get('pixel_accuracy'))} ({_num(cell.get('miou'))})"
    if task == "place":
        return _num(cell.get("accuracy"))
    if task == "door":
        return _num(cell.get("ap"))
    return f"{_num(cell.get('error_at_0'))} → {_num(cell.get('error_at_0.2'))}"


def _cell_heading(task: str) -> str:
    return {"freespace": "FPR / TPR", "semantic": "acc (mIoU)", "layout": "acc (mIoU)", "place": "accuracy",
            "door": "AP", "rejection": "error 0 % → 20 %"}[task]


def _thesis(task: str, thesis: dict[str, Any], split: str) -> str:
    value = thesis.get("test" if split == "test" else "shift" if split == "shift" else None)
    if value is None:
        return "—"
    if isinstance(value, (list, tuple)):
        sep = " → " if task == "rejection" else " / "
        return sep.join(f"{v:.3f}" for v in value)
    return f"{value:.3f}"


def _ms(cell: dict[str, Any] | None) -> str:
    if not cell or cell.get("cpu_ms") is None:
        return "—"
    return f"{cell['cpu_ms']:.1f}"


def _size(cell: dict[str, Any] | None) -> str:
    if not cell or not cell.get("size_bytes"):
        return "—"
    return f"{cell['size_bytes'] / 1e6:.2f} MB"


def headline_rows(summary: dict[str, Any]) -> list[list[str]]:
    """Per task: the best learned and best engineered figure on each split, the thesis, the
    speed-up (rows of strings; the first is the heading)."""
    splits = summary["splits"]
    head = ["task", "metric"]
    for s in splits:
        head += [f"learned {s}", f"engineered {s}"]
    head += ["thesis", "speed-up"]
    rows = [head]
    for task, table in _ordered(summary["tasks"]):
        by_name = {r["name"]: r for r in table["rows"]}
        row = [task, _cell_heading(task)]
        for s in splits:
            for kind in ("learned", "engineered"):
                name = table["best"][kind].get(s)
                row.append(_cell(task, by_name[name].get(s)) if name else "—")
        row.append(_thesis(task, table["thesis"], "test"))
        row.append("—" if table["speedup"] is None else f"{table['speedup']:.0f}×")
        rows.append(row)
    return rows


def _table(rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(rows[0]) + " |", "|" + "---|" * len(rows[0])]
    lines += ["| " + " | ".join(r) + " |" for r in rows[1:]]
    return "\n".join(lines)


def _task_section(task: str, table: dict[str, Any], splits: list[str]) -> str:
    heading = ["entry", "kind", "labels"] + [f"{_SPLIT_TITLES.get(s, s)}: {_cell_heading(task)}" for s in splits]
    heading += ["CPU ms/frame", "size"]
    rows = [heading]
    for r in table["rows"]:
        first = next((r[s] for s in splits if s in r), None)
        labels = r.get("label_source", "")
        if r.get("train_frames"):
            labels += f", {r['train_frames']} frames"
        rows.append([r["name"], r["kind"], labels] + [_cell(task, r.get(s)) for s in splits]
                    + [_ms(first), _size(first)])
    best = table["best"]
    text = [f"### {_TASK_TITLES[task]}", "",
            f"Ranked by {_METRIC_TITLES[table['metric']]} ({'higher' if table['higher_is_better'] else 'lower'} is better). "
            f"Thesis: {_thesis(task, table['thesis'], 'test')} on its Dataset I"
            + (f", {_thesis(task, table['thesis'], 'shift')} on Dataset II" if table["thesis"].get("shift") else "")
            + f" ({table['thesis']['source']}, {table['thesis']['method']}).", ""]
    text.append(_table(rows))
    for kind in ("learned", "engineered"):
        if best[kind]:
            text.append("")
            text.append(f"Best {kind}: " + "; ".join(f"{s} {n}" for s, n in best[kind].items()) + ".")
    if table["speedup"] is not None:
        text.append(f"Speed-up of the best learned over the best engineered entry (CPU ms per frame, {splits[0]}): "
                    f"{table['speedup']:.0f}×. The learned figure is the whole network, every head at once.")
    return "\n".join(text)


def _rejection_section(table: dict[str, Any], splits: list[str]) -> str:
    rates = ("error_at_0", "error_at_0.1", "error_at_0.2", "error_at_0.3", "error_at_0.4", "aurc")
    text = ["### Rejection tables (as thesis tables 3.1 / 3.2)", ""]
    for s in splits:
        rows = [["entry [score]"] + [r.replace("error_at_", "") if r != "aurc" else "AURC" for r in rates]]
        for r in table["rows"]:
            if s in r:
                rows.append([r["name"]] + [_num(r[s].get(k), 4) for k in rates])
        if len(rows) > 1:
            text += [f"Error of the free-space decision at rejection rates, {_SPLIT_TITLES.get(s, s)}:", "", _table(rows), ""]
    return "\n".join(text)


def _feature_study(summary: dict[str, Any]) -> str:
    table = summary["tasks"]["place"]
    splits = summary["splits"]
    rows = [["features", "classifier", "kind"] + [f"{s} accuracy" for s in splits] + ["CPU ms/frame"]]
    for r in table["rows"]:
        first = next((r[s] for s in splits if s in r), None)
        rows.append([r.get("features") or r["name"], r.get("classifier", ""), r["kind"]]
                    + [_num((r.get(s) or {}).get("accuracy")) for s in splits] + [_ms(first)])
    return "\n".join(["### Learned vs engineered features (as thesis tables 6.1–6.5)", "",
                      "Place recognition with each feature and classifier, scored on the same frames; "
                      "`learned-features` rows put a classical classifier on the learned network's pooled "
                      "encoder features (thesis table 6.5 used ImageNet CNNs; ours is trained on our own "
                      "simulated frames with depth-derived labels).", "", _table(rows)])


def _label_study(summary: dict[str, Any]) -> str:
    splits = summary["splits"]
    learned = [n for n, e in summary.get("entries", {}).items() if e.get("kind") == "learned"]
    if not learned:
        return ""
    rows = [["model", "labels", "split"] + [t for t, _ in _ordered(summary["tasks"]) if t != "rejection"]]
    for name in learned:
        for s in splits:
            cells = []
            for task, table in _ordered(summary["tasks"]):
                if task == "rejection":
                    continue
                row = next((r for r in table["rows"] if r["name"] == name), None)
                cells.append(_cell(task, (row or {}).get(s)))
            rows.append([name, summary["entries"][name].get("label_source", ""), s] + cells)
    desc = [f"- `{n}`: {summary['entries'][n].get('description', '')}" for n in learned]
    return "\n".join(["### Label-source study", "",
                      "The same network trained on range-camera labels, omni-depth labels and the renderer's "
                      "ground truth; free space as FPR / TPR, semantic and layout as accuracy (mIoU).", ""]
                     + desc + ["", _table(rows)])


def render_markdown(summary: dict[str, Any], figures: dict[str, str]) -> str:
    """The report's markdown; ``figures`` maps a figure key to its path relative to the report."""
    splits = summary["splits"]
    cfg = summary.get("config", {})
    parts = [
        "# Benchmark: learned vs engineered perception",
        "",
        "Written by `omnideep bench report` from the JSON of `omnideep bench perception` "
        f"(`--config configs/bench/perception.yaml`) on {summary.get('date', '?')}, {summary.get('cpu', '?')}. "
        "Every number below was measured by that run; rerun both commands to regenerate this page:",
        "",
        "```sh",
        "omnideep bench perception --config configs/bench/perception.yaml --work runs/bench-perception \\",
        "    --json docs/results/benchmark_perception.json",
        "omnideep bench report --results docs/results/benchmark_perception.json --out docs/benchmark.md",
        "```",
        "",
        f"Splits: {', '.join(_SPLIT_TITLES.get(s, s) for s in splits)}; the first {cfg.get('per_sequence', '?')} "
        "frames of every sequence of each simulated split (every unseen building counts), every readable "
        "ZInD panorama. Timings are medians of process CPU time per frame (all threads summed, so spreading "
        "over cores buys nothing; the ONNX model runs on one thread; the machine was "
        "shared; wall-clock medians are in the JSON); the learned figure runs every head at once.",
        "The benchmark fits every baseline itself, on the first frames of the training buildings "
        "(the `labels` column gives the label source and the number of training frames, set per entry "
        "in the config to keep the run within a few CPU hours); the baselines' own pages "
        "(docs/baselines-*.md) train some of them on more frames and measure them under the thesis's "
        "protocols, so their figures there differ from these.",
        "",
    ]
    if summary.get("notes"):
        parts += ["Notes from the run:", ""] + [f"- {n}" for n in summary["notes"]] + [""]
    parts += ["## Headline", "", _table(headline_rows(summary)), ""]
    if "speed" in figures:
        parts += [f"![speed vs accuracy]({figures['speed']})", ""]
    parts += ["## Per task", ""]
    for task, table in _ordered(summary["tasks"]):
        parts += [_task_section(task, table, splits), ""]
        if task == "freespace" and "roc" in figures:
            parts += [f"![free-space ROC]({figures['roc']})", ""]
        if task == "rejection":
            parts += [_rejection_section(table, splits)]
            if "risk" in figures:
                parts += [f"![risk-coverage]({figures['risk']})", ""]
    if "confusion" in figures:
        parts += ["### Confusion matrices (test)", "", f"![confusion matrices]({figures['confusion']})", ""]
    parts += [_feature_study(summary), "", _label_study(summary), ""]
    return "\n".join(parts)


def write_report(results: str | Path, out: str | Path, *, figures: str | Path | None = None) -> Path:
    """Render ``results`` (a ``bench perception`` JSON) into the markdown ``out`` and its
    figures (PNG, in ``figures``, default ``figures/`` beside ``out``). Returns ``out``."""
    from omnideep.io import atomic_write_text

    results, out = Path(results), Path(out)
    if not results.is_file():
        raise FileNotFoundError(f"{results}: no benchmark results (run `omnideep bench perception` first)")
    summary = json.loads(results.read_text())
    if summary.get("benchmark") != "perception" or "tasks" not in summary:
        raise ValueError(f"{results}: not a `bench perception` result (no 'tasks')")
    folder = Path(figures) if figures is not None else out.parent / "figures"
    folder.mkdir(parents=True, exist_ok=True)
    paths = _figures(summary, folder)
    rel = {k: os.path.relpath(v, out.parent) for k, v in paths.items()}
    out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(out, render_markdown(summary, rel))
    return out


def _figures(summary: dict[str, Any], folder: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out: dict[str, Path] = {}
    tasks, splits = summary["tasks"], summary["splits"]

    def save(fig: Any, key: str) -> None:
        path = folder / f"benchmark_{key}.png"
        tmp = path.with_suffix(".tmp.png")
        fig.savefig(tmp, dpi=90, bbox_inches="tight")
        plt.close(fig)
        os.replace(tmp, path)
        out[key] = path

    sim = [s for s in splits if s != "zind"] + (["zind"] if "zind" in splits else [])
    free = tasks["freespace"]["rows"]
    with_roc = [s for s in sim if any((r.get(s) or {}).get("roc") for r in free)]
    if with_roc:
        fig, axes = plt.subplots(1, len(with_roc), figsize=(4.2 * len(with_roc), 4), squeeze=False)
        for ax, s in zip(axes[0], with_roc, strict=True):
            for r in free:
                cell = r.get(s) or {}
                if cell.get("roc"):
                    style = "-" if r["kind"] == "learned" else "--"
                    ax.plot(cell["roc"]["fpr"], cell["roc"]["tpr"], style, label=f"{r['name']} ({_num(cell.get('auc'))})")
                    ax.plot([cell["fpr"]], [cell["tpr"]], "o", ms=3, color=ax.lines[-1].get_color())
            ax.set(title=f"free space, {s}", xlabel="FPR (obstacle called floor)", ylabel="TPR", xlim=(0, 0.3), ylim=(0.5, 1.0))
            ax.legend(fontsize=6, loc="lower right")
        save(fig, "roc")

    rej = tasks["rejection"]["rows"]
    with_rej = [s for s in sim if any(s in r for r in rej)]
    if with_rej:
        rates = (0.0, 0.1, 0.2, 0.3, 0.4)
        fig, axes = plt.subplots(1, len(with_rej), figsize=(4.2 * len(with_rej), 4), squeeze=False)
        for ax, s in zip(axes[0], with_rej, strict=True):
            # one curve per entry: its score with the lowest AURC on this split
            best: dict[str, dict[str, Any]] = {}
            for r in rej:
                if s in r and r[s].get("aurc") is not None:
                    if r["entry"] not in best or r[s]["aurc"] < best[r["entry"]][s]["aurc"]:
                        best[r["entry"]] = r
            for r in best.values():
                errors = [r[s].get(f"error_at_{x:g}") for x in rates]
                if all(e is not None for e in errors):
                    ax.plot([1 - x for x in rates], errors, "-o" if r["kind"] == "learned" else "--s", ms=3,
                            label=r["name"])
            ax.set(title=f"{s}: best score per entry", xlabel="coverage", ylabel="free-space error (risk)",
                   yscale="log")
            ax.invert_xaxis()
            ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.15), ncol=2)
        save(fig, "risk")

    first = sim[0] if sim else None
    panels = []
    from omnideep.classes import LAYOUT, PLACE, SEMANTIC

    for task, names in (("semantic", SEMANTIC[:3]), ("layout", LAYOUT), ("place", PLACE)):
        by_name = {r["name"]: r for r in tasks[task]["rows"]}
        for kind in ("learned", "engineered"):
            name = tasks[task]["best"][kind].get(first) if first else None
            cell = (by_name.get(name) or {}).get(first) or {}
            if cell.get("confusion"):
                panels.append((task, kind, name, cell["confusion"], names))
    if panels:
        import numpy as np

        cols = min(len(panels), 4)
        rows_n = (len(panels) + cols - 1) // cols
        fig, axes = plt.subplots(rows_n, cols, figsize=(3.4 * cols, 3.4 * rows_n), squeeze=False)
        for ax in axes.ravel():
            ax.axis("off")
        for ax, (task, kind, name, m, names) in zip(axes.ravel(), panels, strict=False):
            m = np.asarray(m, float)
            norm = m / np.maximum(m.sum(1, keepdims=True), 1)
            ax.axis("on")
            ax.imshow(norm, vmin=0, vmax=1, cmap="Blues")
            for i in range(norm.shape[0]):
                for j in range(norm.shape[1]):
                    ax.text(j, i, f"{norm[i, j]:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if norm[i, j] > 0.6 else "black")
            k = norm.shape[0]
            ax.set_xticks(range(k), names[:k], fontsize=7)
            ax.set_yticks(range(k), names[:k], fontsize=7)
            ax.set_title(f"{task}, {kind}\n{name}", fontsize=8)
            ax.set_xlabel("predicted", fontsize=7)
            ax.set_ylabel("true", fontsize=7)
        fig.tight_layout()
        save(fig, "confusion")

    points = []
    for task in ("freespace", "semantic", "layout", "place", "door"):
        metric, higher = tasks[task]["metric"], tasks[task]["higher_is_better"]
        for r in tasks[task]["rows"]:
            cell = r.get(first) if first else None
            if cell and cell.get("cpu_ms") and cell.get(metric) is not None:
                value = cell[metric] if higher else 1.0 - cell[metric]
                points.append((task, r["kind"], cell["cpu_ms"], value))
    if points:
        fig, ax = plt.subplots(figsize=(6, 4))
        markers = {"freespace": "o", "semantic": "s", "layout": "^", "place": "D", "door": "v"}
        colours = {"learned": "tab:blue", "engineered": "tab:orange", "learned-features": "tab:green"}
        for task, kind, ms, value in points:
            ax.scatter(ms, value, marker=markers[task], color=colours.get(kind, "grey"), s=30)
        for task, m in markers.items():
            ax.scatter([], [], marker=m, color="black", label=task)
        for kind, c in colours.items():
            ax.scatter([], [], marker="o", color=c, label=kind)
        ax.set(xscale="log", xlabel=f"CPU ms per frame ({first})",
               ylabel="accuracy (free space: 1 − f)", title="speed vs accuracy")
        ax.legend(fontsize=7, ncol=2)
        save(fig, "speed")
    return out
