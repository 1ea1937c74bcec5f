"""What every rlga_ros node shares: parameters from core dataclasses, QoS, messages, main().

The topic contract itself (names, queue depths, REP 117, reading messages, cycle assembly) is ROS-free
in :mod:`rlga_ros.core.contract`; this module turns it into rclpy objects.


- **Parameters.** A node's parameters are the fields of a frozen core dataclass declared with
  :func:`rlga_ros.core.config.param`; :func:`declare_config` turns every field (nested sections become
  dotted names such as ``ttd.beta``) into a ROS parameter with a typed ``ParameterDescriptor`` (doc,
  ``FloatingPointRange``/``IntegerRange`` from ``lo``/``hi``, choices as ``additional_constraints``).
  The values are validated by the core (``from_mapping`` / ``learning_config_from_mapping``), at start-up
  (:class:`ParamError` → message on stderr, exit code 2) and on every runtime change
  (:func:`install_validator`). A range is written once, in the core.
- **QoS.** The profiles of :func:`rlga_ros.core.contract.sensor_qos`/``command_qos`` as rclpy
  ``QoSProfile``: lock-step mode RELIABLE, KEEP_LAST, depth 1000 everywhere (16 Range messages per cycle
  must never be dropped); real-time mode sensors best effort (depth 64), commands reliable.
- **Messages.** Conversions between core values and ROS messages, in one place, through
  :mod:`rlga_ros.core.wire` so that headless runs and the node graph see bit-identical values.
- **main().** :func:`spin_main`: the Jazzy idiom (``rclpy.init``, spin in ``try``, catch
  ``KeyboardInterrupt``/``ExternalShutdownException``, ``finally: destroy_node(); try_shutdown()``),
  with its own SIGINT/SIGTERM handling: a signal only sets a stop flag, the spin loop then ends between
  callbacks and ROS is shut down after ``close()``. (rclpy's default handler shuts the context down at
  once, so a callback that is publishing at that moment fails: FATAL "Exception in '...' callback".)
"""
from __future__ import annotations

import dataclasses
import math
import os
import signal
import sys
import typing
from dataclasses import dataclass
from typing import Any, Callable, Iterable, Mapping

import rclpy
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType,
                                SetParametersResult)
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException, ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future
from rclpy.time import Time as RclpyTime
from sensor_msgs.msg import JointState, Range

from .. import procs
from ..core import exit_codes as ec
from ..core import contract
from ..core.config import ConfigError, ParamError, field_meta, from_mapping
from ..core.errors import EXIT_BAD_INPUT
from ..core.safe_load import load_yaml_file
from ..core.contract import READY_PREFIX, RECORDER_MATCHED, STATE_JOINT, QosSpec
from ..core.maps import Pose
from ..core.simulator import RobotConfig
from ..core.wire import yaw_to_quaternion

# --------------------------------------------------------------------------------------------------
# Parameters from core dataclasses

_SCALAR_TYPES = {bool: ParameterType.PARAMETER_BOOL, int: ParameterType.PARAMETER_INTEGER,
                 float: ParameterType.PARAMETER_DOUBLE, str: ParameterType.PARAMETER_STRING}
_ARRAY_TYPES = {bool: ParameterType.PARAMETER_BOOL_ARRAY, int: ParameterType.PARAMETER_INTEGER_ARRAY,
                float: ParameterType.PARAMETER_DOUBLE_ARRAY, str: ParameterType.PARAMETER_STRING_ARRAY}
_TYPE_NAMES = {v: k for k, v in vars(ParameterType).items() if k.startswith("PARAMETER_")}


@dataclass(frozen=True)
class ParamSpec:
    """One ROS parameter generated from a dataclass field."""

    name: str                   # dotted ROS name, e.g. 'ttd.beta'
    path: tuple[str, ...]       # ('ttd', 'beta')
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

    RANGES_OF = RobotConfig

    control_period: float = RobotConfig.control_period


MOVED = {"control_period": "robot.control_period"}
"""Old parameter name → new one. Still declared (untyped, read-only) so that a value for it is refused at
start-up with the new name instead of being ignored as an undeclared parameter."""


