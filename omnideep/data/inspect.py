"""Validate a dataset folder and summarise it: counts, class and place frequencies, checksum.

:func:`inspect_dataset` checks, for one split folder,

1. ``manifest.json`` is present, parseable and of this format version, and complete;
2. every planned shard is present, its SHA-256 equals the manifest's, it reads back with the
   dtypes and shapes of :data:`omnideep.data.shards.FIELD_SPECS` and of the manifest's
   ``fields``, holds the planned number of frames, and its ``sequence``/``index`` fields
   match the planned sequences;
3. every building file is present with its checksum;

and gathers statistics while reading. Problems never raise: each becomes one error line
that names the file, and the report's ``ok`` is false. :func:`inspect_root` does the same for
a folder of split folders (``DIR/train``, ``DIR/val``, ...) and also checks that no two
splits share a building seed.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from omnideep.classes import DOOR_STATE, IGNORE, LAYOUT, PLACE, SEMANTIC
from omnideep.data.manifest import MANIFEST_NAME, ManifestError, dataset_checksum, read_manifest
from omnideep.data.shards import STACKED_FIELDS, ShardError, read_npz, validate_shard_arrays
from omnideep.io import sha256_bytes, sha256_file

__all__ = ["inspect_dataset", "inspect_root", "is_dataset", "split_folders"]


def is_dataset(path: Path) -> bool:
    """Whether ``path`` is one split folder (holds a ``manifest.json``)."""
    return (Path(path) / MANIFEST_NAME).is_file()


def split_folders(root: Path) -> list[Path]:
    """The split folders directly under ``root`` (sorted by name)."""
    return sorted(p for p in Path(root).iterdir() if p.is_dir() and is_dataset(p))


def _frequencies(counts: np.ndarray, names: tuple[str, ...]) -> dict[str, float]:
    total = counts.sum()
    return {n: (float(c) / float(total) if total else 0.0) for n, c in zip(names, counts, strict=True)}


def _planned_sequence_index(manifest: dict[str, Any], first: int, count: int) -> tuple[np.ndarray, np.ndarray]:
    """The planned ``(sequence, index)`` of dataset frames ``first .. first + count``."""
    seq = np.full(count, -1, np.int64)
    idx = np.full(count, -1, np.int64)
    for s in manifest["sequences"]:
        lo, hi = max(first, s["first_frame"]), min(first + count, s["first_frame"] + s["frames"])
        if lo < hi:
            seq[lo - first : hi - first] = s["index"]
            idx[lo - first : hi - first] = np.arange(lo - s["first_frame"], hi - s["first_frame"])
    return seq, idx


def inspect_dataset(root: Path) -> dict[str, Any]:
    """Validate and summarise the split folder ``root``.

    Returns:
        A JSON-ready report: ``ok``, ``errors`` (each naming a file), ``split``, ``frames``,
        ``shards``, ``sequences``, ``buildings``, ``styles`` (frames per style),
        ``class_frequencies`` (semantic classes over valid omni pixels),
        ``layout_frequencies``, ``place_frequencies`` (over frames), ``door_states`` (door
        rows per state), ``range_mean_m``, ``bytes`` and ``checksum``.
    """
    root = Path(root)
    report: dict[str, Any] = {"path": str(root), "ok": False, "errors": []}
    errors: list[str] = report["errors"]
    try:
        manifest = read_manifest(root)
    except ManifestError as e:
        errors.append(str(e))
        return report
    report["split"] = manifest["split"]
    report["seed"] = manifest["seed"]
    if not manifest["complete"] or manifest["missing_shards"]:
        names = ", ".join(manifest["missing_shards"]) or "(unlisted)"
        errors.append(f"{root / MANIFEST_NAME}: dataset is incomplete; missing shards: {names}")

    semantic = np.zeros(len(SEMANTIC), np.int64)
    layout = np.zeros(len(LAYOUT), np.int64)
    place = np.zeros(len(PLACE), np.int64)
    doors = np.zeros(len(DOOR_STATE), np.int64)
    range_sum, range_n, frames, total_bytes = 0.0, 0, 0, 0
    seq_to_building = {s["index"]: s["building"] for s in manifest["sequences"]}
    building_style = {b["index"]: b["style"] for b in manifest["buildings"]}
    styles: dict[str, int] = {}
    shard_sums: list[str] = []
    fields = manifest["fields"]

    for shard in manifest["shards"]:
        path = root / shard["file"]
        if not path.is_file():
            errors.append(f"{path}: shard {shard['index']} is missing")
            continue
        actual = sha256_file(path)
        total_bytes += path.stat().st_size
        if shard["sha256"] is None or actual != shard["sha256"]:
            errors.append(f"{path}: checksum mismatch (manifest {shard['sha256']}, file {actual})")
            continue
        try:
            arrays, content = read_npz(path)
            shard_sums.append(content)
            if content != shard["content_sha256"]:
                raise ShardError(f"{path}: content digest {content} differs from the manifest's {shard['content_sha256']}")
            n, _ = validate_shard_arrays(arrays, source=str(path), frames=shard["frames"])
            for name in STACKED_FIELDS:
                want = fields.get(name)
                if want is None or list(arrays[name].shape[1:]) != want["shape"] or str(arrays[name].dtype) != want["dtype"]:
                    raise ShardError(
                        f"{path}: field {name!r} is {arrays[name].dtype}{arrays[name].shape[1:]} per frame, "
                        f"manifest says {want}"
                    )
            seq, idx = _planned_sequence_index(manifest, shard["first_frame"], n)
            if not (np.array_equal(seq, arrays["sequence"]) and np.array_equal(idx, arrays["index"])):
                raise ShardError(f"{path}: its frames' sequence/index fields do not match the manifest's plan")
        except ShardError as e:
            errors.append(str(e))
            continue
        frames += n
        valid = arrays["omni_valid"]
        sem = arrays["omni_semantic"][valid]
        semantic += np.bincount(sem[sem != IGNORE], minlength=len(SEMANTIC))[: len(SEMANTIC)]
        lay = arrays["omni_layout"][valid]
        layout += np.bincount(lay[lay != IGNORE], minlength=len(LAYOUT))[: len(LAYOUT)]
        pl = arrays["place"]
        place += np.bincount(pl[pl != IGNORE], minlength=len(PLACE))[: len(PLACE)]
        st = arrays["doors"][:, 6].astype(np.int64)
        doors += np.bincount(st[(st >= 0) & (st < len(DOOR_STATE))], minlength=len(DOOR_STATE))
        rng = arrays["omni_range"][valid]
        rng = rng[rng > 0]
        range_sum += float(rng.sum(dtype=np.float64))
        range_n += rng.size
        for s, c in zip(*np.unique(arrays["sequence"], return_counts=True), strict=True):
            style = building_style.get(seq_to_building.get(int(s), -1), "?")
            styles[style] = styles.get(style, 0) + int(c)

    for b in manifest["buildings"]:
        path = root / b["file"]
        if not path.is_file():
            errors.append(f"{path}: building {b['index']} is missing")
        elif b["sha256"] is None or sha256_file(path) != b["sha256"]:
            errors.append(f"{path}: checksum mismatch (manifest {b['sha256']})")

    checksum = dataset_checksum(shard_sums)
    if not errors and checksum != manifest["checksum"]:
        errors.append(f"{root / MANIFEST_NAME}: checksum {manifest['checksum']} does not match the shards ({checksum})")
    counts = manifest["counts"]
    if not errors and frames != counts["frames"]:
        errors.append(f"{root / MANIFEST_NAME}: counts.frames is {counts['frames']} but the shards hold {frames}")
    report.update(
        ok=not errors,
        frames=frames,
        shards=len(manifest["shards"]),
        sequences=counts["sequences"],
        buildings=counts["buildings"],
        building_seeds=[b["seed"] for b in manifest["buildings"]],
        styles=dict(sorted(styles.items())),
        class_frequencies=_frequencies(semantic, SEMANTIC),
        layout_frequencies=_frequencies(layout, LAYOUT),
        place_frequencies=_frequencies(place, PLACE),
        door_states={n: int(c) for n, c in zip(DOOR_STATE, doors, strict=True)},
        range_mean_m=range_sum / range_n if range_n else 0.0,
        bytes=total_bytes,
        # A checksum of a damaged or incomplete dataset would name data that does not exist.
        checksum=checksum if not errors else None,
    )
    return report


def inspect_root(root: Path) -> dict[str, Any]:
    """Validate a split folder, or every split folder under ``root``.

    Returns:
        For a split folder, :func:`inspect_dataset`'s report. For a folder of splits:
        ``ok``, ``errors`` (every split's, plus building seeds shared between splits),
        ``splits`` (name -> report), ``frames`` (total) and ``checksum`` (SHA-256 over the
        ``name:checksum`` lines of the splits in name order).
    """
    root = Path(root)
    if not root.is_dir():
        return {"path": str(root), "ok": False, "errors": [f"{root}: no such folder"]}
    if is_dataset(root):
        return inspect_dataset(root)
    folders = split_folders(root)
    if not folders:
        return {"path": str(root), "ok": False, "errors": [f"{root / MANIFEST_NAME}: file is missing"]}
    splits = {}
    errors: list[str] = []
    for folder in folders:
        rep = inspect_dataset(folder)
        name = rep.get("split", folder.name)
        if name in splits:
            errors.append(f"{folder}: split {name!r} appears twice under {root}")
            name = folder.name
        splits[name] = rep
        errors.extend(rep["errors"])
    owner: dict[int, str] = {}
    for name, rep in splits.items():
        for seed in rep.get("building_seeds", []):
            if seed in owner and owner[seed] != name:
                errors.append(f"{root}: splits {owner[seed]!r} and {name!r} share building seed {seed}")
            owner.setdefault(seed, name)
    lines = "\n".join(f"{n}:{r.get('checksum')}" for n, r in sorted(splits.items()))
    return {
        "path": str(root),
        "ok": not errors,
        "errors": errors,
        "splits": splits,
        "frames": sum(r.get("frames", 0) for r in splits.values()),
        "checksum": sha256_bytes(lines.encode("utf-8")),
    }
