"""``executor``: drive a robot greedily with a saved policy (``core.artifacts.load``: policy + ``som.npz``).

The executor encodes the sonar readings itself (core :class:`~rlga_ros.core.som.StateEncoder`), so it
needs no encoder node and runs against a real Nomad driver with remapping and parameters alone:
per-transducer topics or one topic with frame ids, a ``sensor_msgs/Range`` (REP 117) or
``std_msgs/Bool`` bumper, best-effort or reliable sensor QoS.

**Cycles** come from :mod:`rlga_ros.core.cycles` (``cycle.*``): one stamp per ring (the sim, default)
or, for a driver that stamps each transducer when it fires, the newest reading of each transducer
within a window (``cycle.assembly: window``; a missing transducer drops the cycle or, with
``cycle.missing: last``, is filled with its last reading up to ``cycle.max_age_s``).

**Event-driven.** A command goes out as soon as a complete cycle has arrived: the 16 sonar readings plus,
with ``bumper_sync: stamp`` (``auto`` for a Range bumper and the stamp rule), the bumper reading of that
stamp; otherwise the newest bumper state. The command is the greedy action of the cycle's state,
clamped to ``max_linear_speed``/``max_angular_speed``, or a zero Twist while the bumper is pressed.

**Fail-safe on wall time** (``mode: realtime``). A steady-clock watchdog, independent of sim time, of
the stamps and of the data path, ticks every ``robot.control_period``/40: when no complete cycle arrived for
``watchdog_s`` (0 = 1.05 control periods) it publishes a zero Twist (repeated every control period
while it holds), so a zero Twist goes out within one control period + 10 % of the last cycle, also
while the sim or driver is stopped. A bumper contact sends a zero Twist at once. A cycle whose stamp
is older than ``stale_after_s`` by the node clock is not acted on; stamps from the future or more than
``cycle.resync_s`` behind the node clock (a driver restart, an unsynchronised clock) are warned about
and acted on by their arrival (the watchdog keeps the robot safe), and the assemblers resynchronise
on stamps that jump back: never a silent stop. An exception in any callback publishes a zero Twist and
ends the node with exit code 1; leaving (SIGINT/SIGTERM) also sends a zero Twist. The artefact (policy
vs Q-table vs action table vs SOM) is checked before the first command (exit code 2 with the mismatch).

- ``mode: lockstep`` — exactly one command per new complete cycle (the lock-step sim steps once per
  command), no watchdog.

Every ``report_every_s`` wall seconds a status line: cycles, commands, current state/action or hold,
zero Twists by cause (watchdog, bumper), incomplete cycles.
"""

from __future__ import annotations

import sys
import time
import traceback
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Range
from std_msgs.msg import Bool

from ..core import artifacts, contract
from ..core.actions import ActionSet
from ..core.cycles import CycleConfig, make_assembler
from ..core.execution import Watchdog, check_policy
from ..core.fields import param
from ..core.som import SomFileError, StateEncoder
from . import diagnostics as diag
from . import messages, parameters, spinning
from .encoder_node import check_sonar_params, subscribe_sonars