def refuse_moved(node: Node, moved: Mapping[str, str] = MOVED) -> None:
    """ParamError when an old (renamed) parameter of ``moved`` has a value (parameter file or ``-p``)."""
    for old, new in moved.items():
        d = ParameterDescriptor(name=old, description=f"renamed: use {new}", dynamic_typing=True, read_only=True)
        node.declare_parameter(old, None, d)
        if node.get_parameter(old).type_ != Parameter.Type.NOT_SET:
            raise ParamError(f"parameter {old}: renamed {new} (one value for the sim, encoder, learner and "
                             f"executor); set {new} instead")


def declare_config(node: Node, defaults: Any, prefix: str = "", runtime: Iterable[str] | None = None) -> list[ParamSpec]:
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


def read_config(node: Node, specs: Iterable[ParamSpec], build: Callable[[dict], Any],
                overrides: Mapping[str, Any] | None = None) -> Any:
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
                raise ParamError(f"parameter {s.name}: no value (an empty array [] has no type in ROS 2; "
                                 f"give at least one element)") from None
        if v is None:
            raise ParamError(f"parameter {s.name}: no value (an empty array [] has no type in ROS 2; "
                             f"give at least one element)")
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
        return loader()                 # raises the loader's own "not found" error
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


def install_validator(node: Node, specs: list[ParamSpec], build: Callable[[dict], Any],
                      on_accept: Callable[[Any], None] | None = None) -> None:
    """Reject runtime parameter changes that the core's validation refuses (reason names the parameter)."""
    names = {s.name for s in specs}

    def callback(params) -> SetParametersResult:
        mine = {p.name: p.value for p in params if p.name in names}
        if not mine:
            return SetParametersResult(successful=True)
        empty = [n for n, v in mine.items() if v is None]
        if empty:
            return SetParametersResult(successful=False, reason=f"parameter {empty[0]}: no value (an empty array "
                                                                f"[] has no type in ROS 2)")
        try:
            cfg = read_config(node, specs, build, mine)
        except ParamError as e:
            return SetParametersResult(successful=False, reason=str(e))
        if on_accept is not None:
            on_accept(cfg)
        return SetParametersResult(successful=True)

    node.add_on_set_parameters_callback(callback)


# --------------------------------------------------------------------------------------------------
# QoS

def recorder_matched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1: a node that subscribes late still gets the recorder's verdict."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def latched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1 (``map_markers``, ``/tf_static``): late joiners get the last one."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def subscribe_recorder_matched(node, on_matched) -> None:
    """``on_matched(bool)`` on every ``recorder/matched`` value (sim and learner wait for True)."""
    from std_msgs.msg import Bool
    node.create_subscription(Bool, RECORDER_MATCHED, lambda msg: on_matched(bool(msg.data)), recorder_matched_qos())


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a contract :class:`~rlga_ros.core.contract.QosSpec` (KEEP_LAST)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=spec.depth,
                      reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE)


def command_qos(mode: str) -> QoSProfile:
    """cmd_vel, initialpose, state: always reliable; deep in lock-step mode (:func:`contract.command_qos`)."""
    return qos_profile(contract.command_qos(mode))


def sensor_qos(choice: str, mode: str) -> QoSProfile:
    """Sensor topics. ``auto``: reliable in lock-step, sensor data (best effort, a queue of 64 instead of
    ``qos_profile_sensor_data``'s 5: one cycle is a burst of 16 Range messages) in real time."""
    return qos_profile(contract.sensor_qos(choice, mode))


# --------------------------------------------------------------------------------------------------
# Time stamps

def ns_stamp(ns: int):
    """Integer nanoseconds → ``builtin_interfaces/Time``."""
    return RclpyTime(nanoseconds=int(ns)).to_msg()


# --------------------------------------------------------------------------------------------------
# Messages

def frame_prefix(node: Node, choice: str = "auto") -> str:
    """The frame-id prefix of a node: ``auto`` = its namespace (``/robot1`` → ``robot1``; REP 105 with
    several robots: ``robot1/base_link``), ``''``/``/`` = none, anything else as given."""
    if choice == "auto":
        return node.get_namespace().strip("/")
    return choice.strip("/")


