"""Parameter fields with a description and a range, and the one check of a value against them.

Why a module of its own: every tunable of the core is a field of a frozen dataclass declared with
:func:`param` - the learning parameters (:mod:`.config`) and the robot and sonar models
(:mod:`.simulator`, :mod:`.sonar`) alike - and this needs nothing of them, so they all import it. The
same metadata validates YAML files and ``--set``, checks a dataclass built in code (:func:`validate`,
behind ``RobotConfig.validate()``), and becomes the ROS 2 parameter descriptors in the node shells: a
range is written once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import numbers
import typing
from dataclasses import field
from typing import Any, Mapping

from .errors import RlgaError


class ConfigError(RlgaError, ValueError):
    """A parameter file or value is wrong; the message names the file/key and the problem."""


class ParamError(ConfigError):
    """A node parameter is invalid; the message names the parameter. The node refuses to start."""


#: Bounds for a numeric field that declares none (a new key keeps working, but never unbounded).
DEFAULT_ABS_LIMIT = 1e9
#: Longest string and array values accepted (paths, names, sonar lists).
MAX_STR_LEN = 4096
MAX_ARRAY_LEN = 1000
INT64_MAX = 2**63 - 1


def field_meta(cls: type, f: dataclasses.Field) -> dict[str, Any]:
    """The field's :func:`param` metadata (doc, lo, hi, choices, lo_open); empty for a plain field."""
    return dict(f.metadata or {})


def param(
    default: Any,
    doc: str,
    lo: float | None = None,
    hi: float | None = None,
    choices: tuple | None = None,
    lo_open: bool = False,
) -> Any:
    """A dataclass field carrying its description and valid range (inclusive unless ``lo_open``)."""
    return field(default=default, metadata={"doc": doc, "lo": lo, "hi": hi, "choices": choices, "lo_open": lo_open})


