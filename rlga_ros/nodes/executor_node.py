"""``executor``: drive a robot greedily with a saved policy (``core.artifacts.load``: policy + ``som.npz``).

The executor encodes the sonar readings itself (core :class:`~rlga_ros.core.som.StateEncoder`), so it
needs no encoder node and runs against a real Nomad driver with remapping and parameters alone:
per-transducer topics or one topic with frame ids, a ``sensor_msgs/Range`` (REP 117) or
``std_msgs/Bool`` bumper, best-effort or reliable sensor QoS.

- ``mode: realtime`` — a timer on the node clock (sim time with ``use_sim_time``) publishes every
  ``control_period``: the greedy action of the newest complete sonar cycle, clamped to
  ``max_linear_speed``/``max_angular_speed``. **Watchdog:** if that cycle is older than
  ``stale_after_s`` (0 = 1.5 control periods: one period plus jitter) or there is none, or the bumper is
  pressed, it publishes a zero Twist and holds.
- ``mode: lockstep`` — one command per new complete cycle (the lock-step sim steps once per command);
  zero while the bumper is pressed.
"""
from __future__ import annotations

import sys
from dataclasses import dataclass

import numpy as np
from geometry_msgs.msg import Twist
from sensor_msgs.msg import Range
from std_msgs.msg import Bool

from ..core import artifacts
from ..core.actions import ActionSet
from ..core.config import param
from ..core.som import SomFileError, StateEncoder
from . import common as c
from .encoder_node import frame_index, subscribe_sonars


@dataclass(frozen=True)
class ExecutorParams:
    policy_dir: str = param("", "artefact directory written by a learner (policy.npz, meta.json, som.npz)")
    mode: str = param("realtime", "realtime: publish on a timer with a watchdog; lockstep: one command per cycle",
                      choices=("realtime", "lockstep"))
    control_period: float = param(0.3, "command period [s] (node clock)", 0.0, 60.0, lo_open=True)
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
    sensor_qos: str = param("auto", "auto (reliable in lockstep, sensor_data in realtime), sensor_data or reliable",
                            choices=("auto", "sensor_data", "reliable"))
    max_linear_speed: float = param(0.3, "clamp |linear.x| [m/s]", 0.0, 10.0)
    max_angular_speed: float = param(0.8, "clamp |angular.z| [rad/s]", 0.0, 10.0)


class ExecutorNode(c.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("executor", **kwargs)
        specs = c.declare_config(self, ExecutorParams())
        build = lambda d: c.config_from_nested(ExecutorParams, d)  # noqa: E731
        self.p = c.read_config(self, specs, build)
        frame_index(self.p)
        c.install_validator(self, specs, build, self._apply)
        if not self.p.policy_dir:
            raise c.ParamError("parameter policy_dir: required (an artefact directory from a learner)")
        try:
            self.art = artifacts.load(self.p.policy_dir)
            self.encoder = StateEncoder.load(self.art.som_path)
            acts = self.art.meta["actions"]
            self.actions = ActionSet(tuple(acts["angular_speeds"]), acts["linear_speed"])
        except (artifacts.ArtifactError, SomFileError, OSError, KeyError, ValueError) as e:
            raise c.ParamError(f"parameter policy_dir: {e}") from None
        if self.encoder.n_states != self.art.q.shape[0]:
            raise c.ParamError(f"parameter policy_dir: som.npz has {self.encoder.n_states} states, the policy "
                               f"{self.art.q.shape[0]}")
        self.policy = np.asarray(self.art.policy, dtype=np.int64)
        self.lockstep = self.p.mode == "lockstep"
        self.cycles = c.CycleAssembler()
        self.latest: tuple[int, int] | None = None      # (stamp ns, state)
        self.pressed = False
        self.holding = ""
        self.sent = self.zeros = 0
        qs = c.sensor_qos(self.p.sensor_qos, self.p.mode)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", c.command_qos(self.p.mode))
        subscribe_sonars(self, self.p, qs, self.on_reading)
        if self.p.bumper_type == "bool":
            self.create_subscription(Bool, self.p.bumper_topic, self.on_bumper, qs)
        else:
            self.create_subscription(Range, self.p.bumper_topic, self.on_bumper, qs)
        self._apply(self.p)
        if not self.lockstep:
            self.create_timer(self.p.control_period, self.on_tick)
        self.get_logger().info(f"policy {self.p.policy_dir} ({self.art.meta.get('algo')}, "
                               f"{len(self.policy)} states), mode {self.p.mode}, sonar {self.p.sonar_layout} "
                               f"on {self.p.sonar_topic!r}, bumper {self.p.bumper_type} on {self.p.bumper_topic!r}")
        self.announce_ready(self.p.mode)

    def _apply(self, p: ExecutorParams) -> None:
        """Runtime-changeable: speed limits and the stale time (the rest needs a restart)."""
        self.max_v, self.max_w = p.max_linear_speed, p.max_angular_speed
        self.stale_ns = int(round((p.stale_after_s or 1.5 * p.control_period) * 1e9))

    def on_reading(self, msg: Range, index: int) -> None:
        cyc = self.cycles.add_range(c.stamp_ns(msg.header.stamp), index, c.reading(msg))
        if cyc is None:
            return
        if np.isnan(cyc.ranges).any():
            self.get_logger().warn(f"dropped cycle at {cyc.ns * 1e-9:.3f} s: NaN readings")
            return
        self.latest = (cyc.ns, self.encoder.encode(cyc.ranges))
        if self.lockstep:
            self.command()

    def on_bumper(self, msg) -> None:
        self.pressed = c.bumper_pressed(msg)

    def on_tick(self) -> None:
        self.command()

    def command(self) -> None:
        why = ""
        if self.latest is None:
            why = "no complete sonar cycle yet"
        elif self.pressed:
            why = "bumper pressed"
        elif not self.lockstep and self.get_clock().now().nanoseconds - self.latest[0] > self.stale_ns:
            why = "sonar data stale"
        if why:
            if why != self.holding:
                self.get_logger().warn(f"holding (zero Twist): {why}")
            self.holding = why
            self.zeros += 1
            self.cmd_pub.publish(Twist())
            return
        if self.holding:
            self.get_logger().info("resuming")
            self.holding = ""
        v, w = self.actions.command(int(self.policy[self.latest[1]]))
        v = float(np.clip(v, -self.max_v, self.max_v))
        w = float(np.clip(w, -self.max_w, self.max_w))
        self.sent += 1
        self.cmd_pub.publish(c.twist_msg(v, w))

    def close(self) -> None:
        print(f"[executor] {self.sent} commands, {self.zeros} zero (hold); {self.cycles.complete} cycles, "
              f"{self.cycles.dropped} incomplete dropped", flush=True)


def main(args=None) -> int:
    return c.spin_main(lambda: ExecutorNode(), args, prog="executor")


if __name__ == "__main__":
    sys.exit(main())
