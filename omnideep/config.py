"""Typed config dataclasses from YAML/JSON mappings, and back.

Every config of omnideep (world, rig, sensors, trajectories, datasets, cameras) is a
dataclass with typed fields; :func:`config_from_dict` builds one from a mapping (as read by
``yaml.safe_load`` or ``json.loads``), converting values to the annotated types and
rejecting unknown keys with an error that names the key, the known keys and the source.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["config_from_dict", "config_to_dict", "check_fields"]



def _coerce(tp: Any, value: Any, where: str) -> Any:
    """``value`` converted to the annotated type ``tp``; a mismatch raises naming ``where``."""
    origin = typing.get_origin(tp)
    if origin in (typing.Union, types.UnionType):
        args = typing.get_args(tp)
        if value is None and type(None) in args:
            return None
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return _coerce(a, value, where)
            except (TypeError, ValueError) as e:
                errors.append(str(e))
        raise TypeError(f"{where}: {value!r} matches none of {tp} ({'; '.join(errors)})")
    if tp is Any:
        return value
    if origin is typing.Literal:
        allowed = typing.get_args(tp)
        if value not in allowed:
            raise ValueError(f"{where}: must be one of {list(allowed)}, got {value!r}")
        return value
    if dataclasses.is_dataclass(tp):
        if isinstance(value, tp):
            return value
        if not isinstance(value, Mapping):
            raise TypeError(
                f"{where}: expected a mapping for {tp.__name__}, got {type(value).__name__}"
            )
        loader = getattr(tp, "from_dict", None)
        return (
            loader(value, source=where)
            if loader is not None
            else config_from_dict(tp, value, source=where)
        )
    if tp is bool:
        if not isinstance(value, (bool, np.bool_)):
            raise TypeError(f"{where}: expected a bool, got {value!r}")
        return bool(value)
    if tp is int:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise TypeError(f"{where}: expected an int, got {value!r}")
        return int(value)
    if tp is float:
        if isinstance(value, (bool, np.bool_)) or not isinstance(
            value, (int, float, np.integer, np.floating)
        ):
            raise TypeError(f"{where}: expected a number, got {value!r}")
        if not math.isfinite(float(value)):
            raise ValueError(f"{where}: expected a finite number, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise TypeError(f"{where}: expected a string, got {value!r}")
        return value
    if origin is tuple:
        args = typing.get_args(tp)
        if not isinstance(value, (list, tuple)):
            raise TypeError(f"{where}: expected a list, got {type(value).__name__}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(_coerce(args[0], v, f"{where}[{i}]") for i, v in enumerate(value))
        if len(value) != len(args):
            raise ValueError(f"{where}: expected {len(args)} values, got {len(value)}")
        return tuple(
            _coerce(a, v, f"{where}[{i}]") for i, (a, v) in enumerate(zip(args, value, strict=True))
        )
    if origin is dict or tp is dict:
        if not isinstance(value, Mapping):
            raise TypeError(f"{where}: expected a mapping, got {type(value).__name__}")
        return dict(value)
    raise TypeError(f"{where}: unsupported config field type {tp}")


def config_from_dict(
    cls: type, data: Mapping[str, Any], *, source: str | None = None, base: Any = None
) -> Any:
    """Build the config dataclass ``cls`` from a (YAML/JSON) mapping.

    Fields are converted to their annotated types (ints are accepted for floats, lists for
    tuples, mappings for nested config dataclasses); missing fields take their defaults.

    Args:
        cls: a dataclass type.
        data: the mapping, e.g. from ``yaml.safe_load``.
        source: where the mapping came from (a file or a dotted key), for error messages.
        base: an instance of ``cls`` giving the values of the fields ``data`` leaves out
            (default: the dataclass defaults).

    Raises:
        ValueError: for an unknown field (the message names it and lists the known ones).
        TypeError: for a value of the wrong type (the message names the field).
    """
    source = source or cls.__name__
    if not isinstance(data, Mapping):
        raise TypeError(
            f"{source}: expected a mapping for {cls.__name__}, got {type(data).__name__}"
        )
    known = {f.name for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(set(data) - known)
    if unknown:
        raise ValueError(
            f"{source}: unknown field(s) {unknown} for {cls.__name__} (known: {sorted(known)})"
        )
    hints = typing.get_type_hints(cls)
    kwargs = {name: _coerce(hints[name], value, f"{source}.{name}") for name, value in data.items()}
    try:
        return dataclasses.replace(base, **kwargs) if base is not None else cls(**kwargs)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{source}: {e}") from e


def config_to_dict(config: Any) -> dict[str, Any]:
    """A config dataclass as a JSON/YAML-ready dict (tuples become lists); inverse of
    :func:`config_from_dict`."""

    def plain(v: Any) -> Any:
        if dataclasses.is_dataclass(v):
            return {f.name: plain(getattr(v, f.name)) for f in dataclasses.fields(v) if f.init}
        if isinstance(v, (tuple, list)):
            return [plain(x) for x in v]
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        return v

    return plain(config)


def check_fields(config: Any, checks: Mapping[str, bool]) -> None:
    """Raise a ``ValueError`` naming every field of ``config`` whose check is False.

    Args:
        config: the config dataclass instance (named in the message with its values).
        checks: field name -> whether its value is valid.
    """
    bad = [name for name, ok in checks.items() if not ok]
    if bad:
        raise ValueError(f"{type(config).__name__}: invalid value for {bad}: {config}")
