"""``sim``: the core :class:`~rlga_ros.core.simulator.Simulator` behind ROS topics (the time source).

Every published cycle is 16 ``sonar`` Range messages + ``bumper`` + ``odom`` with one common stamp,
followed by ``/clock`` at that stamp: when a node's sim-time clock reaches a cycle's stamp, that
cycle's sensor messages have already been sent (a timer on sim time never fires before its data).
Cycle ``k`` (counting from 0 at start-up) has stamp ``k · control_period``: the start-up cycle has
stamp 0, and every step or teleport advances the clock by one control period, so every cycle has a
unique stamp.

- ``mode: lockstep`` — exactly one control period per received ``cmd_vel``; idle for
  ``republish_s`` wall seconds, the newest cycle is published again unchanged (same stamp), so a
  subscriber that joined late gets it and duplicates are recognised by the stamp.
- ``mode: realtime`` — one step with the last ``cmd_vel`` (zero if none) every control period of wall time.

``initialpose`` teleports (``Simulator.teleport``). Non-finite commands are rejected with a warning and
do not step. Start-up cycle in lock-step mode: computed on a second simulator with the same seed, and the
main simulator is reset only if the first command is a ``cmd_vel``; a learner's first teleport then hits a
fresh simulator exactly as in the headless :class:`~rlga_ros.core.env.ControlEnv` (no extra noise draws).
With ``resume:=DIR`` (lock-step) the simulator is instead the one of the learner's checkpointed run,
re-executed headless to the checkpoint, and its current cycle is published again with the stamp it had there.
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import LaserScan, Range

from ..core import cdr, contract, frames
from ..core.fields import param
from ..core.maps import Pose
from ..core.simulator import RobotConfig, SensorFrame, Simulator
from ..core.sonar import SonarConfig
from ..core.wire import yaw_to_quaternion
from . import diagnostics as diag
from . import markers as mk
from . import messages, parameters, spinning
from .sonar_scan import scan_msg

try:  # a real ROS install has tf2_msgs; the venv's wheels do not (the recorder writes TF into bags instead)
    from geometry_msgs.msg import TransformStamped
    from tf2_msgs.msg import TFMessage
except ImportError:  # pragma: no cover - depends on the installation
    TFMessage = None


@dataclass(frozen=True)
class SimParams:
    """Parameters of the ``sim`` node (plus ``robot.*`` and ``sonar.*`` from the core configs; the control
    period is ``robot.control_period``, as the learner's)."""

    map: str = param("training", "map to simulate: a name in config/maps or a path to a map file")
    seed: int = param(
        0,
        "seed of the sonar noise; `rlga launch learn` passes core.learning.seeds(run seed)[1] "
        "so the graph matches the headless run",
        0,
        2**63 - 1,
    )
    mode: str = param(
        "realtime",
        "realtime: step every control period of wall time with the last cmd_vel; "
        "lockstep: step exactly once per cmd_vel",
        choices=("realtime", "lockstep"),
    )
    start_index: int = param(0, "index of the map start pose used at start-up", 0, 10000)
    sonar_layout: str = param(
        "single_topic",
        "single_topic: all 16 transducers on `sonar`; "
        "per_topic: `sonar_00` .. `sonar_15`; scan: one LaserScan of "
        "16 ranges on `sonar_scan` (one message per ring)",
        choices=("single_topic", "per_topic", "scan"),
    )
    sensor_qos: str = param(
        "auto",
        "sensor QoS: auto (reliable in lockstep, sensor_data in realtime), sensor_data (best effort) or reliable",
        choices=("auto", "sensor_data", "reliable"),
    )
    republish_s: float = param(
        1.0, "lockstep: publish the newest cycle again after this many idle wall seconds (0 = never)", 0.0, 3600.0
    )
    wait_for_recorder: bool = param(
        False,
        "publish the start-up cycle (and, in real time, start ticking) only once a "
        "recorder (nodes/recorder_node.py) has matched every topic and this node's "
        "writers have matched the recorder's readers: `rlga launch ... --record` "
        "sets it, so the bag starts at cycle 0",
    )
    no_echo: str = param(
        "rep117",
        "range published when a transducer got no echo: rep117 (+inf, as REP 117 "
        "says) or max_range (what drivers that report max_range send; the old behaviour)",
        choices=("rep117", "max_range"),
    )
    frame_prefix: str = param(
        "auto",
        "prefix of every frame id: auto = the node's namespace (--ns robot1: "
        "robot1/base_link, robot1/sonar_00, ...), '' = none, or a name",
    )
    markers: bool = param(
        True,
        "publish `markers` (footprint, 16 sonar cones, action; every cycle) and the "
        "latched `map_markers` (walls) for RViz / Foxglove",
    )
    publish_tf: bool = param(
        True,
        "publish /tf (odom -> base_link per cycle) and /tf_static (base_link -> "
        "sonar_XX, bumper) when tf2_msgs is importable (a ROS install; not in the venv)",
    )
    resume: str = param(
        "",
        "lockstep: a learner's checkpoint directory: re-execute that run headless (verified "
        "against the checkpoint) and continue from its simulator - pose, physics, noise RNG, "
        "cycle count - so a resumed learner continues bit for bit ('' = a fresh start)",
    )


def _build(nested: dict):
    params = parameters.config_from_nested(SimParams, {k: v for k, v in nested.items() if k not in ("robot", "sonar")})
    robot = parameters.config_from_nested(RobotConfig, nested.get("robot", {}), "robot.")
    sonar = parameters.config_from_nested(SonarConfig, nested.get("sonar", {}), "sonar.")
    for where, obj in (("robot.", robot), ("sonar.", sonar)):
        try:
            obj.validate()
        except ValueError as e:
            raise parameters.ParamError(f"{where}{e}") from None
    if sonar.n_transducers != contract.N_SONARS:
        raise parameters.ParamError(
            f"sonar.n_transducers: the topic contract has {contract.N_SONARS} transducers, got {sonar.n_transducers}"
        )
    world = _world(params.map)
    if params.start_index >= len(world.starts):
        raise parameters.ParamError(
            f"parameter start_index: {params.start_index} outside the {len(world.starts)} "
            f"start poses of map {world.name!r}"
        )
    return params, robot, sonar, world


def _world(name: str):
    """The map: the same check at start-up and on every runtime change (cached while the file is unchanged)."""
    return parameters.load_map_param(name, "map")


class SimNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("sim", **kwargs)
        parameters.refuse_moved(self)
        specs = (
            parameters.declare_config(self, SimParams(), runtime=())
            + parameters.declare_config(self, RobotConfig(), "robot.", runtime=())
            + parameters.declare_config(self, SonarConfig(), "sonar.", runtime=())
        )
        self.p, robot, sonar, world = parameters.read_config(self, specs, _build)
        parameters.install_validator(
            self,
            specs,
            _build,
            lambda _cfg: self.get_logger().warn("sim parameters changed: they take effect when the node restarts"),
        )
        self.world, self.robot_cfg, self.sonar_cfg = world, robot, sonar
        self.start = world.starts[self.p.start_index]
        self.sim = Simulator(world, robot, sonar, seed=self.p.seed)
        self.period_ns = int(round(self.robot_cfg.control_period * 1e9))
        self.lockstep = self.p.mode == "lockstep"
        self.k = 0
        self._resumed_frame = self._resume() if self.p.resume else None
        self.steps = self.teleports = self.rejected = 0
        self._needs_reset = False
        self._cmd = (0.0, 0.0)
        self._last: list = []
        self._last_pub = time.monotonic()

        sq = messages.sensor_qos(self.p.sensor_qos, self.p.mode)
        cq = messages.command_qos(self.p.mode)
        pre = messages.frame_prefix(self, self.p.frame_prefix)
        self.frames = {f: frames.prefixed(f, pre) for f in (frames.ODOM, frames.BASE, frames.BUMPER)}
        self.frame_ids = [frames.prefixed(f, pre) for f in contract.sonar_frame_ids()]
        if self.p.sonar_layout == "scan":
            self.scan_pub = self.create_publisher(LaserScan, contract.scan_topic(), sq)
            self.sonar_pubs = [self.scan_pub]
        else:
            self.scan_pub = None
            topics = contract.sonar_topics(self.p.sonar_layout)
            pubs = {t: self.create_publisher(Range, t, sq) for t in dict.fromkeys(topics)}
            self.sonar_pubs = [pubs[t] for t in topics]
        self.bumper_pub = self.create_publisher(Range, "bumper", sq)
        self.odom_pub = self.create_publisher(Odometry, "odom", sq)
        self.clock_pub = self.create_publisher(ClockMsg, "/clock", messages.command_qos(self.p.mode))
        self._cycle_messages()
        messages.subscribe_decoded(self, Twist, "cmd_vel", cdr.twist, self.on_cmd_vel, cq)  # bytes: core/cdr.py
        self.markers = None
        if self.p.markers:
            self.markers = mk.RobotMarkers(
                robot.radius,
                self.frame_ids,
                math.radians(sonar.field_of_view_deg),
                sonar.max_range,
                robot.control_period,
                base=self.frames[frames.BASE],
            )
            self.markers_pub = self.create_publisher(mk.MarkerArray, "markers", sq)
            self.map_markers_pub = self.create_publisher(mk.MarkerArray, "map_markers", messages.latched_qos())
            self.map_markers_pub.publish(mk.map_markers(world, odom=self.frames[frames.ODOM]))
        self.tf_pub = None
        if self.p.publish_tf and TFMessage is not None:
            self.tf_pub = self.create_publisher(TFMessage, "/tf", sq)
            static = self.create_publisher(TFMessage, "/tf_static", messages.latched_qos())
            static.publish(
                TFMessage(
                    transforms=[
                        _transform(m, 0)
                        for m in frames.static_mounts(
                            sonar, self.frame_ids, self.frames[frames.BASE], self.frames[frames.BUMPER]
                        )
                    ]
                )
            )
        self.create_subscription(PoseWithCovarianceStamped, "initialpose", self.on_initialpose, cq)

        self._window = diag.Window()
        self._tick_t = None
        self._tick_max = 0.0  # longest wall interval between real-time ticks since the last diagnostics
        self._frame = None
        self.diagnostics = diag.attach(self, self.diagnose, hardware_id=f"rlga_ros sim map {world.name}")
        self._recorder_matched = False
        if self.p.wait_for_recorder:  # rlga_ros.nodes.recorder_node: latched True once it has matched every topic
            messages.subscribe_recorder_matched(self, self._on_recorder)
            self._start_timer = self.create_timer(0.05, self._try_start, clock=Clock(clock_type=ClockType.STEADY_TIME))
        else:
            self._start()
        self.get_logger().info(
            f"map {world.name!r} ({world.source}), start {self.start}, mode {self.p.mode}, "
            f"period {self.robot_cfg.control_period} s, seed {self.p.seed}, sonar {self.p.sonar_layout}"
            f"{', waiting for the recorder' if self.p.wait_for_recorder else ''}"
        )
        self.announce_ready(self.p.mode)

    def _resume(self):
        """``resume:=DIR``: the simulator of the checkpointed run, re-executed headless to the checkpoint."""
        from ..core import checkpoint
        from ..core.learning import seeds

        try:
            r = checkpoint.resume(self.p.resume)
        except checkpoint.CheckpointError as e:
            raise parameters.ParamError(f"resume: {e}") from None
        cfg, commands = r.run.cfg, r.doc["commands"]
        wrong = [
            name
            for name, mine, theirs in (
                ("map", self.world.name, r.run.world.name),
                ("seed", self.p.seed, seeds(r.run.seed)[1]),
                ("mode", self.p.mode, "lockstep"),
                ("robot.*", self.robot_cfg, cfg.robot),
                ("sonar.*", self.sonar_cfg, cfg.sonar),
            )
            if mine != theirs
        ]
        if wrong:
            raise parameters.ParamError(
                f"resume: parameters {', '.join(wrong)} differ from the run checkpointed in "
                f"{self.p.resume} (it needs map:={r.run.world.name} seed:={seeds(r.run.seed)[1]} "
                f"mode:=lockstep and its robot/sonar parameters)"
            )
        self.sim = r.env.sim
        self.k = commands  # the checkpointed graph had published cycles 0..commands
        self.get_logger().info(
            f"resumed the simulator of {self.p.resume} at command {commands} "
            f"(re-executed in {r.replay_seconds:.1f} s wall, {r.replay_cpu_seconds:.1f} s CPU)"
        )
        return r.env.last_frame

    def _start(self) -> None:
        """Publish the start-up cycle and, in real time, start the control-period timer."""
        if self._resumed_frame is not None:  # lock-step resume: the current cycle again
            self.publish(self._resumed_frame)
            if self.p.republish_s > 0:
                self.create_timer(
                    min(self.p.republish_s, 0.5), self.on_idle, clock=Clock(clock_type=ClockType.STEADY_TIME)
                )
            return
        if self.lockstep:
            preview = Simulator(self.world, self.robot_cfg, self.sonar_cfg, seed=self.p.seed)
            self.publish(preview.reset(self.start))
            self._needs_reset = True
            if self.p.republish_s > 0:
                self.create_timer(
                    min(self.p.republish_s, 0.5), self.on_idle, clock=Clock(clock_type=ClockType.STEADY_TIME)
                )
        else:
            self.publish(self.sim.reset(self.start))
            self.create_timer(
                self.robot_cfg.control_period, self.on_tick, clock=Clock(clock_type=ClockType.STEADY_TIME)
            )

    def _on_recorder(self, matched: bool) -> None:
        self._recorder_matched = matched

    def _recorder_reads(self, pub) -> bool:
        """The recorder's reader of ``pub``'s topic is discovered, and every discovered reader is matched
        by ``pub`` (the recorder seeing this publisher does not mean this writer has matched it yet)."""
        infos = self.get_subscriptions_info_by_topic(pub.topic_name)
        return any(i.node_name == contract.RECORDER_NODE for i in infos) and pub.get_subscription_count() >= len(infos)

    def _try_start(self) -> None:
        pubs = {*self.sonar_pubs, self.bumper_pub, self.odom_pub, self.clock_pub}
        if self.markers is not None:
            pubs.add(self.markers_pub)
        if self._recorder_matched and all(self._recorder_reads(p) for p in pubs):
            self._start_timer.cancel()
            self.get_logger().info("the recorder matched every topic: starting")
            self._start()

    # -- publishing ------------------------------------------------------------------------------
    def _cycle_messages(self) -> None:
        """The messages of a cycle, serialised once; every cycle only their stamp, readings, pose and
        twist are overwritten in the bytes (``core.cdr.Template``), which are published as they are.

        Why: building an Odometry, a LaserScan (or 16 Range), a bumper Range and a Clock, and rclpy
        converting and serialising them, cost more than the sim step (docs/TOPICS.md, "What a cycle
        costs"); subscribers receive the same fields either way (test_cdr, test_nodes_determinism)."""
        s, base = self.sonar_cfg, self.frames[frames.BASE]
        if self.scan_pub is not None:  # one LaserScan per ring (nodes/sonar_scan.py)
            scan = scan_msg(0, base, s.min_range, s.max_range, self.period_ns * 1e-9)
            scan.ranges = [0.0] * contract.N_SONARS
            self._sonar_t = [cdr.Template("laser_scan", serialize_message(scan))]
        else:
            ranges = messages.range_msgs(
                0, self.frame_ids, math.radians(s.field_of_view_deg), s.min_range, s.max_range, s.noise_sigma_m**2
            )
            self._sonar_t = [cdr.Template("range", serialize_message(m)) for m in ranges]
        self._bumper_t = cdr.Template(
            "range", serialize_message(messages.bumper_msg(0, False, self.frames[frames.BUMPER]))
        )
        odom = messages.odom_msg(0, Pose(0.0, 0.0, 0.0), 0.0, 0.0, self.frames[frames.ODOM], base)
        self._odom_t = cdr.Template("odometry", serialize_message(odom))
        self._clock_t = cdr.Template("clock", serialize_message(ClockMsg()))
        self._templates = [*self._sonar_t, self._bumper_t, self._odom_t, self._clock_t]

    def publish(self, frame: SensorFrame) -> None:
        self._frame = frame
        ns = self.k * self.period_ns
        self.k += 1
        s = self.sonar_cfg
        no_echo = math.inf if self.p.no_echo == "rep117" else None
        # the core clips to [min_range, max_range]; max_range = no echo (consumers map +inf back to it)
        values = [no_echo if no_echo is not None and r >= s.max_range else float(r) for r in frame.ranges]
        for t in self._templates:
            t.stamp(ns)
        if self.scan_pub is not None:
            self._sonar_t[0].floats("ranges", values)
        else:
            for t, v in zip(self._sonar_t, values):
                t.floats("range", (v,))
        self._bumper_t.floats("range", (-math.inf if frame.bumper else math.inf,))
        p, (v, w) = frame.pose, frame.velocity
        self._odom_t.floats("pose", (float(p.x), float(p.y), 0.0, *yaw_to_quaternion(float(p.theta))), "d")
        self._odom_t.floats("twist", (float(v), 0.0, 0.0, 0.0, 0.0, float(w)), "d")
        # /clock last: the cycle's data is out before sim time reaches its stamp
        self._last = [
            *zip(self.sonar_pubs, (t.bytes() for t in self._sonar_t)),
            (self.bumper_pub, self._bumper_t.bytes()),
            (self.odom_pub, self._odom_t.bytes()),
        ]
        if self.tf_pub is not None:
            p = frame.pose
            self._last.append(
                (
                    self.tf_pub,
                    TFMessage(
                        transforms=[
                            _transform(
                                frames.Mount(self.frames[frames.ODOM], self.frames[frames.BASE], p.x, p.y, p.theta), ns
                            )
                        ]
                    ),
                )
            )
        if self.markers is not None and self.markers_pub.get_subscription_count():  # no viewer, no cost
            markers = self.markers.update(messages.ns_stamp(ns), frame.ranges, *frame.velocity)
            self._last.append((self.markers_pub, markers))
        self._last.append((self.clock_pub, self._clock_t.bytes()))
        self._send()

    def _send(self) -> None:
        for pub, msg in self._last:
            pub.publish(msg)
        self._last_pub = time.monotonic()

    # -- inputs ----------------------------------------------------------------------------------
    def on_cmd_vel(self, msg) -> None:  # a Twist or its core.cdr view
        v, w = float(msg.linear.x), float(msg.angular.z)
        if not (math.isfinite(v) and math.isfinite(w)):
            self.rejected += 1
            self.get_logger().warn(f"rejected non-finite cmd_vel (v={v}, w={w}); not stepping")
            return
        if not self.lockstep:
            self._cmd = (v, w)
            return
        if self._needs_reset:
            self.sim.reset(self.start)
            self._needs_reset = False
        self.steps += 1
        self.publish(self.sim.step(v, w))

    def on_initialpose(self, msg: PoseWithCovarianceStamped) -> None:
        pose = contract.pose_of(msg.pose.pose)
        if not self.world.contains(pose.x, pose.y) or not math.isfinite(pose.theta):
            self.rejected += 1
            self.get_logger().warn(
                f"rejected initialpose ({pose.x:.6g}, {pose.y:.6g}, {pose.theta:.6g}): outside "
                f"the outer wall of map {self.world.name!r} or not finite; not teleporting"
            )
            return
        try:
            frame = self.sim.teleport(pose)
        except ValueError as e:
            self.rejected += 1
            self.get_logger().warn(f"rejected initialpose: {e}")
            return
        self._needs_reset = False
        self.teleports += 1
        self.publish(frame)

    def on_tick(self) -> None:
        t = time.monotonic()
        if self._tick_t is not None:
            self._tick_max = max(self._tick_max, t - self._tick_t)
        self._tick_t = t
        self.steps += 1
        self.publish(self.sim.step(*self._cmd))

    def on_idle(self) -> None:
        if self._last and time.monotonic() - self._last_pub >= self.p.republish_s:
            self._send()

    def diagnose(self) -> diag.Report:
        """WARN on rejected commands and (real time) on a control period overrun by > 50 % in the window."""
        r = diag.Report(
            values={
                "cycles": self.k,
                "steps": self.steps,
                "teleports": self.teleports,
                "rejected_commands": self.rejected,
                "control_period_s": self.robot_cfg.control_period,
            }
        )
        if self._frame is not None:
            p = self._frame.pose
            r.values.update(x=round(p.x, 4), y=round(p.y, 4), theta=round(p.theta, 4), bumper=bool(self._frame.bumper))
        if self.k == 0:
            r.message = "waiting for the recorder" if self.p.wait_for_recorder else "starting"
        d = int(self._window.delta("rejected", self.rejected))
        if d:
            r.worse(diag.WARN, f"{d} commands rejected (non-finite cmd_vel or bad initialpose)")
        if not self.lockstep and self._tick_max:
            r.values["max_tick_interval_s"] = round(self._tick_max, 4)
            if self._tick_max > 1.5 * self.robot_cfg.control_period:
                r.worse(
                    diag.WARN,
                    f"control period overrun: {self._tick_max * 1e3:.0f} ms between ticks "
                    f"(period {self.robot_cfg.control_period * 1e3:.0f} ms)",
                )
            self._tick_max = 0.0
        return r

    def close(self) -> None:
        print(
            f"[sim] published {self.k} cycles ({self.steps} steps, {self.teleports} teleports, "
            f"{self.rejected} rejected commands)",
            flush=True,
        )


def _transform(m: frames.Mount, ns: int):
    t = TransformStamped()
    t.header.stamp = messages.ns_stamp(ns)
    t.header.frame_id, t.child_frame_id = m.parent, m.child
    t.transform.translation.x, t.transform.translation.y = float(m.x), float(m.y)
    q = t.transform.rotation
    q.x, q.y, q.z, q.w = frames.yaw_quaternion(m.yaw)
    return t


def main(args=None) -> int:
    return spinning.spin_main(lambda: SimNode(), args, prog="sim")


if __name__ == "__main__":
    sys.exit(main())