def range_msgs(ns: int, frame_ids: list[str], fov: float, min_range: float, max_range: float,
               variance: float = 0.0) -> list[Range]:
    """Reusable Range messages, one per transducer (fill ``.range`` and publish)."""
    out = []
    for fid in frame_ids:
        m = Range()
        m.header.frame_id = fid
        m.header.stamp = ns_stamp(ns)
        m.radiation_type = Range.ULTRASOUND
        m.field_of_view = float(fov)
        m.min_range, m.max_range = float(min_range), float(max_range)
        m.variance = float(variance)
        out.append(m)
    return out


def bumper_msg(ns: int, pressed: bool, frame_id: str = "bumper") -> Range:
    """REP 117 fixed-distance ranger: min_range == max_range == 0, −inf = contact, +inf = free."""
    m = Range()
    m.header.frame_id = frame_id
    m.header.stamp = ns_stamp(ns)
    m.radiation_type = Range.INFRARED
    m.field_of_view = float(2 * math.pi)
    m.min_range = m.max_range = 0.0
    m.range = -math.inf if pressed else math.inf
    return m


def odom_msg(ns: int, pose: Pose, v: float = 0.0, w: float = 0.0, frame_id: str = "odom",
             child_frame_id: str = "base_link") -> Odometry:
    m = Odometry()
    m.header.stamp = ns_stamp(ns)
    m.header.frame_id = frame_id
    m.child_frame_id = child_frame_id
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose.x), float(pose.y)
    q = m.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(float(pose.theta))
    m.twist.twist.linear.x, m.twist.twist.angular.z = float(v), float(w)
    return m


def initialpose_msg(pose: Pose, ns: int = 0, frame_id: str = "odom") -> PoseWithCovarianceStamped:
    m = PoseWithCovarianceStamped()
    m.header.stamp = ns_stamp(ns)
    m.header.frame_id = frame_id
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose.x), float(pose.y)
    q = m.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(float(pose.theta))
    return m


def twist_msg(v: float, w: float) -> Twist:
    m = Twist()
    m.linear.x, m.angular.z = float(v), float(w)
    return m


def state_msg(ns: int, state: int) -> JointState:
    """The encoder's state as a stamped scalar: JointState name ['som_state'], position [state]."""
    m = JointState()
    m.header.stamp = ns_stamp(ns)
    m.name = [STATE_JOINT]
    m.position = [float(state)]
    return m


# --------------------------------------------------------------------------------------------------
# The node base class and main()

class ShellNode(Node):
    """A node with a ``finished`` future (spin until it is done) and a ``close()`` hook for shutdown."""

    def __init__(self, name: str, **kwargs):
        super().__init__(name, **kwargs)
        self.finished = Future()
        self.exit_code = 0

    def interrupt_code(self) -> int:
        """Exit code when SIGINT/SIGTERM (or the loss of the launcher) stops the node before it finished:
        OK for a node without a goal of its own; the learner says INTERRUPTED while it is learning."""
        return ec.OK

    def finish(self, code: int = 0) -> None:
        self.exit_code = code
        if not self.finished.done():
            self.finished.set_result(code)

    def announce_ready(self, detail: str = "") -> None:
        """The readiness line the launcher waits for (stdout, flushed)."""
        print(f"{READY_PREFIX} {self.get_name()} {detail}".rstrip(), flush=True)

    def close(self) -> bool | None:
        """Called once on the way out (also after SIGINT/SIGTERM, when ROS is already shut down);
        returning False (e.g. a final save failed) makes the exit code FAILURE."""


def make_executor():
    """rclpy's EventsExecutor (much less overhead per message) unless ``RLGA_EXECUTOR=single``."""
    if os.environ.get("RLGA_EXECUTOR", "events") != "single":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:  # pragma: no cover - older rclpy
            pass
    return SingleThreadedExecutor()


