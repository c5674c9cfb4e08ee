"""Shards: a fixed number of :class:`~omnideep.frame.Frame` s stacked per field in one file.

Format (``format_version`` 1 of the dataset manifest):

* A shard is a ZIP archive of ``.npy`` entries (numpy format 1.0, no pickles), so
  ``np.load(path, allow_pickle=False)`` reads it like an ``.npz``. Entries are written in a
  fixed order with fixed metadata (``date_time`` 1980-01-01, Unix attributes ``0644``) and
  deflated at level 1 (labels shrink 20-60x, the whole frame about 2.6x), so the same frames
  always give the same bytes with the same zlib.
* Two checksums: ``sha256`` of the file (integrity), and the **content digest**
  (:func:`content_digest`), the SHA-256 over every entry's name and ``.npy`` bytes in order,
  which does not depend on the compressor's build: the dataset checksum is made of these.
* Every field of :data:`FIELD_SPECS` is one entry stacked over the ``N`` frames: an image
  field of per-frame shape ``(H, W)`` is stored ``(N, H, W)``; per-frame scalars
  (``place``, ``time``, ``sequence``, ``index``) are ``(N,)``.
* Doors vary in number per frame: ``doors`` is the ``(D, 7)`` concatenation of every
  frame's rows and ``doors_offsets`` the ``(N + 1,)`` int64 offsets (frame ``i`` owns rows
  ``doors_offsets[i]:doors_offsets[i + 1]``).
* ``Frame.extra`` arrays are entries named ``extra.<name>``, stacked the same way; every
  frame of a shard carries the same extra names, shapes and dtypes.

:func:`encode_npz` is the one deterministic archive writer; building rasters
(``buildings/*.npz``) use it too.
"""

from __future__ import annotations

import hashlib
import io
import zipfile
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from omnideep.frame import FRAME_ARRAYS, Frame
from omnideep.io import atomic_write_bytes, sha256_bytes

__all__ = [
    "FieldSpec",
    "FIELD_SPECS",
    "ShardError",
    "ShardInfo",
    "encode_npz",
    "read_npz",
    "content_digest",
    "read_npz_entries",
    "frames_to_arrays",
    "arrays_to_frames",
    "validate_shard_arrays",
    "encode_shard",
    "write_shard",
    "read_shard_arrays",
    "read_shard",
]

#: Fixed ZIP entry timestamp (the earliest ZIP can store), so archives are reproducible.
ZIP_DATE_TIME = (1980, 1, 1, 0, 0, 0)
#: Unix permission bits stored in each entry (``-rw-r--r--``).
_ZIP_ATTRS = 0o100644 << 16
#: zlib level of every entry (1: fastest; about 12 ms per 256x256 frame on one core here).
COMPRESS_LEVEL = 1
#: Name prefix of ``Frame.extra`` entries.
EXTRA_PREFIX = "extra."


@dataclass(frozen=True)
class FieldSpec:
    """dtype and per-frame shape of one frame field.

    Attributes:
        dtype: numpy dtype of the stored array.
        shape: per-frame shape; ints are fixed sizes, strings are dimensions that must agree
            across fields (``H, W``: omni image; ``h, w``: range camera; ``K``: doors).
    """

    dtype: np.dtype
    shape: tuple[int | str, ...]


#: The documented layout of every frame field (see :class:`omnideep.frame.Frame`).
FIELD_SPECS: dict[str, FieldSpec] = {
    "omni_rgb": FieldSpec(np.dtype(np.uint8), ("H", "W", 3)),
    "rangecam_depth": FieldSpec(np.dtype(np.float32), ("h", "w")),
    "laser": FieldSpec(np.dtype(np.float32), (181,)),
    "sonar": FieldSpec(np.dtype(np.float32), (16,)),
    "odometry": FieldSpec(np.dtype(np.float64), (3,)),
    "pose": FieldSpec(np.dtype(np.float64), (3,)),
    "omni_range": FieldSpec(np.dtype(np.float32), ("H", "W")),
    "omni_semantic": FieldSpec(np.dtype(np.uint8), ("H", "W")),
    "omni_layout": FieldSpec(np.dtype(np.uint8), ("H", "W")),
    "omni_instance": FieldSpec(np.dtype(np.int32), ("H", "W")),
    "omni_valid": FieldSpec(np.dtype(np.bool_), ("H", "W")),
    "doors": FieldSpec(np.dtype(np.float32), ("K", 7)),
    "place": FieldSpec(np.dtype(np.uint8), ()),
    "time": FieldSpec(np.dtype(np.float64), ()),
    "sequence": FieldSpec(np.dtype(np.int32), ()),
    "index": FieldSpec(np.dtype(np.int32), ()),
}
assert tuple(FIELD_SPECS) == FRAME_ARRAYS, "FIELD_SPECS must list Frame's fields in order"

