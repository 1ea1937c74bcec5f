"""``/diagnostics`` (``diagnostic_msgs/DiagnosticArray``) for every node: one status per node, ~1 Hz wall.

Why one shared helper: the levels must mean the same everywhere (``rqt_robot_monitor``, Foxglove's
Diagnostics panel and ``diagnostic_aggregator`` sort by them):

- **OK** — working as intended in the last window;
- **WARN** — degraded but running: cycles dropped, incomplete or late, commands rejected, holding
  (zero Twist), a stall (no answer / no data for a while), learning ended without convergence;
- **ERROR** — a failure: no sensor data for ``error_after_s``, artefacts could not be saved.

Counters are judged per window (the change since the last publication), so a single dropped cycle
gives one WARN status and the node returns to OK when it recovers. Values: one key per number, the
number as its decimal string (the message type has only string values); text values only for text
(``phase``, ``reason``). The name is the node's fully qualified name (``/sim``, ``/robot1/executor``).

A node calls :func:`attach` with a ``diagnose()`` callback returning :class:`Report`; the helper
declares its own parameter ``diagnostics_period`` (wall seconds, 0 = off), so a node's parameter
dataclass does not change.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR
TOPIC = "/diagnostics"


@dataclass
class Report:
    level: bytes = OK
    message: str = "ok"
    values: dict = field(default_factory=dict)

    def worse(self, level: bytes, message: str) -> None:
        """Raise the level to ``level`` (never lower it) and add ``message`` to the text."""
        if level > self.level:
            self.level = level
        self.message = message if self.message == "ok" else f"{self.message}; {message}"


def value(v) -> str:
    """A KeyValue value: numbers as plain decimal strings (bools as 0/1), text unchanged."""
    if isinstance(v, bool):
        return "1" if v else "0"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def status_msg(name: str, report: Report, hardware_id: str = "rlga_ros") -> DiagnosticStatus:
    return DiagnosticStatus(
        level=report.level,
        name=name,
        message=report.message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=value(v)) for k, v in report.values.items()],
    )


STALL_WARN_S = 3.0
"""No new cycle for this many wall seconds: WARN (10 control periods)."""
STALL_ERROR_S = 10.0
"""No sensor data for this many wall seconds: ERROR (a dead driver, a broken link)."""


class Window:
    """Change of counters since the last call (``delta('dropped', n)``) and wall seconds since a counter
    last changed (``idle_s('cycles', n)``)."""

    def __init__(self):
        self.last: dict[str, float] = {}
        self.changed: dict[str, float] = {}
        self.t0 = time.monotonic()

    def delta(self, key: str, now: float) -> float:
        d = now - self.last.get(key, 0)
        self.last[key] = now
        return d

    def idle_s(self, key: str, now: float) -> float:
        t = time.monotonic()
        if self.last.get("idle:" + key) != now:
            self.last["idle:" + key] = now
            self.changed[key] = t
        return t - self.changed.get(key, self.t0)


def stall(report: Report, idle: float, what: str, ever: bool) -> None:
    """WARN after :data:`STALL_WARN_S` without ``what``, ERROR after :data:`STALL_ERROR_S`."""
    report.values["idle_s"] = round(idle, 1)
    if idle >= STALL_ERROR_S:
        report.worse(ERROR, f"no {what} for {idle:.0f} s" if ever else f"no {what} yet ({idle:.0f} s)")
    elif idle >= STALL_WARN_S:
        report.worse(WARN, f"no {what} for {idle:.0f} s" if ever else f"no {what} yet")


class Diagnostics:
    def __init__(self, node, diagnose: Callable[[], Report], hardware_id: str = "rlga_ros"):
        self.node, self.diagnose, self.hardware_id = node, diagnose, hardware_id
        d = ParameterDescriptor(
            description="publish a status on /diagnostics every this many wall seconds "
            "(0 = never); takes effect at restart",
            read_only=True,
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0, step=0.0)],
        )
        self.period = float(node.declare_parameter("diagnostics_period", 1.0, d).value)
        self.name = node.get_fully_qualified_name()
        self.pub = node.create_publisher(DiagnosticArray, TOPIC, 10) if self.period > 0 else None
        if self.pub is not None:
            node.create_timer(self.period, self.publish, clock=Clock(clock_type=ClockType.STEADY_TIME))

    def publish(self) -> None:
        if self.pub is None:
            return
        arr = DiagnosticArray(status=[status_msg(self.name, self.diagnose(), self.hardware_id)])
        arr.header.stamp = self.node.get_clock().now().to_msg()
        self.pub.publish(arr)


def attach(node, diagnose: Callable[[], Report], hardware_id: str = "rlga_ros") -> Diagnostics:
    """Publish ``diagnose()`` on ``/diagnostics`` every ``diagnostics_period`` wall seconds."""
    return Diagnostics(node, diagnose, hardware_id)
