"""The executor: greedy commands from a saved policy, zero Twist on stale data or bumper contact,
driven by a driver-like fake (other topic names, per-transducer topics, std_msgs/Bool bumper)."""

from __future__ import annotations

import uuid

import pytest
import ros_helpers

pytest.importorskip("rclpy")


def test_executor_with_driver_like_fake(rclpy_context, run_node, policy_dir):
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Range
    from std_msgs.msg import Bool

    proc = run_node(
        ros_helpers.node_args(
            "executor",
            "-p",
            f"policy_dir:={policy_dir}",
            "-p",
            "sonar_layout:=per_topic",
            "-p",
            "sonar_topic:=/nomad/sonar",
            "-p",
            "sonar_frame_format:=nomad_sonar_%d",
            "-p",
            "bumper_topic:=/nomad/bumper_pressed",
            "-p",
            "bumper_type:=bool",
            "-p",
            "robot.control_period:=0.1",
            "-r",
            "cmd_vel:=/nomad/cmd_vel",
        )
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY executor", timeout=30), proc.read_log()
    node = Node("fake_nomad_" + uuid.uuid4().hex[:6], context=rclpy_context)
    sonar = [node.create_publisher(Range, f"/nomad/sonar_{i:02d}", qos_profile_sensor_data) for i in range(16)]
    bumper = node.create_publisher(Bool, "/nomad/bumper_pressed", 10)
    cmds = []
    node.create_subscription(Twist, "/nomad/cmd_vel", cmds.append, 10)
    state = {"sonar": True, "pressed": False}

    def tick():
        if state["sonar"]:
            stamp = node.get_clock().now().to_msg()
            for i, pub in enumerate(sonar):
                m = Range()
                m.header.stamp, m.header.frame_id = stamp, f"nomad_sonar_{i}"
                m.min_range, m.max_range = 0.15, 6.5
                m.range = float("inf") if i in (4, 5, 6) else 0.5  # REP 117 +inf: nothing detected
                pub.publish(m)
        bumper.publish(Bool(data=state["pressed"]))

    node.create_timer(0.05, tick)
    moving = lambda: cmds and cmds[-1].linear.x > 0.0  # noqa: E731
    stopped = lambda: len(cmds) >= 2 and cmds[-1].linear.x == cmds[-2].linear.x == 0.0 and cmds[-1].angular.z == 0.0  # noqa: E731
    try:
        assert ros_helpers.spin_until(node, moving, 15), (cmds[-3:], proc.read_log())
        state["pressed"] = True
        assert ros_helpers.spin_until(node, stopped, 5), proc.read_log()
        state["pressed"] = False
        cmds.clear()
        assert ros_helpers.spin_until(node, moving, 5), proc.read_log()
        state["sonar"] = False  # the driver stops publishing: data goes stale
        cmds.clear()
        assert ros_helpers.spin_until(node, stopped, 5), proc.read_log()
    finally:
        node.destroy_node()
    log = proc.read_log()
    assert "bumper pressed" in log and "sonar data stale: no complete cycle for" in log, log


def test_executor_commands_on_each_complete_cycle(rclpy_context, run_node, policy_dir):
    """Event-driven: a command as soon as the 16 ranges and the bumper of one stamp are in, long before
    the (5 s) watchdog period; a pressed bumper in the cycle gives a zero Twist; a status line is logged."""
    import re

    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from sensor_msgs.msg import Range

    from rlga_ros.core import contract
    from rlga_ros.nodes import messages

    proc = run_node(
        ros_helpers.node_args(
            "executor",
            "-p",
            f"policy_dir:={policy_dir}",
            "-p",
            "robot.control_period:=5.0",
            "-p",
            "report_every_s:=0.5",
        )
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY executor", timeout=30), proc.read_log()
    node = Node("fake_sim_" + uuid.uuid4().hex[:6], context=rclpy_context)
    qos = messages.sensor_qos("reliable", "lockstep")
    sonar = node.create_publisher(Range, "sonar", qos)
    bumper = node.create_publisher(Range, "bumper", qos)
    cmds = []
    node.create_subscription(Twist, "cmd_vel", cmds.append, 10)

    def ranges(ns):
        for m in messages.range_msgs(ns, contract.sonar_frame_ids(), 0.4, 0.15, 6.5):
            m.range = 0.5
            sonar.publish(m)

    now = lambda: node.get_clock().now().nanoseconds  # noqa: E731
    try:

        def cycle_answered():
            ns = now()
            ranges(ns)
            bumper.publish(messages.bumper_msg(ns, False))
            # a drive command: the watchdog's "no cycle yet" zero Twists come before any sonar arrived
            return ros_helpers.spin_until(node, lambda: any(m.linear.x > 0 for m in cmds), 0.2)

        assert ros_helpers.spin_until(node, cycle_answered, 15), proc.read_log()  # discovery
        cmds.clear()
        ns = now()
        ranges(ns)
        assert not ros_helpers.spin_until(node, lambda: bool(cmds), 0.5), cmds  # bumper of the cycle missing
        bumper.publish(messages.bumper_msg(ns, False))
        assert ros_helpers.spin_until(node, lambda: bool(cmds), 1.0), proc.read_log()
        assert cmds[-1].linear.x > 0.0, cmds[-1]
        cmds.clear()
        ns = now()
        ranges(ns)
        bumper.publish(messages.bumper_msg(ns, True))
        assert ros_helpers.spin_until(node, lambda: bool(cmds), 1.0), proc.read_log()
        assert cmds[-1].linear.x == cmds[-1].angular.z == 0.0, cmds[-1]
        assert ros_helpers.wait_for_log(proc, "bumper zero), ", timeout=3), proc.read_log()
        ros_helpers.spin_until(node, lambda: False, 0.7)  # one more status line
    finally:
        node.destroy_node()
    log = proc.read_log()
    assert re.search(
        r"\[executor\]: \d+ commands \(\d+ watchdog \+ [1-9]\d* bumper zero\), \d+ cycles, 0 incomplete; "
        r"holding: bumper pressed",
        log,
    ), log
    assert re.search(
        r"\[executor\]: \d+ commands \(\d+ watchdog \+ 0 bumper zero\), \d+ cycles, 0 incomplete; "
        r"state \d+ -> action \d+",
        log,
    ), log
