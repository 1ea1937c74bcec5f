"""The rclpy side of ``rlga bench-graph``: probe nodes that time what the graph publishes.

Why apart from :mod:`rlga_ros.bench_graph`: that module starts graphs and computes figures without ROS;
every rclpy object of the benchmark is here, under ``nodes/`` with the other rclpy modules.
"""

from __future__ import annotations

import os
import time

import rclpy
from geometry_msgs.msg import Twist
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Range
from std_msgs.msg import String

from ..core import contract
from . import fake_nomad, messages, spinning


def init(domain_id: int) -> None:
    """rclpy for the probes of this process, on ``domain_id``."""
    rclpy.init(domain_id=domain_id)


def shutdown() -> None:
    rclpy.try_shutdown()


class Probe:
    """Receipt times of /clock stamps, completed sonar cycles and cmd_vel messages."""

    count = 0

    def __init__(self, mode: str, sonar: bool = True, cmd_vel: bool = True):
        Probe.count += 1
        self.node = Node(f"bench_probe_{os.getpid()}_{Probe.count}")
        self.clock: list[tuple[int, int]] = []  # (stamp ns, receipt ns), new stamps only
        self.cycles: list[tuple[int, int]] = []  # (stamp ns, receipt ns of the 16th Range)
        self.cmds: list[int] = []  # receipt ns
        self._seen: dict[int, set] = {}
        self._last_clock = -1
        self.node.create_subscription(Clock, "/clock", self.on_clock, messages.command_qos(mode))
        if sonar:
            self.node.create_subscription(Range, "sonar", self.on_range, messages.sensor_qos("auto", mode))
        if cmd_vel:
            self.node.create_subscription(Twist, "cmd_vel", self.on_cmd, messages.command_qos(mode))
        self.executor = spinning.make_executor()
        self.executor.add_node(self.node)

    def on_clock(self, msg) -> None:
        t = time.monotonic_ns()
        ns = contract.stamp_ns(msg.clock)
        if ns > self._last_clock:
            self._last_clock = ns
            self.clock.append((ns, t))

    def on_range(self, msg) -> None:
        t = time.monotonic_ns()
        ns = contract.stamp_ns(msg.header.stamp)
        seen = self._seen.setdefault(ns, set())
        if len(seen) == contract.N_SONARS:
            return  # a lock-step republish of a complete cycle
        seen.add(msg.header.frame_id)
        if len(seen) == contract.N_SONARS:
            self.cycles.append((ns, t))
            for old in [k for k in self._seen if k < ns - 10 * 10**9]:
                del self._seen[old]

    def on_cmd(self, _msg) -> None:
        self.cmds.append(time.monotonic_ns())

    def spin_until(self, done, children, timeout: float) -> None:
        deadline = time.monotonic() + timeout
        while not done() and time.monotonic() < deadline:
            dead = [ch for ch in children if ch.proc.poll() is not None]
            if dead:
                raise RuntimeError(f"{dead[0].name} exited with {dead[0].proc.returncode} during the measurement")
            self.executor.spin_once(timeout_sec=0.05)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()


class NomadProbe:
    """Receipt times of the fake Nomad driver's commands (non-zero or not) and sonar readings; publishes
    its faults (``/fake_nomad/fault``)."""

    def __init__(self):
        self.node = Node(f"bench_nomad_probe_{os.getpid()}")
        self.cmds: list[tuple[float, bool]] = []  # (monotonic, non-zero)
        self.sonar: list[float] = []
        self.node.create_subscription(
            Twist,
            "/nomad/cmd_vel",
            lambda m: self.cmds.append((time.monotonic(), m.linear.x != 0.0 or m.angular.z != 0.0)),
            50,
        )
        for i in range(contract.N_SONARS):
            self.node.create_subscription(
                Range, f"/nomad/sonar_{i:02d}", lambda _m: self.sonar.append(time.monotonic()), qos_profile_sensor_data
            )
        self.faults = self.node.create_publisher(String, fake_nomad.FAULT_TOPIC, fake_nomad.FAULT_QOS)
        self.executor = spinning.make_executor()
        self.executor.add_node(self.node)

    def fault(self, text: str) -> None:
        self.faults.publish(String(data=text))

    def spin_once(self, timeout: float) -> None:
        self.executor.spin_once(timeout_sec=timeout)

    def close(self) -> None:
        self.executor.remove_node(self.node)
        self.node.destroy_node()
