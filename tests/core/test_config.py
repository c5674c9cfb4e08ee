"""The typed config loader shared by every config dataclass."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import pytest

from omnideep.config import config_from_dict, config_to_dict


@dataclass(frozen=True)
class _Inner:
    a: float = 1.0
    b: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class _Outer:
    inner: _Inner = _Inner()
    n: int = 3
    name: str = "x"


def test_config_from_dict_types_nesting_and_errors():
    cfg = config_from_dict(_Outer, {"inner": {"a": 2, "b": [1, 2]}, "n": 5})
    assert cfg == _Outer(_Inner(2.0, (1.0, 2.0)), 5, "x")
    assert isinstance(cfg.inner.a, float)
    assert config_from_dict(_Outer, config_to_dict(cfg)) == cfg
    with pytest.raises(ValueError, match=r"cfg\.inner: unknown field\(s\) \['c'\]"):
        config_from_dict(_Outer, {"inner": {"c": 1}}, source="cfg")
    with pytest.raises(TypeError, match=r"cfg\.n: expected an int"):
        config_from_dict(_Outer, {"n": 1.5}, source="cfg")
    with pytest.raises(ValueError, match=r"cfg\.inner\.b: expected 2 values"):
        config_from_dict(_Outer, {"inner": {"b": [1, 2, 3]}}, source="cfg")


@dataclass(frozen=True)
class _Kind:
    kind: Literal["tour", "rotation"] = "tour"


def test_literal_fields_accept_only_their_values():
    assert config_from_dict(_Kind, {"kind": "rotation"}).kind == "rotation"
    with pytest.raises(ValueError, match=r"kind.*must be one of \['tour', 'rotation'\]"):
        config_from_dict(_Kind, {"kind": "spiral"})


@dataclass(frozen=True)
class _Ranged:
    a: float = 1.0
    b: float = 2.0


def test_check_fields_names_every_bad_field_and_passes_good_ones():
    from omnideep.config import check_fields

    cfg = _Ranged(a=-1.0, b=-2.0)
    check_fields(_Ranged(), {"a": True, "b": True})
    with pytest.raises(ValueError, match=r"_Ranged: invalid value for \['a', 'b'\]"):
        check_fields(cfg, {"a": cfg.a > 0, "b": cfg.b > 0})