class StopOnSignal:
    """SIGINT/SIGTERM → ``stop`` set (and nothing else); a second one raises KeyboardInterrupt.

    SIGHUP (the parent-death signal of :mod:`rlga_ros.procs`, which the kernel may send several times)
    only ever sets ``stop``."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

    def __init__(self):
        self.stop: str = ""
        self._old: dict = {}

    def __enter__(self) -> "StopOnSignal":
        for s in self.SIGNALS:
            self._old[s] = signal.signal(s, self._handle)
        return self

    def _handle(self, signum, _frame) -> None:
        if self.stop and signum != signal.SIGHUP:
            raise KeyboardInterrupt
        self.stop = self.stop or signal.Signals(signum).name

    def request(self, why: str) -> None:
        """Stop as on a signal (the parent watch of :mod:`rlga_ros.procs`: the launcher is gone)."""
        if not self.stop:
            sys.stderr.write(f"[{os.path.basename(sys.argv[0])}] {why}: stopping\n")
            self.stop = why

    def __exit__(self, *exc) -> None:
        for s, h in self._old.items():
            signal.signal(s, h)


def spin_main(factory: Callable[[], ShellNode], args: list[str] | None = None, prog: str = "node") -> int:
    """The Jazzy main() idiom around a :class:`ShellNode`; returns the process exit code.

    SIGINT/SIGTERM end the spin loop between callbacks (:class:`StopOnSignal`), then ``close()`` runs
    and ROS shuts down: no callback ever publishes on a context that is already shut down.
    """
    with StopOnSignal() as signals:
        procs.watch_parent(signals.request)     # started by rlga launch: never outlive it
        try:
            check_params_files(sys.argv if args is None else args)
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
        except ParamError as e:
            sys.stderr.write(f"{prog}: error: {one_line(e)}\n")
            return EXIT_BAD_INPUT
        except RuntimeError as e:     # rclpy's RCLError: an unparsable -p rule or --params-file
            if not any(w in str(e) for w in ("arguments", "params file", "parameter override", "parse")):
                raise
            sys.stderr.write(f"{prog}: error: bad ROS arguments: {one_line(e)}\n")
            return EXIT_BAD_INPUT
        return _spin(factory, prog, signals)


def one_line(e: BaseException | str, limit: int = 500) -> str:
    """An error message as one line of at most ``limit`` characters (rclpy quotes whole values)."""
    text = " ".join(str(e).split())
    return text if len(text) <= limit else text[:limit] + f"... ({len(text)} characters)"


def check_params_files(argv: list[str]) -> None:
    """Every ``--params-file F`` after ``--ros-args`` read with the core's caps (size, aliases, depth)
    and required to be a mapping, before rcl parses it: rcl's own parser has no such limits."""
    if "--ros-args" not in argv:
        return
    rest = argv[argv.index("--ros-args") + 1:]
    for i, a in enumerate(rest):
        if a == "--params-file" and i + 1 < len(rest):
            load_yaml_file(rest[i + 1], what="--params-file", expect=dict, error=ParamError)


def _spin(factory: Callable[[], ShellNode], prog: str, signals: StopOnSignal) -> int:
    node = None
    code = 0
    try:
        node = factory()
        executor = make_executor()
        executor.add_node(node)
        # spin_once in a loop: EventsExecutor.spin_until_future_complete hangs in Jazzy's rclpy 7.1
        while not signals.stop and not node.finished.done() and executor.context.ok():
            executor.spin_once(timeout_sec=0.1)
        code = node.exit_code if node.finished.done() else node.interrupt_code()
    except ParamError as e:
        sys.stderr.write(f"{prog}: error: {one_line(e)}\n")
        code = EXIT_BAD_INPUT
    except (KeyboardInterrupt, ExternalShutdownException):
        code = node.interrupt_code() if node is not None else ec.INTERRUPTED
    except RuntimeError:
        # An external shutdown of the context (not by our signals, which only stop the loop) can make
        # EventsExecutor (rclpy 7.1) raise a pybind conversion error from spin_once: that is a normal
        # shutdown, anything else is not.
        if rclpy.ok():
            raise
        code = node.interrupt_code() if node is not None else ec.OK
    finally:
        if node is not None:
            try:
                if node.close() is False:
                    code = ec.FAILURE
            except Exception as e:  # closing must not hide the exit path
                sys.stderr.write(f"{prog}: error while closing: {type(e).__name__}: {e}\n")
                code = code or ec.FAILURE
            node.destroy_node()
        rclpy.try_shutdown()
    return code