@functools.lru_cache(maxsize=None)
def _hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints`` once per class (the simulator checks its configs at every construction)."""
    return typing.get_type_hints(cls)


def _type_of(cls: type, f: dataclasses.Field) -> Any:
    return _hints(cls)[f.name]


def _number(name: str, v: Any, integer: bool) -> int | float:
    """An int (``integer``) or finite float from ``v``; ints beyond 64 bits and non-finite floats refused."""
    if integer:
        if (
            isinstance(v, bool)
            or not isinstance(v, numbers.Real)
            or (not isinstance(v, numbers.Integral) and not float(v).is_integer())
        ):
            raise ConfigError(f"{name}: expected an integer, got {_short(v)}")
        if abs(v) > INT64_MAX:
            raise ConfigError(f"{name}: integer out of range (more than 64 bits), got {_short(v)}")
        return int(v)
    if isinstance(v, bool) or not isinstance(v, numbers.Real):
        hint = ""
        if isinstance(v, str):
            try:
                float(v)
                hint = " (YAML reads a number without a dot as text: write e.g. 1.0e-3, not 1e-3)"
            except ValueError:
                pass
        raise ConfigError(f"{name}: expected a number, got {_short(v)}{hint}")
    try:
        x = float(v)
    except OverflowError:
        raise ConfigError(f"{name}: number too large, got {_short(v)}") from None
    if not math.isfinite(x):
        raise ConfigError(f"{name}: must be finite, got {_short(v)}")
    return x


def _short(v: Any, n: int = 60) -> str:
    """``repr`` cut to ``n`` characters: a 400-digit integer or a huge string stays one readable line."""
    if isinstance(v, int) and not isinstance(v, bool) and abs(v) >= 10**n:
        return f"an integer of {len(str(abs(v))) if abs(v) < 10**4000 else 'more than 4000'} digits"
    r = repr(v)
    return r if len(r) <= n else r[:n] + f"... ({len(r)} characters)"


def check_value(cls: type, f: dataclasses.Field, value: Any, where: str) -> Any:
    """Coerce ``value`` to the field's type and check its range; raise ConfigError naming ``where``."""
    tp = _type_of(cls, f)
    name = f"{where}{f.name}"
    origin = typing.get_origin(tp)
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{name}: expected true/false, got {_short(value)}")
    elif tp in (int, float):
        value = _number(name, value, tp is int)
    elif tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {_short(value)}")
        if len(value) > MAX_STR_LEN or "\0" in value:
            raise ConfigError(
                f"{name}: string longer than {MAX_STR_LEN} characters or with a NUL byte, got {_short(value)}"
            )
    elif origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{name}: expected a list, got {_short(value)}")
        if not value:
            raise ConfigError(f"{name}: expected a non-empty list, got []")
        if len(value) > MAX_ARRAY_LEN:
            raise ConfigError(f"{name}: more than {MAX_ARRAY_LEN} elements ({len(value)})")
        (elem, *_rest) = typing.get_args(tp)
        out = []
        for i, v in enumerate(value):
            if elem is float:
                out.append(_number(f"{name}[{i}]", v, False))
            elif elem is int:
                if isinstance(v, bool) or not isinstance(v, numbers.Integral):
                    raise ConfigError(f"{name}[{i}]: expected an integer, got {_short(v)}")
                out.append(_number(f"{name}[{i}]", v, True))
            elif elem is str:
                if not isinstance(v, str) or len(v) > MAX_STR_LEN:
                    raise ConfigError(f"{name}[{i}]: expected a string (<= {MAX_STR_LEN} characters), got {_short(v)}")
                out.append(v)
            else:
                out.append(v)
        value = tuple(out)
    md = field_meta(cls, f)
    lo, hi, choices = md.get("lo"), md.get("hi"), md.get("choices")
    if lo is None and hi is None and choices is None:
        lo, hi = -DEFAULT_ABS_LIMIT, DEFAULT_ABS_LIMIT
    items = value if isinstance(value, tuple) else (value,)
    for v in items:
        if isinstance(v, numbers.Real) and not isinstance(v, bool):
            if lo is not None and (v < lo or (md.get("lo_open") and v == lo)):
                rel = ">" if md.get("lo_open") else ">="
                raise ConfigError(f"{name}: must be {rel} {lo}, got {_short(v)}")
            if hi is not None and v > hi:
                raise ConfigError(f"{name}: must be <= {hi}, got {_short(v)}")
    if choices is not None and value not in choices:
        raise ConfigError(f"{name}: must be one of {list(choices)}, got {_short(value)}")
    return value


def validate(obj: Any, where: str = "") -> None:
    """Check every field of a dataclass instance against its declared type and range."""
    for f in dataclasses.fields(obj):
        check_value(type(obj), f, getattr(obj, f.name), where)


def from_mapping(cls: type, data: Mapping[str, Any] | None, where: str = "", base: Any = None) -> Any:
    """Build ``cls`` from a mapping, starting from ``base`` (or defaults); unknown keys are errors."""
    data = dict(data or {})
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields), key=str)
    if unknown:
        shown = [_short(k, 40) if not isinstance(k, str) or len(k) > 40 else k for k in unknown[:10]]
        raise ConfigError(
            f"{(where[:-1] if where.endswith('.') else where.rstrip(': ')) or cls.__name__}: "
            f"unknown key(s) {shown}{' ...' if len(unknown) > 10 else ''}; "
            f"known: {sorted(fields)}"
        )
    values = {}
    for name, f in fields.items():
        if name in data:
            values[name] = check_value(cls, f, data[name], where)
    obj = dataclasses.replace(base, **values) if base is not None else cls(**values)
    validate(obj, where)
    return obj


def to_mapping(obj: Any) -> dict[str, Any]:
    """Plain-YAML/JSON form of a (nested) parameter dataclass."""
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        if dataclasses.is_dataclass(v):
            v = to_mapping(v)
        elif isinstance(v, tuple):
            v = list(v)
        out[f.name] = v
    return out
