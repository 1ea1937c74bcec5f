"""``encoder``: 16 sonar readings of one cycle → the SOM state index, published as ``state``.

Readings are assembled into ring cycles by :mod:`rlga_ros.core.cycles` (parameters ``cycle.*``):
by ``header.stamp`` (default, the sim: a cycle is complete once all 16 transducers of one stamp
arrived; older incomplete cycles are then dropped and counted) or, for a real driver that stamps each
transducer, the newest reading of each transducer within a window (``cycle.assembly: window``). A
clock jump (driver restart, a future-stamped cycle) is warned about and resynchronised: the encoder
keeps producing states.
REP 117: ``+inf`` (nothing detected) counts as ``max_range``, ``-inf`` as ``min_range``; a NaN reading
drops its cycle with a warning. ``state`` is a ``sensor_msgs/JointState`` stamped with the cycle's
stamp: ``name=['som_state']``, ``position=[float(state)]``. Encoding is the core's
:meth:`~rlga_ros.core.som.StateEncoder.encode`.
"""

from __future__ import annotations

import functools
import sys
import time
from dataclasses import dataclass

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, Range

from ..core import cdr, contract
from ..core.cycles import CycleConfig, make_assembler
from ..core.fields import param
from ..core.learning import resolve_som
from ..core.som import SomFileError, StateEncoder
from . import diagnostics as diag
from . import messages, parameters, spinning
from .sonar_scan import subscribe_scan


@dataclass(frozen=True)
class EncoderParams:
    som: str = param("wall_following", "trained state encoder: a name in config/som or a path to a .npz")
    mode: str = param("realtime", "realtime or lockstep (selects the default QoS)", choices=("realtime", "lockstep"))
    sonar_layout: str = param(
        "single_topic",
        "single_topic: all transducers on `sonar_topic`, index from "
        "frame_id; per_topic: `<sonar_topic>_00` .. `_15`; scan: one "
        "LaserScan of 16 ranges on `<sonar_topic>_scan`",
        choices=("single_topic", "per_topic", "scan"),
    )
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or topic prefix (per_topic)")
    sonar_frame_format: str = param(contract.SONAR_FRAME_FORMAT, "frame_id of transducer i, as a %-format of i")
    sonar_frame_ids: tuple[str, ...] = param(
        ("",), "explicit 16 frame_ids in transducer order (overrides sonar_frame_format; [''] = unused)"
    )
    sensor_qos: str = param(
        "auto",
        "auto (reliable in lockstep, sensor_data in realtime), sensor_data or reliable",
        choices=("auto", "sensor_data", "reliable"),
    )
    robot: parameters.RobotPeriod = parameters.RobotPeriod()  # robot.control_period: the default cycle window
    cycle: CycleConfig = CycleConfig()
    report_every_s: float = param(10.0, "log cycle counts every this many wall seconds (0 = never)", 0.0, 3600.0)


def check_sonar_params(p) -> None:
    """The sonar parameters the subscriptions need (frame ids, topic names): start-up and runtime alike."""
    frame_index(p)
    parameters.check_topic(sonar_input_topic(p), "sonar_topic")


def sonar_input_topic(p) -> str:
    """The (first) topic the sonar subscriptions read: ``sonar``, ``sonar_00`` or ``sonar_scan``."""
    return {"single_topic": p.sonar_topic, "scan": contract.scan_topic(p.sonar_topic)}.get(
        p.sonar_layout, f"{p.sonar_topic}_00"
    )


def _build(nested: dict) -> EncoderParams:
    p = parameters.config_from_nested(EncoderParams, nested)
    check_sonar_params(p)
    load_encoder(p.som)
    return p


def load_encoder(som: str) -> StateEncoder:
    """The encoder file of parameter ``som`` (start-up and runtime checks alike; cached while unchanged)."""
    path = resolve_som(som)

    def load() -> StateEncoder:
        try:
            return StateEncoder.load(path)
        except (SomFileError, OSError) as e:
            raise parameters.ParamError(f"parameter som: cannot load {path}: {e}") from None

    return parameters.load_cached(path, load)


def frame_index(p) -> contract.FrameIndex:
    return contract.FrameIndex(contract.sonar_frame_ids(p.sonar_frame_format, [x for x in p.sonar_frame_ids if x]))


def subscribe_sonars(node, p, qos, on_reading, on_ring=None, raw: bool = False) -> None:
    """Subscribe the 16 transducers per ``p`` (layout, topic/prefix, frame ids): ``on_reading(ns, index,
    value)`` per reading, ``value`` in metres with REP 117 applied (NaN = invalid); with ``on_ring``, a
    ring scan's 16 readings go to ``on_ring(ns, values)`` in one call (the assemblers' ``add_ring``);
    ``raw``: messages read from their bytes (:mod:`rlga_ros.core.cdr`, the same values)."""
    sub = functools.partial(messages.subscribe_decoded, node, Range) if raw else None
    if p.sonar_layout == "scan":
        subscribe_scan(node, contract.scan_topic(p.sonar_topic), qos, on_reading, on_ring, raw)
        return
    if p.sonar_layout == "single_topic":
        index = frame_index(p)
        unknown: set[str] = set()

        def cb(msg: Range) -> None:
            i = index(msg.header.frame_id)
            if i is None:
                if msg.header.frame_id not in unknown:
                    unknown.add(msg.header.frame_id)
                    node.get_logger().warn(
                        f"ignoring Range with unknown frame_id {msg.header.frame_id!r} "
                        f"(expected {sorted(index.index)[:2]}..., see sonar_frame_format)"
                    )
                return
            on_reading(contract.stamp_ns(msg.header.stamp), i, contract.reading(msg))

        if sub is not None:
            sub(p.sonar_topic, cdr.range_msg, cb, qos)
        else:
            node.create_subscription(Range, p.sonar_topic, cb, qos)
    else:
        for i, topic in enumerate(contract.sonar_topics("per_topic", p.sonar_topic)):
            cb = lambda msg, i=i: on_reading(contract.stamp_ns(msg.header.stamp), i, contract.reading(msg))  # noqa: E731
            if sub is not None:
                sub(topic, cdr.range_msg, cb, qos)
            else:
                node.create_subscription(Range, topic, cb, qos)


class EncoderNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("encoder", **kwargs)
        parameters.refuse_moved(self)
        specs = parameters.declare_config(self, EncoderParams(), runtime=())
        self.p = parameters.read_config(self, specs, _build)  # validates frame ids, topics, the SOM file
        parameters.install_validator(
            self,
            specs,
            _build,
            lambda _cfg: self.get_logger().warn("encoder parameters changed: they take effect when the node restarts"),
        )
        path = resolve_som(self.p.som)
        self.encoder = load_encoder(self.p.som)
        self.cycles = make_assembler(self.p.cycle, self.p.robot.control_period, warn=self.get_logger().warn)
        self.invalid = 0
        self.state_pub = self.create_publisher(JointState, "state", messages.command_qos(self.p.mode))
        # the state message serialised once; per cycle its stamp and position are overwritten (core/cdr.py)
        self._state = cdr.Template("joint_state", serialize_message(messages.state_msg(0, 0)))
        subscribe_sonars(
            self, self.p, messages.sensor_qos(self.p.sensor_qos, self.p.mode), self.on_reading, self.on_ring, raw=True
        )
        self._reported = (0, 0)
        if self.p.cycle.assembly == "window":  # close rings whose last readings were dropped
            self.create_timer(self.cycles.settle_s / 4, self.on_poll, clock=Clock(clock_type=ClockType.STEADY_TIME))
        if self.p.report_every_s > 0:
            self.create_timer(self.p.report_every_s, self.report, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._window = diag.Window()
        self.diagnostics = diag.attach(self, self.diagnose)
        self.get_logger().info(
            f"encoder {path} ({self.encoder.n_states} states), sonar {self.p.sonar_layout} "
            f"on {self.p.sonar_topic!r}, cycles by {self.p.cycle.assembly}"
        )
        self.announce_ready(f"{self.encoder.n_states} states")

    def on_reading(self, ns: int, index: int, value: float) -> None:
        self.on_cycle(self.cycles.add_range(ns, index, value, time.monotonic()))

    def on_ring(self, ns: int, values: list[float]) -> None:
        for cyc in self.cycles.add_ring(ns, values, time.monotonic()):
            self.on_cycle(cyc)

    def on_poll(self) -> None:
        self.on_cycle(self.cycles.poll(time.monotonic()))

    def on_cycle(self, cyc) -> None:
        if cyc is None:
            return
        if np.isnan(cyc.ranges).any():
            self.invalid += 1
            bad = [i for i in range(contract.N_SONARS) if np.isnan(cyc.ranges[i])]
            self.get_logger().warn(f"dropped cycle at {cyc.ns * 1e-9:.3f} s: NaN reading from sonar(s) {bad}")
            return
        t = self._state
        t.stamp(cyc.ns)
        t.floats("position", (float(self.encoder.encode(cyc.ranges)),), "d")
        self.state_pub.publish(t.bytes())

    def counts(self) -> str:
        a = self.cycles
        extra = "".join(
            f", {n} {what}"
            for n, what in ((a.filled, "readings filled with their last value"), (a.resyncs, "clock resyncs"))
            if n
        )
        return (
            f"{a.complete - self.invalid} cycles encoded, {a.dropped} incomplete dropped, "
            f"{self.invalid} with NaN dropped, {a.late} late messages{extra}"
        )

    def report(self) -> None:
        now = (self.cycles.complete, self.cycles.dropped)
        if now != self._reported:
            self._reported = now
            if self.cycles.dropped:
                self.get_logger().warn(self.counts())
            else:
                self.get_logger().info(self.counts())

    def diagnose(self) -> diag.Report:
        """WARN on incomplete, NaN or (real time) late cycles in the window and on a stall; ERROR when no
        sonar cycle came for 10 s. Lock-step duplicates (the sim's idle republish) are not late."""
        a, w = self.cycles, self._window
        r = diag.Report(
            values={
                "cycles_encoded": a.complete - self.invalid,
                "incomplete_dropped": a.dropped,
                "nan_dropped": self.invalid,
                "late_messages": a.late,
                "states": self.encoder.n_states,
            }
        )
        new = {
            k: int(w.delta(k, v))
            for k, v in (("cycles", a.complete), ("dropped", a.dropped), ("nan", self.invalid), ("late", a.late))
        }
        r.values["cycles_in_window"] = new["cycles"]
        if new["dropped"]:
            r.worse(diag.WARN, f"{new['dropped']} incomplete sonar cycles dropped")
        if new["nan"]:
            r.worse(diag.WARN, f"{new['nan']} cycles with NaN readings dropped")
        if new["late"] and self.p.mode == "realtime":
            r.worse(diag.WARN, f"{new['late']} late sonar messages")
        diag.stall(r, w.idle_s("cycles", a.complete), "complete sonar cycle", a.complete > 0)
        return r

    def close(self) -> None:
        print(f"[encoder] {self.counts()}", flush=True)


def main(args=None) -> int:
    return spinning.spin_main(lambda: EncoderNode(), args, prog="encoder")


if __name__ == "__main__":
    sys.exit(main())