@dataclass(frozen=True)
class ExecutorParams:
    policy_dir: str = param("", "artefact directory written by a learner (policy.npz, meta.json, som.npz)")
    mode: str = param(
        "realtime",
        "realtime: publish on a timer with a watchdog; lockstep: one command per cycle",
        choices=("realtime", "lockstep"),
    )
    robot: parameters.RobotPeriod = parameters.RobotPeriod()  # robot.control_period: the command period
    stale_after_s: float = param(
        0.0,
        "do not act on a cycle whose stamp is older than this by the node clock [s]; 0 = 1.5 control periods",
        0.0,
        3600.0,
    )
    watchdog_s: float = param(
        0.0,
        "realtime: zero Twist when no complete cycle arrived for this long (steady "
        "wall clock) [s]; 0 = 1.05 control periods",
        0.0,
        3600.0,
    )
    cycle: CycleConfig = CycleConfig()
    sonar_layout: str = param(
        "single_topic",
        "single_topic: all transducers on `sonar_topic`, index from "
        "frame_id; per_topic: `<sonar_topic>_00` .. `_15`; scan: one "
        "LaserScan of 16 ranges on `<sonar_topic>_scan`",
        choices=("single_topic", "per_topic", "scan"),
    )
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or topic prefix (per_topic, scan)")
    sonar_frame_format: str = param(contract.SONAR_FRAME_FORMAT, "frame_id of transducer i, as a %-format of i")
    sonar_frame_ids: tuple[str, ...] = param(("",), "explicit 16 frame_ids ([''] = use sonar_frame_format)")
    bumper_topic: str = param("bumper", "bumper topic")
    bumper_type: str = param(
        "range", "range: sensor_msgs/Range (REP 117, -inf = contact); bool: std_msgs/Bool", choices=("range", "bool")
    )
    bumper_sync: str = param(
        "auto",
        "stamp: a cycle is complete with the bumper reading of the sonar stamp; "
        "latest: use the newest bumper state; auto: stamp for range with "
        "cycle.assembly stamp, else latest",
        choices=("auto", "stamp", "latest"),
    )
    sensor_qos: str = param(
        "auto",
        "auto (reliable in lockstep, sensor_data in realtime), sensor_data or reliable",
        choices=("auto", "sensor_data", "reliable"),
    )
    max_linear_speed: float = param(0.3, "clamp |linear.x| [m/s]", 0.0, 10.0)
    max_angular_speed: float = param(0.8, "clamp |angular.z| [rad/s]", 0.0, 10.0)
    report_every_s: float = param(5.0, "log a status line every this many wall seconds (0 = never)", 0.0, 3600.0)


def _build(nested: dict) -> ExecutorParams:
    """Every check start-up makes, so a runtime change is refused exactly when a start would be."""
    p = parameters.config_from_nested(ExecutorParams, nested)
    check_sonar_params(p)
    parameters.check_topic(p.bumper_topic, "bumper_topic")
    if p.bumper_type == "bool" and p.bumper_sync == "stamp":
        raise parameters.ParamError(
            "parameter bumper_sync: 'stamp' needs bumper_type range (std_msgs/Bool has no stamp)"
        )
    if p.cycle.assembly == "window" and p.bumper_sync == "stamp":
        raise parameters.ParamError(
            "parameter bumper_sync: 'stamp' needs cycle.assembly stamp (a driver's bumper has "
            "its own stamps): use latest"
        )
    load_policy(p.policy_dir)
    return p


def load_policy(policy_dir: str):
    """(artefact, encoder, actions) of ``policy_dir``, consistent with each other, or ParamError."""
    if not policy_dir:
        raise parameters.ParamError("parameter policy_dir: required (an artefact directory from a learner)")

    def load():
        try:
            art = artifacts.load(policy_dir)
            artifacts.require_meta(art, "actions")
            encoder = StateEncoder.load(art.som_path)
            acts = art.meta["actions"]
            actions = ActionSet(tuple(acts["angular_speeds"]), acts["linear_speed"])
        except (artifacts.ArtifactError, SomFileError, OSError, KeyError, ValueError) as e:
            raise parameters.ParamError(f"parameter policy_dir: {e}") from None
        if encoder.n_states != art.q.shape[0]:
            raise parameters.ParamError(
                f"parameter policy_dir: som.npz has {encoder.n_states} states, the policy {art.q.shape[0]}"
            )
        try:  # before the first command: never an index error in a callback
            check_policy(art.policy, art.q, encoder.n_states, actions.n, policy_dir)
        except ValueError as e:
            raise parameters.ParamError(f"parameter policy_dir: inconsistent artefact: {e}") from None
        return art, encoder, actions

    return parameters.load_cached(f"{policy_dir}/meta.json", load)


RUNTIME = ("max_linear_speed", "max_angular_speed", "stale_after_s", "watchdog_s")
"""The parameters that take effect while the executor runs (:meth:`ExecutorNode._apply`); the rest are read-only."""


class ExecutorNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("executor", **kwargs)
        parameters.refuse_moved(self)
        specs = parameters.declare_config(self, ExecutorParams(), runtime=RUNTIME)
        self.p = parameters.read_config(self, specs, _build)  # every check, also the policy files
        parameters.install_validator(self, specs, _build, self._apply)
        self.art, self.encoder, self.actions = load_policy(self.p.policy_dir)
        learnt = ((self.art.meta.get("config") or {}).get("robot") or {}).get("control_period")
        if learnt is not None and learnt != self.p.robot.control_period:
            self.get_logger().warn(
                f"robot.control_period {self.p.robot.control_period} s, but the policy learnt "
                f"with {learnt} s: each action now lasts a different time"
            )
        self.policy = np.asarray(self.art.policy, dtype=np.int64)
        self.lockstep = self.p.mode == "lockstep"
        window = self.p.cycle.assembly == "window"
        self.sync_bumper = self.p.bumper_type == "range" and self.p.bumper_sync != "latest" and not window
        self.cycles = make_assembler(
            self.p.cycle,
            self.p.robot.control_period,
            extras=("bumper",) if self.sync_bumper else (),
            warn=self.get_logger().warn,
        )
        self.resync_ns = int(round(self.p.cycle.resync_s * 1e9))
        self.clock_warnings = 0
        self._clock_state = ""  # '', 'future', 'behind': current stamp/clock mismatch
        self.latest: tuple[int, int] | None = None  # (stamp ns, state) of the newest complete cycle
        self.pressed = False  # newest bumper state
        self._bumper_ns = -1
        self.holding = ""
        self.action: int | None = None  # last action commanded
        self.sent = self.nan_cycles = self.stale_cycles = 0
        self.zeros = {"watchdog": 0, "bumper": 0}
        self.trips: list[float] = []  # wall s from the last cycle to the watchdog's zero
        self.steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._bumper_zero = 0.0  # monotonic time of the last bumper zero Twist
        qs = messages.sensor_qos(self.p.sensor_qos, self.p.mode)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", messages.command_qos(self.p.mode))
        subscribe_sonars(self, self.p, qs, self._guard(self.on_reading))
        if self.p.bumper_type == "bool":
            self.create_subscription(Bool, self.p.bumper_topic, self._guard(self.on_bumper), qs)
        else:
            self.create_subscription(Range, self.p.bumper_topic, self._guard(self.on_bumper), qs)
        self._apply(self.p)
        if not self.lockstep:
            self.create_timer(self.p.robot.control_period / 40, self._guard(self.on_watchdog), clock=self.steady)
        if self.p.report_every_s > 0:
            self.create_timer(self.p.report_every_s, self._guard(self.report), clock=self.steady)
        self._window = diag.Window()
        self.diagnostics = diag.attach(self, self.diagnose)
        self.get_logger().info(
            f"policy {self.p.policy_dir} ({self.art.meta.get('algo')}, "
            f"{len(self.policy)} states), mode {self.p.mode}, sonar {self.p.sonar_layout} "
            f"on {self.p.sonar_topic!r}, bumper {self.p.bumper_type} on {self.p.bumper_topic!r} "
            f"({'in the cycle by stamp' if self.sync_bumper else 'newest state'})"
        )
        self.announce_ready(self.p.mode)

    def _apply(self, p: ExecutorParams) -> None:
        """Runtime-changeable: speed limits, the stale time and the watchdog (the rest needs a restart)."""
        self.max_v, self.max_w = p.max_linear_speed, p.max_angular_speed
        self.stale_ns = int(round((p.stale_after_s or 1.5 * p.robot.control_period) * 1e9))
        deadline = p.watchdog_s or 1.05 * p.robot.control_period
        if getattr(self, "watchdog", None) is None:
            self.watchdog = Watchdog(deadline, p.robot.control_period)
        else:
            self.watchdog.deadline_s = deadline

    def _guard(self, fn):
        """Any exception in a callback: zero Twist, the traceback on stderr, exit code 1 (never a robot
        left driving on its last command by a dead executor)."""

        def run(*args):
            if self.finished.done():
                return
            try:
                fn(*args)
            except Exception as e:
                self.get_logger().error(
                    f"{type(e).__name__} in {fn.__name__}: {e}; zero Twist, exiting\n{traceback.format_exc()}"
                )
                try:
                    self.stop_robot()
                finally:
                    self.finish(1)

        run.__name__ = fn.__name__
        return run

    # -- inputs: a complete cycle commands at once -------------------------------------------------
    def on_reading(self, ns: int, index: int, value: float) -> None:
        self.on_cycle(self.cycles.add_range(ns, index, value, time.monotonic()))

    def on_bumper(self, msg) -> None:
        pressed = contract.bumper_pressed(msg)
        was = self.pressed
        cyc = None
        if isinstance(msg, Range):
            ns = contract.stamp_ns(msg.header.stamp)
            if ns >= self._bumper_ns:  # the newest state, not a late message
                self._bumper_ns, self.pressed = ns, pressed
            if self.sync_bumper:
                cyc = self.cycles.add(ns, "bumper", pressed)
        else:
            self.pressed = pressed
        if cyc is not None:
            self.on_cycle(cyc)
        elif self.pressed and not was and not self.lockstep:
            self.command()  # contact: zero Twist now, not at the next cycle

    def on_cycle(self, cyc) -> None:
        if cyc is None:
            return
        if np.isnan(cyc.ranges).any():
            self.nan_cycles += 1
            self.get_logger().warn(f"dropped cycle at {cyc.ns * 1e-9:.3f} s: NaN readings")
            return
        self.latest = (cyc.ns, self.encoder.encode(cyc.ranges))
        if not self.lockstep and not self._check_stamp(cyc.ns):
            self.stale_cycles += 1  # arrived too late to act on: the watchdog holds
            return
        if not self.lockstep:  # the cycle's time: when its newest reading arrived (window rule), else now
            self.watchdog.cycle(cyc.arrived if cyc.arrived is not None else time.monotonic())
        self.command()

    def _check_stamp(self, ns: int) -> bool:
        """False if the cycle is too old to act on. Stamps that do not fit the node clock at all (from the
        future, or more than cycle.resync_s behind it) are warned about once per episode and acted on by
        their arrival time: the wall watchdog, not the stamps, keeps the robot safe."""
        now = self.get_clock().now().nanoseconds
        if now == 0:  # use_sim_time before the first /clock: nothing to compare
            return True
        lag = now - ns
        state = "future" if lag < -self.resync_ns else "behind" if lag > self.resync_ns else ""
        if state != self._clock_state:
            if state:
                self.clock_warnings += 1
                self.get_logger().warn(
                    f"sonar stamps are {abs(lag) * 1e-9:.3f} s {'ahead of' if state == 'future' else 'behind'} the "
                    f"node clock (driver restart or unsynchronised clock?): resynchronising, acting on arrival time"
                )
            else:
                self.get_logger().info("sonar stamps agree with the node clock again")
            self._clock_state = state
        return bool(state) or lag <= self.stale_ns

    def on_watchdog(self) -> None:
        """Real time, steady clock: zero Twist when no complete cycle came for watchdog_s, or the bumper is
        pressed (repeated every control period while holding)."""
        now = time.monotonic()
        self.on_cycle(self.cycles.poll(now))  # window rule: a ring whose last reading was dropped
        why = self.watchdog.check(now)
        if why is None and self.pressed and now - self._bumper_zero >= self.p.robot.control_period:
            why = "bumper pressed"  # repeat the bumper's zero every control period
        if why is None:
            return
        if self.watchdog.tripped_after is not None:
            self.trips.append(self.watchdog.tripped_after)
            self.get_logger().warn(
                f"watchdog: zero Twist {1e3 * self.watchdog.tripped_after:.0f} ms (wall) after the last complete cycle"
            )
            self.watchdog.tripped_after = None
        self.command(why if not self.pressed else None)

    # -- the command -----------------------------------------------------------------------------
    def hold_reason(self) -> tuple[str, str] | None:
        """(why, kind) when the command must be a zero Twist, kind 'watchdog' or 'bumper'."""
        if self.latest is None:
            return "no complete sonar cycle yet", "watchdog"
        if self.pressed:
            return "bumper pressed", "bumper"
        return None

    def command(self, watchdog: str | None = None) -> None:
        hold = (watchdog, "watchdog") if watchdog else self.hold_reason()
        self.sent += 1
        if hold:
            why, kind = hold
            if why != self.holding:
                self.get_logger().warn(f"holding (zero Twist): {why}")
            self.holding = why
            self.zeros[kind] += 1
            if kind == "bumper":
                self._bumper_zero = time.monotonic()
            self.cmd_pub.publish(Twist())
            return
        if self.holding:
            self.get_logger().info("resuming")
            self.holding = ""
        self.action = int(self.policy[self.latest[1]])
        v, w = self.actions.command(self.action)
        v = float(np.clip(v, -self.max_v, self.max_v))
        w = float(np.clip(w, -self.max_w, self.max_w))
        self.cmd_pub.publish(messages.twist_msg(v, w))

    # -- reporting -------------------------------------------------------------------------------
    def counts(self) -> str:
        z = self.zeros
        a = self.cycles
        bad = "".join(
            f", {n} {what}"
            for n, what in (
                (self.nan_cycles, "with NaN"),
                (self.stale_cycles, "stale on arrival"),
                (a.filled, "readings filled"),
                (a.late, "late readings"),
                (a.resyncs, "resyncs"),
                (self.clock_warnings, "clock warnings"),
            )
            if n
        )
        return (
            f"{self.sent} commands ({z['watchdog']} watchdog + {z['bumper']} bumper zero), "
            f"{self.cycles.complete} cycles{bad}, {self.cycles.dropped} incomplete"
        )

    def report(self) -> None:
        if self.holding:
            now = f"holding: {self.holding}"
        elif self.latest is not None and self.action is not None:
            now = f"state {self.latest[1]} -> action {self.action}"
        else:
            now = "no command yet"
        hint = ""
        if self.sync_bumper and self.cycles.complete == 0 and self.cycles.dropped:
            hint = " (no sonar+bumper cycle with one stamp: bumper_sync:=latest for a driver's own bumper stamps?)"
        self.get_logger().info(f"{self.counts()}; {now}{hint}")

    def stop_robot(self) -> None:
        """A zero Twist that reaches the subscribers before this process ends (reliable: wait for the acks)."""
        from rclpy.duration import Duration

        self.cmd_pub.publish(Twist())
        self.cmd_pub.wait_for_all_acked(Duration(seconds=1.0))

    def diagnose(self) -> diag.Report:
        """WARN while holding (zero Twist) and on incomplete/NaN/stale cycles in the window; ERROR when no
        complete sonar cycle came for 10 s (the robot is held, the sensor path is broken)."""
        a, w, z = self.cycles, self._window, self.zeros
        r = diag.Report(
            values={
                "commands": self.sent,
                "zero_watchdog": z["watchdog"],
                "zero_bumper": z["bumper"],
                "cycles": a.complete,
                "incomplete": a.dropped,
                "nan_cycles": self.nan_cycles,
                "stale_cycles": self.stale_cycles,
                "filled_readings": a.filled,
                "resyncs": a.resyncs,
                "clock_warnings": self.clock_warnings,
                "watchdog_trips": len(self.trips),
                "holding": bool(self.holding),
                "bumper_pressed": self.pressed,
            }
        )
        if self.latest is not None:
            r.values["state"] = self.latest[1]
        if self.action is not None and not self.holding:
            r.values["action"] = self.action
        if self.holding:
            r.values["reason"] = self.holding
            r.worse(diag.WARN, f"holding: {self.holding}")
        for key, n, what in (
            ("incomplete", a.dropped, "incomplete sonar cycles"),
            ("nan", self.nan_cycles, "cycles with NaN readings"),
            ("stale", self.stale_cycles, "cycles stale on arrival"),
        ):
            d = int(w.delta(key, n))
            if d:
                r.worse(diag.WARN, f"{d} {what}")
        diag.stall(r, w.idle_s("cycles", a.complete), "complete sonar cycle", a.complete > 0)
        return r

    def close(self) -> None:
        if not self.lockstep and self.sent:
            try:
                self.stop_robot()  # leaving: the robot must not keep the last command
            except Exception as e:  # ROS already shut down (second signal)
                sys.stderr.write(f"executor: final zero Twist not sent: {e}\n")
        if self.trips:
            t = np.asarray(self.trips) * 1e3
            print(
                f"[executor] watchdog: {len(t)} zero Twists after sensor loss, {np.median(t):.0f} ms median, "
                f"{t.max():.0f} ms max (wall, from the last complete cycle)",
                flush=True,
            )
        print(f"[executor] {self.counts()}", flush=True)


def main(args=None) -> int:
    return spinning.spin_main(lambda: ExecutorNode(), args, prog="executor")


if __name__ == "__main__":
    sys.exit(main())
