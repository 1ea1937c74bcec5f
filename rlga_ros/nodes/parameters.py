"""Node parameters from core dataclasses: declared with descriptors, read, validated by the core.

A node's parameters are the fields of a frozen core dataclass declared with
:func:`rlga_ros.core.config.param`; :func:`declare_config` turns every field (nested sections become
dotted names such as ``ttd.beta``) into a ROS parameter with a typed ``ParameterDescriptor`` (doc,
``FloatingPointRange``/``IntegerRange`` from ``lo``/``hi``, choices as ``additional_constraints``).
The values are validated by the core (``from_mapping`` / ``learning_config_from_mapping``), at start-up
(:class:`ParamError` → message on stderr, exit code 2) and on every runtime change
(:func:`install_validator`). A range is written once, in the core.
"""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType, SetParametersResult
from rclpy.exceptions import (
    InvalidParameterTypeException,
    InvalidParameterValueException,
    ParameterException,
    ParameterUninitializedException,
)
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..core.fields import ConfigError, ParamError, field_meta, from_mapping
from ..core.simulator import RobotConfig

__all__ = [
    "ParamError",
    "ParamSpec",
    "RobotPeriod",
    "MOVED",
    "refuse_moved",
    "config_specs",
    "nest",
    "config_from_nested",
    "declare_config",
    "read_config",
    "load_cached",
    "load_map_param",
    "check_topic",
    "install_validator",
    "one_line",
]

_SCALAR_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}
_ARRAY_TYPES = {
    bool: ParameterType.PARAMETER_BOOL_ARRAY,
    int: ParameterType.PARAMETER_INTEGER_ARRAY,
    float: ParameterType.PARAMETER_DOUBLE_ARRAY,
    str: ParameterType.PARAMETER_STRING_ARRAY,
}
_TYPE_NAMES = {v: k for k, v in vars(ParameterType).items() if k.startswith("PARAMETER_")}


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter generated from a dataclass field."""

    name: str  # dotted ROS name, e.g. 'ttd.beta'
    path: tuple[str, ...]  # ('ttd', 'beta')
    default: Any
    descriptor: ParameterDescriptor


def _ros_type(tp: Any) -> int:
    if typing.get_origin(tp) is tuple:
        return _ARRAY_TYPES[typing.get_args(tp)[0]]
    return _SCALAR_TYPES[tp]


def _descriptor(name: str, cls: type, f: dataclasses.Field) -> ParameterDescriptor:
    tp = typing.get_type_hints(cls)[f.name]
    md = field_meta(cls, f)
    d = ParameterDescriptor(name=name, type=_ros_type(tp), description=md.get("doc") or f.name)
    lo, hi = md.get("lo"), md.get("hi")
    notes = []
    if lo is not None and hi is not None:
        if tp is float:
            d.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
        elif tp is int:
            d.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
        else:  # arrays: ROS ranges only apply to scalars; the core checks every element
            notes.append(f"each element in [{lo}, {hi}]")
    if md.get("lo_open") and lo is not None:
        notes.append(f"> {lo}")
    if md.get("choices"):
        notes.append("one of " + ", ".join(map(str, md["choices"])))
    d.additional_constraints = "; ".join(notes)
    return d


def config_specs(obj: Any, prefix: str = "") -> list[ParamSpec]:
    """A ParamSpec per leaf field of the (nested) dataclass instance ``obj`` (defaults from ``obj``)."""
    out = []
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        name = prefix + f.name
        if dataclasses.is_dataclass(value):
            out += config_specs(value, name + ".")
            continue
        default = list(value) if isinstance(value, tuple) else value
        out.append(ParamSpec(name, tuple(name.split(".")), default, _descriptor(name, type(obj), f)))
    return out


def _plain(value: Any) -> Any:
    """A ROS parameter value as plain Python (arrays → list)."""
    if isinstance(value, (str, bool, int, float)) or value is None:
        return value
    return list(value)


def nest(flat: Mapping[tuple[str, ...], Any]) -> dict:
    """{('ttd', 'beta'): 0.3, ('seed',): 1} → {'ttd': {'beta': 0.3}, 'seed': 1}."""
    out: dict = {}
    for path, v in flat.items():
        d = out
        for p in path[:-1]:
            d = d.setdefault(p, {})
        d[path[-1]] = v
    return out


def config_from_nested(cls: type, data: Mapping[str, Any], where: str = "") -> Any:
    """Nested mapping → dataclass ``cls`` (sections recurse), validated by the core's ``from_mapping``."""
    sections = {f.name for f in dataclasses.fields(cls) if dataclasses.is_dataclass(f.default)}
    flat = {k: v for k, v in data.items() if k not in sections}
    obj = from_mapping(cls, flat, where)
    for k in sections & set(data):
        sub = config_from_nested(type(getattr(obj, k)), data[k], f"{where}{k}.")
        obj = dataclasses.replace(obj, **{k: sub})
    return obj


@dataclass(frozen=True)
class RobotPeriod:
    """The ``robot.*`` section of a node that needs only the control period (encoder, executor): the same
    ROS parameter ``robot.control_period`` as the sim's and the learner's, so one parameter file entry
    reaches all four (the default, range and doc are :class:`~rlga_ros.core.simulator.RobotConfig`'s)."""

    control_period: float = dataclasses.field(
        default=RobotConfig.control_period, metadata=RobotConfig.__dataclass_fields__["control_period"].metadata
    )


