"""The sim node: one well-formed cycle per command in lock-step mode (16 Range + bumper + odom + clock)."""

from __future__ import annotations

import math
import uuid

import pytest
import ros_helpers

pytest.importorskip("rclpy")

PERIOD_NS = 300_000_000
WAIT = ros_helpers.HANG_S  # for what must happen: a hang guard, not a speed check


def _graph(rclpy_context):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import Range

    from rlga_ros.nodes.messages import command_qos, sensor_qos

    node = Node("sim_probe_" + uuid.uuid4().hex[:6], context=rclpy_context)
    got = {"sonar": [], "bumper": [], "odom": [], "clock": []}
    q = sensor_qos("reliable", "lockstep")
    node.create_subscription(Range, "sonar", got["sonar"].append, q)
    node.create_subscription(Range, "bumper", got["bumper"].append, q)
    node.create_subscription(Odometry, "odom", got["odom"].append, q)
    node.create_subscription(Clock, "/clock", got["clock"].append, command_qos("lockstep"))
    pub = node.create_publisher(Twist, "cmd_vel", command_qos("lockstep"))
    return node, got, pub


def _stamp(msg):
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def test_lockstep_cycle_per_command(rclpy_context, run_node):
    from geometry_msgs.msg import Twist

    proc = run_node(ros_helpers.node_args("sim", "-p", "mode:=lockstep", "-p", "republish_s:=0.5"))
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", timeout=WAIT), proc.read_log()
    node, got, pub = _graph(rclpy_context)
    try:
        # the start-up cycle (stamp 0) comes again while the sim is idle
        assert ros_helpers.spin_until(node, lambda: len(got["sonar"]) >= 16 and got["odom"], WAIT), proc.read_log()
        assert _stamp(got["odom"][0]) == 0
        assert ros_helpers.spin_until(node, lambda: pub.get_subscription_count() > 0, WAIT)
        for k in range(1, 4):
            for v in got.values():
                v.clear()
            cmd = Twist()
            cmd.linear.x, cmd.angular.z = 0.1524, 0.3
            pub.publish(cmd)
            want = k * PERIOD_NS

            def this_cycle(topic, stamp=_stamp):
                return [m for m in got[topic] if stamp(m) == want]

            def clock_ns(m):
                return m.clock.sec * 10**9 + m.clock.nanosec

            assert ros_helpers.spin_until(
                node,
                lambda: (
                    len(this_cycle("sonar")) >= 16
                    and this_cycle("odom")
                    and this_cycle("bumper")
                    and this_cycle("clock", clock_ns)
                ),
                WAIT,
            ), proc.read_log()
            ros_helpers.spin_until(node, lambda: False, 0.1)  # a "nothing newer" window: short only lets one slip by
            # the clock advanced exactly one period: nothing newer, and nothing older than the cycle before,
            # whose idle republish (republish_s) may still be in flight when the command goes out
            stamps = {_stamp(m) for t in ("sonar", "odom", "bumper") for m in got[t]}
            stamps |= {clock_ns(m) for m in got["clock"]}
            assert stamps <= {want - PERIOD_NS, want}, stamps
            sonar = this_cycle("sonar")[:16]  # (a republish of this cycle, if the test was slow, repeats it)
            assert [m.header.frame_id for m in sonar] == [f"sonar_{i:02d}" for i in range(16)]
            for m in sonar:
                assert m.radiation_type == m.ULTRASOUND
                assert m.min_range == pytest.approx(0.15) and m.max_range == pytest.approx(6.5)
                assert m.field_of_view == pytest.approx(math.radians(25.0))
                assert m.min_range <= m.range < m.max_range or m.range == math.inf  # REP 117: +inf = no echo
            b = this_cycle("bumper")[0]
            assert b.header.frame_id == "bumper" and b.min_range == b.max_range == 0.0 and math.isinf(b.range)
            o = this_cycle("odom")[0]
            assert o.header.frame_id == "odom" and o.child_frame_id == "base_link"
            assert o.twist.twist.linear.x == pytest.approx(0.1524)
        # a non-finite command is rejected and does not step
        for v in got.values():
            v.clear()
        bad = Twist()
        bad.linear.x = float("nan")
        pub.publish(bad)
        assert ros_helpers.wait_for_log(proc, "rejected non-finite cmd_vel", timeout=WAIT), proc.read_log()
        ros_helpers.spin_until(node, lambda: False, 1.2)  # two idle republishes, none of them a new cycle
        assert all(_stamp(m) == 3 * PERIOD_NS for m in got["odom"]), [_stamp(m) for m in got["odom"]]
    finally:
        node.destroy_node()


@pytest.mark.parametrize("no_echo", ["rep117", "max_range"])
def test_no_echo_is_inf_by_rep117_or_max_range_on_request(rclpy_context, run_node, no_echo):
    """With a 1 m sonar most transducers get no echo: published as +inf (REP 117) or, with
    no_echo:=max_range, as max_range (what such drivers send); the consumers read both as max_range."""

    from rlga_ros.core import contract

    proc = run_node(
        ros_helpers.node_args(
            "sim",
            "-p",
            "mode:=lockstep",
            "-p",
            "republish_s:=0.3",
            "-p",
            "sonar.max_range:=1.0",
            "-p",
            f"no_echo:={no_echo}",
        )
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", timeout=WAIT), proc.read_log()
    node, got, _pub = _graph(rclpy_context)
    try:
        assert ros_helpers.spin_until(node, lambda: len(got["sonar"]) >= 16, WAIT), proc.read_log()
        ranges = [m.range for m in got["sonar"][:16]]
        far = [r for r in ranges if not r < 1.0]
        assert len(far) >= 4, ranges
        assert all(r == (math.inf if no_echo == "rep117" else 1.0) for r in far), ranges
        assert all(contract.reading(m) == (1.0 if not m.range < 1.0 else m.range) for m in got["sonar"][:16])
    finally:
        node.destroy_node()
