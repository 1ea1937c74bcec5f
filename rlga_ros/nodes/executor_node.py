"""``executor``: drive a robot greedily with a saved policy (``core.artifacts.load``: policy + ``som.npz``).

The executor encodes the sonar readings itself (core :class:`~rlga_ros.core.som.StateEncoder`), so it
needs no encoder node and runs against a real Nomad driver with remapping and parameters alone:
per-transducer topics or one topic with frame ids, a ``sensor_msgs/Range`` (REP 117) or
``std_msgs/Bool`` bumper, best-effort or reliable sensor QoS.

**Event-driven.** A command goes out as soon as a complete cycle has arrived: the 16 sonar readings of
one stamp plus, with ``bumper_sync: stamp`` (``auto`` for a Range bumper), the bumper reading of that
stamp; with ``bumper_sync: latest`` (``auto`` for a Bool bumper, which has no stamp) the newest bumper
state. The command is the greedy action of the cycle's state, clamped to
``max_linear_speed``/``max_angular_speed``, or a zero Twist while the bumper is pressed.

- ``mode: realtime`` — additionally a **watchdog** timer on the node clock (sim time with
  ``use_sim_time``) every ``control_period``: if the newest complete cycle is older than
  ``stale_after_s`` (0 = 1.5 control periods: one period plus jitter) or there is none, or the bumper is
  pressed, it publishes a zero Twist and holds; otherwise it publishes nothing (the cycles command).
  A bumper contact (newest bumper state) also sends a zero Twist at once, and a cycle whose stamp is
  already stale when it completes is not acted on.
- ``mode: lockstep`` — exactly one command per new complete cycle (the lock-step sim steps once per
  command), no timer.

Every ``report_every_s`` wall seconds a status line: cycles, commands, current state/action or hold,
zero Twists by cause (watchdog, bumper), incomplete cycles.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Twist
from rclpy.clock import Clock, ClockType
from sensor_msgs.msg import Range
from std_msgs.msg import Bool

from ..core import artifacts
from ..core.actions import ActionSet
from ..core.config import param
from ..core.som import SomFileError, StateEncoder
from . import common as c
from . import diagnostics as diag
from .encoder_node import check_sonar_params, subscribe_sonars


@dataclass(frozen=True)
class ExecutorParams:
    policy_dir: str = param("", "artefact directory written by a learner (policy.npz, meta.json, som.npz)")
    mode: str = param("realtime", "realtime: publish on a timer with a watchdog; lockstep: one command per cycle",
                      choices=("realtime", "lockstep"))
    control_period: float = param(0.3, "command period [s] (node clock)", 0.01, 10.0)
    stale_after_s: float = param(0.0, "hold (zero Twist) when the newest complete sonar cycle is older than "
                                      "this [s]; 0 = 1.5 control periods", 0.0, 3600.0)
    sonar_layout: str = param("single_topic", "single_topic: all transducers on `sonar_topic`, index from "
                                              "frame_id; per_topic: `<sonar_topic>_00` .. `_15`",
                              choices=("single_topic", "per_topic"))
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or topic prefix (per_topic)")
    sonar_frame_format: str = param(c.SONAR_FRAME_FORMAT, "frame_id of transducer i, as a %-format of i")
    sonar_frame_ids: tuple[str, ...] = param(("",), "explicit 16 frame_ids ([''] = use sonar_frame_format)")
    bumper_topic: str = param("bumper", "bumper topic")
    bumper_type: str = param("range", "range: sensor_msgs/Range (REP 117, -inf = contact); bool: std_msgs/Bool",
                             choices=("range", "bool"))
    bumper_sync: str = param("auto", "stamp: a cycle is complete with the bumper reading of the sonar stamp; "
                                     "latest: use the newest bumper state; auto: stamp for range, latest for bool",
                             choices=("auto", "stamp", "latest"))
    sensor_qos: str = param("auto", "auto (reliable in lockstep, sensor_data in realtime), sensor_data or reliable",
                            choices=("auto", "sensor_data", "reliable"))
    max_linear_speed: float = param(0.3, "clamp |linear.x| [m/s]", 0.0, 10.0)
    max_angular_speed: float = param(0.8, "clamp |angular.z| [rad/s]", 0.0, 10.0)
    report_every_s: float = param(5.0, "log a status line every this many wall seconds (0 = never)", 0.0, 3600.0)


def _build(nested: dict) -> ExecutorParams:
    """Every check start-up makes, so a runtime change is refused exactly when a start would be."""
    p = c.config_from_nested(ExecutorParams, nested)
    check_sonar_params(p)
    c.check_topic(p.bumper_topic, "bumper_topic")
    if p.bumper_type == "bool" and p.bumper_sync == "stamp":
        raise c.ParamError("parameter bumper_sync: 'stamp' needs bumper_type range (std_msgs/Bool has no stamp)")
    load_policy(p.policy_dir)
    return p


def load_policy(policy_dir: str):
    """(artefact, encoder, actions) of ``policy_dir``, consistent with each other, or ParamError."""
    if not policy_dir:
        raise c.ParamError("parameter policy_dir: required (an artefact directory from a learner)")

    def load():
        try:
            art = artifacts.load(policy_dir)
            artifacts.require_meta(art, "actions")
            encoder = StateEncoder.load(art.som_path)
            acts = art.meta["actions"]
            actions = ActionSet(tuple(acts["angular_speeds"]), acts["linear_speed"])
        except (artifacts.ArtifactError, SomFileError, OSError, KeyError, ValueError) as e:
            raise c.ParamError(f"parameter policy_dir: {e}") from None
        if encoder.n_states != art.q.shape[0]:
            raise c.ParamError(f"parameter policy_dir: som.npz has {encoder.n_states} states, the policy "
                               f"{art.q.shape[0]}")
        return art, encoder, actions
    return c.load_cached(f"{policy_dir}/meta.json", load)


RUNTIME = ("max_linear_speed", "max_angular_speed", "stale_after_s")
"""The parameters that take effect while the executor runs (:meth:`ExecutorNode._apply`); the rest are read-only."""


class ExecutorNode(c.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("executor", **kwargs)
        specs = c.declare_config(self, ExecutorParams(), runtime=RUNTIME)
        self.p = c.read_config(self, specs, _build)       # every check, also the policy files
        c.install_validator(self, specs, _build, self._apply)
        self.art, self.encoder, self.actions = load_policy(self.p.policy_dir)
        self.policy = np.asarray(self.art.policy, dtype=np.int64)
        self.lockstep = self.p.mode == "lockstep"
        self.sync_bumper = self.p.bumper_type == "range" and self.p.bumper_sync != "latest"
        self.cycles = c.CycleAssembler(extras=("bumper",) if self.sync_bumper else ())
        self.latest: tuple[int, int] | None = None      # (stamp ns, state) of the newest complete cycle
        self.pressed = False                            # newest bumper state
        self._bumper_ns = -1
        self.holding = ""
        self.action: int | None = None                  # last action commanded
        self.sent = self.nan_cycles = self.stale_cycles = 0
        self.zeros = {"watchdog": 0, "bumper": 0}
        qs = c.sensor_qos(self.p.sensor_qos, self.p.mode)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", c.command_qos(self.p.mode))
        subscribe_sonars(self, self.p, qs, self.on_reading)
        if self.p.bumper_type == "bool":
            self.create_subscription(Bool, self.p.bumper_topic, self.on_bumper, qs)
        else:
            self.create_subscription(Range, self.p.bumper_topic, self.on_bumper, qs)
        self._apply(self.p)
        if not self.lockstep:
            self.create_timer(self.p.control_period, self.on_watchdog)
        if self.p.report_every_s > 0:
            self.create_timer(self.p.report_every_s, self.report, clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._window = diag.Window()
        self.diagnostics = diag.attach(self, self.diagnose)
        self.get_logger().info(f"policy {self.p.policy_dir} ({self.art.meta.get('algo')}, "
                               f"{len(self.policy)} states), mode {self.p.mode}, sonar {self.p.sonar_layout} "
                               f"on {self.p.sonar_topic!r}, bumper {self.p.bumper_type} on {self.p.bumper_topic!r} "
                               f"({'in the cycle by stamp' if self.sync_bumper else 'newest state'})")
        self.announce_ready(self.p.mode)

    def _apply(self, p: ExecutorParams) -> None:
        """Runtime-changeable: speed limits and the stale time (the rest needs a restart)."""
        self.max_v, self.max_w = p.max_linear_speed, p.max_angular_speed
        self.stale_ns = int(round((p.stale_after_s or 1.5 * p.control_period) * 1e9))

    # -- inputs: a complete cycle commands at once -------------------------------------------------
    def on_reading(self, msg: Range, index: int) -> None:
        self.on_cycle(self.cycles.add_range(c.stamp_ns(msg.header.stamp), index, c.reading(msg)))

    def on_bumper(self, msg) -> None:
        pressed = c.bumper_pressed(msg)
        was = self.pressed
        cyc = None
        if isinstance(msg, Range):
            ns = c.stamp_ns(msg.header.stamp)
            if ns >= self._bumper_ns:                  # the newest state, not a late message
                self._bumper_ns, self.pressed = ns, pressed
            if self.sync_bumper:
                cyc = self.cycles.add(ns, "bumper", pressed)
        else:
            self.pressed = pressed
        if cyc is not None:
            self.on_cycle(cyc)
        elif self.pressed and not was and not self.lockstep:
            self.command()                             # contact: zero Twist now, not at the next cycle

    def on_cycle(self, cyc) -> None:
        if cyc is None:
            return
        if np.isnan(cyc.ranges).any():
            self.nan_cycles += 1
            self.get_logger().warn(f"dropped cycle at {cyc.ns * 1e-9:.3f} s: NaN readings")
            return
        self.latest = (cyc.ns, self.encoder.encode(cyc.ranges))
        if not self.lockstep and self._stale():
            self.stale_cycles += 1                     # arrived too late to act on: the watchdog holds
            return
        self.command()

    def on_watchdog(self) -> None:
        """Real time: zero Twist when there is no fresh complete cycle or the bumper is pressed."""
        if self.hold_reason():
            self.command()

    # -- the command -----------------------------------------------------------------------------
    def _stale(self) -> bool:
        return self.get_clock().now().nanoseconds - self.latest[0] > self.stale_ns

    def hold_reason(self) -> tuple[str, str] | None:
        """(why, kind) when the command must be a zero Twist, kind 'watchdog' or 'bumper'."""
        if self.latest is None:
            return "no complete sonar cycle yet", "watchdog"
        if self.pressed:
            return "bumper pressed", "bumper"
        if not self.lockstep and self._stale():
            return "sonar data stale", "watchdog"
        return None

    def command(self) -> None:
        hold = self.hold_reason()
        self.sent += 1
        if hold:
            why, kind = hold
            if why != self.holding:
                self.get_logger().warn(f"holding (zero Twist): {why}")
            self.holding = why
            self.zeros[kind] += 1
            self.cmd_pub.publish(Twist())
            return
        if self.holding:
            self.get_logger().info("resuming")
            self.holding = ""
        self.action = int(self.policy[self.latest[1]])
        v, w = self.actions.command(self.action)
        v = float(np.clip(v, -self.max_v, self.max_v))
        w = float(np.clip(w, -self.max_w, self.max_w))
        self.cmd_pub.publish(c.twist_msg(v, w))

    # -- reporting -------------------------------------------------------------------------------
    def counts(self) -> str:
        z = self.zeros
        bad = "".join(f", {n} {what}" for n, what in ((self.nan_cycles, "with NaN"),
                                                      (self.stale_cycles, "stale on arrival")) if n)
        return (f"{self.sent} commands ({z['watchdog']} watchdog + {z['bumper']} bumper zero), "
                f"{self.cycles.complete} cycles{bad}, {self.cycles.dropped} incomplete")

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

    def diagnose(self) -> diag.Report:
        """WARN while holding (zero Twist) and on incomplete/NaN/stale cycles in the window; ERROR when no
        complete sonar cycle came for 10 s (the robot is held, the sensor path is broken)."""
        a, w, z = self.cycles, self._window, self.zeros
        r = diag.Report(values={"commands": self.sent, "zero_watchdog": z["watchdog"], "zero_bumper": z["bumper"],
                                "cycles": a.complete, "incomplete": a.dropped, "nan_cycles": self.nan_cycles,
                                "stale_cycles": self.stale_cycles, "holding": bool(self.holding),
                                "bumper_pressed": self.pressed})
        if self.latest is not None:
            r.values["state"] = self.latest[1]
        if self.action is not None and not self.holding:
            r.values["action"] = self.action
        if self.holding:
            r.values["reason"] = self.holding
            r.worse(diag.WARN, f"holding: {self.holding}")
        for key, n, what in (("incomplete", a.dropped, "incomplete sonar cycles"),
                             ("nan", self.nan_cycles, "cycles with NaN readings"),
                             ("stale", self.stale_cycles, "cycles stale on arrival")):
            d = int(w.delta(key, n))
            if d:
                r.worse(diag.WARN, f"{d} {what}")
        diag.stall(r, w.idle_s("cycles", a.complete), "complete sonar cycle", a.complete > 0)
        return r

    def close(self) -> None:
        print(f"[executor] {self.counts()}", flush=True)


def main(args=None) -> int:
    return c.spin_main(lambda: ExecutorNode(), args, prog="executor")


if __name__ == "__main__":
    sys.exit(main())