MOVED = {
    "control_period": "renamed robot.control_period (one value for the sim, encoder, learner and "
    "executor); set robot.control_period instead"
}
"""Old parameter name → where it went. Still declared (untyped, read-only) so that a value for it is refused
at start-up with that hint instead of being ignored as an undeclared parameter."""


def refuse_moved(node: Node, moved: Mapping[str, str] = MOVED) -> None:
    """ParamError when an old parameter of ``moved`` has a value (parameter file or ``-p``)."""
    for old, hint in moved.items():
        d = ParameterDescriptor(name=old, description=f"moved: {hint}", dynamic_typing=True, read_only=True)
        node.declare_parameter(old, None, d)
        if node.get_parameter(old).type_ != Parameter.Type.NOT_SET:
            raise ParamError(f"parameter {old}: {hint}")


def declare_config(
    node: Node, defaults: Any, prefix: str = "", runtime: Iterable[str] | None = None
) -> list[ParamSpec]:
    """Declare one ROS parameter per leaf of ``defaults``; type/range errors become :class:`ParamError`.

    ``runtime``: the names that take effect while the node runs; every other one is declared
    ``read_only`` (set it at start-up: a runtime change is refused instead of silently ignored).
    ``None`` (the default) leaves every parameter writable."""
    specs = config_specs(defaults, prefix)
    if runtime is not None:
        keep = set(runtime)
        for s in specs:
            if s.name not in keep:
                s.descriptor.read_only = True
    for s in specs:
        try:
            node.declare_parameter(s.name, s.default, s.descriptor)
        except InvalidParameterTypeException as e:
            want = _TYPE_NAMES.get(s.descriptor.type, "?").replace("PARAMETER_", "").lower()
            raise ParamError(f"parameter {s.name}: expected {want} ({s.descriptor.description}); {e}") from None
        except (InvalidParameterValueException, ParameterException) as e:
            raise ParamError(f"parameter {s.name}: {e}") from None
    return specs


def read_config(
    node: Node, specs: Iterable[ParamSpec], build: Callable[[dict], Any], overrides: Mapping[str, Any] | None = None
) -> Any:
    """Current values of ``specs`` (with ``overrides`` by ROS name) → ``build(nested)``, or ParamError."""
    overrides = overrides or {}
    flat = {}
    for s in specs:
        if s.name in overrides:
            v = overrides[s.name]
        else:
            try:
                v = node.get_parameter(s.name).value
            except ParameterUninitializedException:
                raise ParamError(
                    f"parameter {s.name}: no value (an empty array [] has no type in ROS 2; give at least one element)"
                ) from None
        if v is None:
            raise ParamError(
                f"parameter {s.name}: no value (an empty array [] has no type in ROS 2; give at least one element)"
            )
        flat[s.path] = _plain(v)
    try:
        return build(nest(flat))
    except ParamError as e:
        msg = str(e)
        raise ParamError(msg if msg.startswith("parameter") else f"parameter {msg}") from None
    except (ConfigError, ValueError) as e:
        raise ParamError(f"parameter {e}") from None


_FILE_CACHE: dict[tuple, Any] = {}


def load_cached(path, loader: Callable[[], Any]) -> Any:
    """``loader()`` once per (path, mtime, size): a file parameter is loaded at start-up and checked again on
    every runtime parameter change without rereading an unchanged file (failures are never cached)."""
    import pathlib

    try:
        st = pathlib.Path(path).stat()
    except OSError:
        return loader()  # raises the loader's own "not found" error
    key = (str(path), st.st_mtime_ns, st.st_size, loader.__qualname__)
    if key not in _FILE_CACHE:
        value = loader()
        if len(_FILE_CACHE) >= 16:
            _FILE_CACHE.clear()
        _FILE_CACHE[key] = value
    return _FILE_CACHE[key]


def load_map_param(name: str, parameter: str = "map"):
    """The map of a map parameter (``training`` or a path), or ParamError naming ``parameter``."""
    from ..core.maps import MapError, load_map
    from ..core.paths import resolve_map

    def load():
        try:
            return load_map(name)
        except MapError as e:
            raise ParamError(f"parameter {parameter}: {e}") from None

    return load_cached(resolve_map(name), load)


def check_topic(name: str, parameter: str) -> None:
    """ParamError unless ``name`` is a valid ROS 2 topic name (else create_subscription would raise)."""
    from rclpy.exceptions import InvalidTopicNameException
    from rclpy.validate_topic_name import validate_topic_name

    try:
        validate_topic_name(name)
    except InvalidTopicNameException as e:
        raise ParamError(f"parameter {parameter}: {name!r} is not a valid topic name ({one_line(e, 200)})") from None


def install_validator(
    node: Node, specs: list[ParamSpec], build: Callable[[dict], Any], on_accept: Callable[[Any], None] | None = None
) -> None:
    """Reject runtime parameter changes that the core's validation refuses (reason names the parameter)."""
    names = {s.name for s in specs}

    def callback(params) -> SetParametersResult:
        mine = {p.name: p.value for p in params if p.name in names}
        if not mine:
            return SetParametersResult(successful=True)
        empty = [n for n, v in mine.items() if v is None]
        if empty:
            return SetParametersResult(
                successful=False, reason=f"parameter {empty[0]}: no value (an empty array [] has no type in ROS 2)"
            )
        try:
            cfg = read_config(node, specs, build, mine)
        except ParamError as e:
            return SetParametersResult(successful=False, reason=str(e))
        if on_accept is not None:
            on_accept(cfg)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


def one_line(e: BaseException | str, limit: int = 500) -> str:
    """An error message as one line of at most ``limit`` characters (rclpy quotes whole values)."""
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"
