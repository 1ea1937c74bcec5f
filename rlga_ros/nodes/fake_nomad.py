"""A fake Nomad200 driver for tests and ``rlga bench-graph`` (a real process over real DDS): realistic sonar
timing, driven by the core simulator.

    python -m rlga_ros.nodes.fake_nomad [--map test] [--period 0.3] [--jitter-ms 1.5] [--drop 0.005] [--seed 1]

Why: a real driver stamps each transducer when it fires (sensor_msgs/Range: "the time the ranger returned
the distance reading"), so the 16 readings of a ring never share a stamp. This fake does what such a
driver does, driven by the core simulator so that the robot really moves under the executor's commands:

- every ``--period`` (steady wall clock) it steps the core :class:`Simulator` with the newest
  ``/nomad/cmd_vel`` (zero if none came for two periods, as a driver's command time-out), publishes
  ``/nomad/odom`` (``nav_msgs/Odometry``, twist = the command driven) and ``/nomad/bumper``
  (``std_msgs/Bool``), then fires the ring: transducer i
  on ``/nomad/sonar_%02d`` (``sensor_msgs/Range``, frame ``sonar_%02d``) ``--spacing-ms`` (4) after
  transducer i-1, each stamped with its own firing time ± ``--jitter-ms``, an occasional neighbour pair
  published out of order (``--swap``), each message dropped with probability ``--drop``. Stamps are the
  system clock (as a driver on the robot's PC).
- faults on ``/fake_nomad/fault`` (``std_msgs/String``, reliable, transient local): ``dropout S`` (no
  sonar for S s, odometry and bumper go on), ``future S`` (the next ring stamped S s ahead), ``restart``
  (stamps start again from 0, as a restarted driver with its own clock), ``bumper S`` (bumper pressed for
  S s).
- stdout: ``FAKE_NOMAD_READY`` once publishing; ``FAKE_NOMAD_FAULT <name> <monotonic s>`` when a fault
  begins; ``FAKE_NOMAD_STATS {json}`` every 2 s and at exit (rings, rings driven = rings followed by a
  non-zero command before the next ring, readings dropped, commands received, distance driven).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from sensor_msgs.msg import Range
from std_msgs.msg import Bool, String

from ..core.maps import load_map
from ..core.simulator import RobotConfig, Simulator
from ..core.wire import yaw_to_quaternion

FAULT_TOPIC = "/fake_nomad/fault"
# Reliable and transient-local on both ends: a volatile reader drops what a writer sent before the reader
# matched it, even when the writer already counts the reader as matched (discovery is not symmetric), and a
# lost fault fails the test that sent it. Transient-local makes the driver receive it on matching.
FAULT_QOS = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def _stamp(msg, ns: int) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(int(ns), 1_000_000_000)


class FakeNomad(Node):
    def __init__(self, a: argparse.Namespace):
        super().__init__("fake_nomad")
        self.a = a
        self.rng = np.random.default_rng(a.seed)
        world = load_map(a.map)
        self.sim = Simulator(world, seed=a.seed)
        self.frame = self.sim.reset(world.starts[a.start])
        self.sonar = [
            self.create_publisher(Range, f"{a.prefix}/sonar_{i:02d}", qos_profile_sensor_data) for i in range(16)
        ]
        self.bumper = self.create_publisher(Bool, f"{a.prefix}/bumper", qos_profile_sensor_data)
        self.odom = self.create_publisher(Odometry, f"{a.prefix}/odom", qos_profile_sensor_data)
        self.create_subscription(Twist, f"{a.prefix}/cmd_vel", self.on_cmd, 10)
        self.create_subscription(String, FAULT_TOPIC, self.on_fault, FAULT_QOS)
        self.cmd = (0.0, 0.0)
        self.cmd_t = -math.inf
        self.offset_ns = 0  # added to the system clock: 'restart' makes stamps start again
        self.future_ns = 0  # added to the next ring only
        self.dropout_until = self.bumper_until = -math.inf
        self.driven = False  # a non-zero command arrived since the last ring
        self.stats = {
            "rings": 0,
            "rings_driven": 0,
            "rings_complete": 0,
            "rings_muted": 0,
            "readings_dropped": 0,
            "commands": 0,
            "nonzero_commands": 0,
            "distance_m": 0.0,
            "bumps": 0,
        }
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(a.period, self.tick, clock=steady)
        self.create_timer(2.0, self.print_stats, clock=steady)
        self.templates = []
        for i in range(16):
            m = Range()
            m.header.frame_id = f"sonar_{i:02d}"
            m.radiation_type = Range.ULTRASOUND
            m.field_of_view = float(np.deg2rad(25.0))
            m.min_range, m.max_range = 0.15, 6.5
            self.templates.append(m)
        print("FAKE_NOMAD_READY", flush=True)

    def now_ns(self) -> int:
        return time.time_ns() + self.offset_ns

    def on_cmd(self, msg: Twist) -> None:
        self.cmd = (float(msg.linear.x), float(msg.angular.z))
        self.cmd_t = time.monotonic()
        self.stats["commands"] += 1
        if self.cmd != (0.0, 0.0):
            self.stats["nonzero_commands"] += 1
            self.driven = True

    def on_fault(self, msg: String) -> None:
        name, _, arg = msg.data.partition(" ")
        now = time.monotonic()
        if name == "dropout":
            self.dropout_until = now + float(arg)
        elif name == "future":
            self.future_ns = int(float(arg) * 1e9)
        elif name == "restart":
            self.offset_ns = -time.time_ns() + 1_000_000  # stamps from ~0 again
        elif name == "bumper":
            self.bumper_until = now + float(arg)
        else:
            self.get_logger().error(f"unknown fault {msg.data!r}")
            return
        print(f"FAKE_NOMAD_FAULT {name} {now:.6f}", flush=True)

    def tick(self) -> None:
        a = self.a
        now = time.monotonic()
        v, w = self.cmd if now - self.cmd_t < 2 * a.period else (0.0, 0.0)
        self.stats["rings_driven"] += int(self.driven)  # the previous ring got a non-zero command
        self.driven = False
        before = self.sim.pose
        self.frame = self.sim.step(v, w)
        p = self.sim.pose
        self.stats["distance_m"] += math.hypot(p.x - before.x, p.y - before.y)
        self.stats["bumps"] += int(self.frame.bumper)
        o = Odometry()
        _stamp(o, self.now_ns())
        o.header.frame_id, o.child_frame_id = "odom", "base_link"
        o.pose.pose.position.x, o.pose.pose.position.y = float(p.x), float(p.y)
        q = o.pose.pose.orientation
        q.x, q.y, q.z, q.w = yaw_to_quaternion(float(p.theta))
        o.twist.twist.linear.x, o.twist.twist.angular.z = float(self.frame.velocity[0]), float(self.frame.velocity[1])
        self.odom.publish(o)
        self.bumper.publish(Bool(data=bool(self.frame.bumper) or now < self.bumper_until))
        self.stats["rings"] += 1
        if now < self.dropout_until:
            self.stats["rings_muted"] += 1
        else:
            self.fire_ring()

    def fire_ring(self) -> None:
        a = self.a
        order = list(range(16))
        for k in range(15):
            if self.rng.random() < a.swap:
                order[k], order[k + 1] = order[k + 1], order[k]
        future, self.future_ns = self.future_ns, 0
        t0 = time.monotonic()
        dropped = 0
        for n, i in enumerate(order):
            delay = t0 + n * a.spacing_ms * 1e-3 - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            if self.rng.random() < a.drop:
                dropped += 1
                continue
            m = self.templates[i]
            jitter = int(self.rng.uniform(-a.jitter_ms, a.jitter_ms) * 1e6)
            _stamp(m, self.now_ns() + future + jitter)
            m.range = float(self.frame.ranges[i])
            self.sonar[i].publish(m)
        self.stats["readings_dropped"] += dropped
        self.stats["rings_complete"] += int(dropped == 0)

    def print_stats(self) -> None:
        print("FAKE_NOMAD_STATS " + json.dumps(self.stats), flush=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--map", default="test")
    ap.add_argument("--start", type=int, default=0, help="start pose index in the map")
    ap.add_argument(
        "--period",
        type=float,
        default=RobotConfig.control_period,
        help="ring period [s] (steady wall clock; the simulated robot keeps RobotConfig's)",
    )
    ap.add_argument("--spacing-ms", type=float, default=4.0, help="time between transducers [ms]")
    ap.add_argument("--jitter-ms", type=float, default=1.5, help="± stamp jitter per reading [ms]")
    ap.add_argument("--swap", type=float, default=0.02, help="probability that a neighbour pair is published swapped")
    ap.add_argument("--drop", type=float, default=0.005, help="probability that a reading is dropped")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--prefix", default="/nomad", help="topic prefix")
    args, ros_args = ap.parse_known_args(argv)
    from rclpy.signals import SignalHandlerOptions

    rclpy.init(args=ros_args, signal_handler_options=SignalHandlerOptions.NO)  # SIGINT: KeyboardInterrupt
    node = FakeNomad(args)
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.print_stats()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