#: Fields stacked as ``(N, *shape)`` (every field but the ragged ``doors``).
STACKED_FIELDS = tuple(name for name in FIELD_SPECS if name != "doors")


class ShardError(ValueError):
    """A shard (or another dataset archive) is unreadable or does not match the format."""


@dataclass(frozen=True)
class ShardInfo:
    """What :func:`write_shard` wrote: ``frames`` frames, ``bytes`` bytes, the file's hex
    ``sha256`` and its ``content_sha256`` (:func:`content_digest`)."""

    path: Path
    frames: int
    bytes: int
    sha256: str
    content_sha256: str


def _npy_bytes(name: str, value: np.ndarray) -> bytes:
    arr = np.asarray(value, order="C")  # C order (keeps 0-d arrays 0-d): one layout, one byte string
    if arr.dtype.hasobject:
        raise ShardError(f"array {name!r} has dtype object; shards hold numeric arrays only")
    npy = io.BytesIO()
    np.lib.format.write_array(npy, arr, version=(1, 0), allow_pickle=False)
    return npy.getvalue()


def _digest_update(h: Any, name: str, npy: bytes) -> None:
    h.update(f"{name}\n{len(npy)}\n".encode())
    h.update(npy)


def encode_npz(arrays: Mapping[str, np.ndarray]) -> tuple[bytes, str]:
    """A reproducible ``.npz``-compatible archive of ``arrays``, in the mapping's order.

    Args:
        arrays: entry name (without ``.npy``) -> array; object arrays are refused.

    Returns:
        ``(data, content_digest)``: the archive bytes (identical for identical arrays, names,
        order and zlib) and the hex content digest (independent of the compressor).
    """
    buf = io.BytesIO()
    h = hashlib.sha256()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, value in arrays.items():
            npy = _npy_bytes(name, value)
            _digest_update(h, name, npy)
            info = zipfile.ZipInfo(name + ".npy", date_time=ZIP_DATE_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3  # Unix, whatever the writing platform
            info.external_attr = _ZIP_ATTRS
            zf.writestr(info, npy, compresslevel=COMPRESS_LEVEL)
    return buf.getvalue(), h.hexdigest()


def read_npz(path: Path) -> tuple[dict[str, np.ndarray], str]:
    """Every array of an archive written by :func:`encode_npz` (never unpickles).

    Returns:
        ``(arrays, content_digest)`` (see :func:`encode_npz`).

    Raises:
        ShardError: naming ``path`` when it is missing, not a ZIP, or holds a bad entry
            (a CRC mismatch included).
    """
    path = Path(path)
    if not path.is_file():
        raise ShardError(f"{path}: file is missing")
    h = hashlib.sha256()
    arrays: dict[str, np.ndarray] = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for info in zf.infolist():
                if not info.filename.endswith(".npy"):
                    raise ShardError(f"{path}: entry {info.filename!r} is not an .npy array")
                name = info.filename[: -len(".npy")]
                npy = zf.read(info)
                _digest_update(h, name, npy)
                arrays[name] = np.lib.format.read_array(io.BytesIO(npy), allow_pickle=False)
    except ShardError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as e:
        raise ShardError(f"{path}: unreadable archive ({type(e).__name__}: {e})") from e
    return arrays, h.hexdigest()


def read_npz_entries(path: Path, names: Sequence[str]) -> dict[str, np.ndarray]:
    """Only the named arrays of an archive (cheap: small entries are read without the rest).

    Raises:
        ShardError: naming ``path`` and the entry when it is missing or unreadable.
    """
    path = Path(path)
    out = {}
    try:
        with zipfile.ZipFile(path) as zf:
            for name in names:
                try:
                    npy = zf.read(name + ".npy")
                except KeyError as e:
                    raise ShardError(f"{path}: no entry {name!r}") from e
                out[name] = np.lib.format.read_array(io.BytesIO(npy), allow_pickle=False)
    except ShardError:
        raise
    except (OSError, ValueError, zipfile.BadZipFile, EOFError, zlib.error) as e:
        raise ShardError(f"{path}: unreadable archive ({type(e).__name__}: {e})") from e
    return out


def content_digest(path: Path) -> str:
    """The content digest of the archive at ``path`` (see :func:`encode_npz`)."""
    return read_npz(path)[1]


def _frame_value(frame: Frame, name: str) -> np.ndarray:
    return np.asarray(getattr(frame, name))


def _check_value(value: np.ndarray, spec: FieldSpec, dims: dict[str, int], where: str) -> None:
    """Check one per-frame value against ``spec``, binding symbolic dims in ``dims``."""
    if value.ndim != len(spec.shape):
        raise ShardError(f"{where}: expected shape {_shape_str(spec.shape)}, got {value.shape}")
    for axis, (want, got) in enumerate(zip(spec.shape, value.shape, strict=True)):
        if isinstance(want, str):
            if want == "K":  # doors: any count per frame
                continue
            bound = dims.setdefault(want, got)
            if bound != got:
                raise ShardError(
                    f"{where}: shape {value.shape} has {want}={got} (axis {axis}) but other fields have {want}={bound}"
                )
        elif want != got:
            raise ShardError(f"{where}: expected shape {_shape_str(spec.shape)}, got {value.shape}")


def _shape_str(shape: tuple[int | str, ...]) -> str:
    return "(" + ", ".join(str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"


def frames_to_arrays(frames: Sequence[Frame]) -> dict[str, np.ndarray]:
    """Stack ``N`` frames into the shard layout (see the module docstring).

    Values are cast to the dtypes of :data:`FIELD_SPECS` (a float64 range image becomes
    float32); shapes must match the spec and agree across fields and frames.

    Raises:
        ShardError: naming the frame and field whose shape does not fit, or an ``extra``
            entry that is not on every frame alike.
    """
    if not frames:
        raise ShardError("a shard needs at least one frame")
    dims: dict[str, int] = {}
    out: dict[str, np.ndarray] = {}
    for name in STACKED_FIELDS:
        spec = FIELD_SPECS[name]
        values = []
        for i, frame in enumerate(frames):
            v = _frame_value(frame, name)
            _check_value(v, spec, dims, f"frame {i} field {name!r}")
            values.append(v)
        out[name] = np.stack(values).astype(spec.dtype, copy=False)
    doors = []
    for i, frame in enumerate(frames):
        d = _frame_value(frame, "doors")
        if d.size == 0:
            d = d.reshape(0, 7)
        _check_value(d, FIELD_SPECS["doors"], dims, f"frame {i} field 'doors'")
        doors.append(d.astype(np.float32, copy=False))
    out["doors"] = np.concatenate(doors, axis=0)
    out["doors_offsets"] = np.concatenate([[0], np.cumsum([len(d) for d in doors])]).astype(np.int64)
    names = sorted(frames[0].extra)
    for i, frame in enumerate(frames):
        if sorted(frame.extra) != names:
            raise ShardError(f"frame {i} has extra fields {sorted(frame.extra)}, frame 0 has {names}")
    for name in names:
        values = [np.asarray(f.extra[name]) for f in frames]
        first = values[0]
        for i, v in enumerate(values):
            if v.shape != first.shape or v.dtype != first.dtype:
                raise ShardError(
                    f"frame {i} extra {name!r} is {v.dtype}{v.shape}, frame 0 has {first.dtype}{first.shape}"
                )
        out[EXTRA_PREFIX + name] = np.stack(values)
    return out


def validate_shard_arrays(
    arrays: Mapping[str, np.ndarray],
    *,
    source: str,
    frames: int | None = None,
    dims: Mapping[str, int] | None = None,
) -> tuple[int, dict[str, int]]:
    """Check stacked shard arrays against :data:`FIELD_SPECS`.

    Args:
        arrays: entry name -> stacked array, as :func:`read_shard_arrays` returns.
        source: where the arrays came from (the shard path), for error messages.
        frames: the expected frame count ``N``, if known.
        dims: expected symbolic dims (e.g. ``{"H": 256, "W": 256}`` from the manifest).

    Returns:
        ``(N, dims)``: the frame count and the symbolic dims found.

    Raises:
        ShardError: naming ``source`` and the field that is missing or has a wrong dtype/shape.
    """
    bound: dict[str, int] = dict(dims or {})
    missing = [n for n in (*FIELD_SPECS, "doors_offsets") if n not in arrays]
    if missing:
        raise ShardError(f"{source}: missing field(s) {missing}")
    n = int(arrays["index"].shape[0]) if arrays["index"].ndim == 1 else -1
    if frames is not None and n != frames:
        raise ShardError(f"{source}: expected {frames} frames, field 'index' has shape {arrays['index'].shape}")
    if n < 1:
        raise ShardError(f"{source}: field 'index' must have shape (N,) with N >= 1, got {arrays['index'].shape}")
    for name in STACKED_FIELDS:
        spec, arr = FIELD_SPECS[name], arrays[name]
        if arr.dtype != spec.dtype:
            raise ShardError(f"{source}: field {name!r} has dtype {arr.dtype}, expected {spec.dtype}")
        if arr.ndim < 1 or arr.shape[0] != n:
            raise ShardError(f"{source}: field {name!r} has shape {arr.shape}, expected ({n}, ...) frames first")
        _check_value(np.asarray(arr[0]), spec, bound, f"{source}: field {name!r}")
    doors, offsets = arrays["doors"], arrays["doors_offsets"]
    if doors.dtype != np.float32 or doors.ndim != 2 or doors.shape[1] != 7:
        raise ShardError(f"{source}: field 'doors' must be float32 (D, 7), got {doors.dtype}{doors.shape}")
    if (
        offsets.dtype != np.int64
        or offsets.shape != (n + 1,)
        or offsets[0] != 0
        or offsets[-1] != len(doors)
        or np.any(np.diff(offsets) < 0)
    ):
        raise ShardError(
            f"{source}: field 'doors_offsets' must be int64 ({n + 1},) non-decreasing from 0 to "
            f"{len(doors)}, got {offsets.dtype}{offsets.shape}"
        )
    known = set(FIELD_SPECS) | {"doors_offsets"}
    for name, arr in arrays.items():
        if name in known:
            continue
        if not name.startswith(EXTRA_PREFIX):
            raise ShardError(f"{source}: unknown entry {name!r}")
        if arr.ndim < 1 or arr.shape[0] != n:
            raise ShardError(f"{source}: entry {name!r} has shape {arr.shape}, expected ({n}, ...)")
    return n, bound


def arrays_to_frames(arrays: Mapping[str, np.ndarray]) -> list[Frame]:
    """Split stacked shard arrays back into frames (the inverse of :func:`frames_to_arrays`)."""
    n = int(arrays["index"].shape[0])
    offsets = arrays["doors_offsets"]
    frames = []
    for i in range(n):
        kwargs = {name: arrays[name][i] for name in STACKED_FIELDS}
        kwargs["place"] = int(kwargs["place"])
        kwargs["time"] = float(kwargs["time"])
        kwargs["sequence"] = int(kwargs["sequence"])
        kwargs["index"] = int(kwargs["index"])
        kwargs["doors"] = arrays["doors"][offsets[i] : offsets[i + 1]]
        extra = {k[len(EXTRA_PREFIX) :]: v[i] for k, v in arrays.items() if k.startswith(EXTRA_PREFIX)}
        frames.append(Frame(**kwargs, extra=extra))
    return frames


def encode_shard(frames: Sequence[Frame]) -> tuple[bytes, str]:
    """The shard file bytes for ``frames`` (deterministic) and their content digest."""
    return encode_npz(frames_to_arrays(frames))


def write_shard(path: Path, frames: Sequence[Frame]) -> ShardInfo:
    """Write ``frames`` as one shard at ``path``, atomically (temporary file + rename)."""
    data, content = encode_shard(frames)
    atomic_write_bytes(Path(path), data)
    return ShardInfo(Path(path), len(frames), len(data), sha256_bytes(data), content)


def read_shard_arrays(path: Path, *, frames: int | None = None) -> dict[str, np.ndarray]:
    """The stacked arrays of the shard at ``path``, validated against :data:`FIELD_SPECS`.

    Raises:
        ShardError: naming ``path`` when it is missing, unreadable or malformed.
    """
    arrays, _ = read_npz(Path(path))
    validate_shard_arrays(arrays, source=str(path), frames=frames)
    return arrays


def read_shard(path: Path) -> list[Frame]:
    """The frames of the shard at ``path``."""
    return arrays_to_frames(read_shard_arrays(path))
