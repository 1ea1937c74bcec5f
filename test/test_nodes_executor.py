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
    wait = ros_helpers.HANG_S  # each step must happen; how soon is not checked (a loaded machine)
    try:
        assert ros_helpers.spin_until(node, moving, wait), (cmds[-3:], proc.read_log())
        state["pressed"] = True
        assert ros_helpers.spin_until(node, stopped, wait), proc.read_log()
        state["pressed"] = False
        cmds.clear()
        assert ros_helpers.spin_until(node, moving, wait), proc.read_log()
        state["sonar"] = False  # the driver stops publishing: data goes stale
        cmds.clear()
        assert ros_helpers.spin_until(node, stopped, wait), proc.read_log()
    finally:
        node.destroy_node()
    log = proc.read_log()
    assert "bumper pressed" in log and "sonar data stale: no complete cycle for" in log, log


# what the discovery's resent cycle may add to the executor's status line (duplicates of a completed stamp;
# a resend more than cycle.resync_s after the stamp is also warned as behind the node clock)
RESENT = r"(?:, \d+ late readings)?(?:, \d+ clock warnings)?"


def test_executor_commands_on_each_complete_cycle(rclpy_context, run_node, policy_dir):
    """Event-driven: a command as soon as the 16 ranges and the bumper of one stamp are in (not on the 5 s
    control period; the watchdog is kept out of the way); a pressed bumper in the cycle gives a zero Twist;
    status lines are logged."""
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
            "watchdog_s:=3600.0",  # no stale-data zero Twist however slowly the test runs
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
    sub = node.create_subscription(Twist, "cmd_vel", cmds.append, 10)

    def ranges(ns):
        for m in messages.range_msgs(ns, contract.sonar_frame_ids(), 0.4, 0.15, 6.5):
            m.range = 0.5
            sonar.publish(m)

    now = lambda: node.get_clock().now().nanoseconds  # noqa: E731
    wait = ros_helpers.HANG_S  # what must happen may take long on a loaded machine: only a hang fails
    status = lambda pattern: (
        lambda: re.search(r"\[executor\]: \d+ commands \(\d+ watchdog \+ " + pattern, proc.read_log())
    )  # noqa: E731
    try:
        # discovery: one cycle, sent again (the same stamp) until answered. Our writers count the executor's
        # readers as matched before those readers may know our writers (discovery is not symmetric) and drop
        # what came before; a resent stamp that already completed is a late duplicate, never a second
        # cycle, so exactly one answer comes and none is left in flight when the test counts commands
        matched = lambda: (
            sonar.get_subscription_count() and bumper.get_subscription_count() and sub.get_publisher_count()
        )  # noqa: E731
        assert ros_helpers.spin_until(node, matched, wait), proc.read_log()
        ns = now()

        def cycle_answered():
            ranges(ns)
            bumper.publish(messages.bumper_msg(ns, False))
            # a drive command: the watchdog's "no cycle yet" zero Twists come before any sonar arrived
            return ros_helpers.spin_until(node, lambda: any(m.linear.x > 0 for m in cmds), 0.5)

        assert ros_helpers.spin_until(node, cycle_answered, wait), proc.read_log()
        # a status line of the driving state, before the bumper changes it (status_every_s: 0.5 s)
        assert ros_helpers.spin_until(
            node, status(r"0 bumper zero\), \d+ cycles" + RESENT + r", 0 incomplete; state \d+ -> action \d+"), wait
        )
        cmds.clear()
        ns = now()
        ranges(ns)
        # a "did not happen" window: too short on a slow machine only lets a wrong command slip by
        assert not ros_helpers.spin_until(node, lambda: bool(cmds), 0.5), cmds  # bumper of the cycle missing
        bumper.publish(messages.bumper_msg(ns, False))
        assert ros_helpers.spin_until(node, lambda: bool(cmds), wait), proc.read_log()
        assert cmds[-1].linear.x > 0.0, cmds[-1]
        cmds.clear()
        ns = now()
        ranges(ns)
        bumper.publish(messages.bumper_msg(ns, True))
        assert ros_helpers.spin_until(node, lambda: bool(cmds), wait), proc.read_log()
        assert cmds[-1].linear.x == cmds[-1].angular.z == 0.0, cmds[-1]
        # the status line that counts the bumper's zero (condition, not a fixed wait for "one more line")
        assert ros_helpers.spin_until(
            node,
            status(r"[1-9]\d* bumper zero\), \d+ cycles" + RESENT + r", 0 incomplete; holding: bumper pressed"),
            wait,
        )
    finally:
        node.destroy_node()
    log = proc.read_log()
    assert re.search(
        r"\[executor\]: \d+ commands \(\d+ watchdog \+ [1-9]\d* bumper zero\), \d+ cycles"
        + RESENT
        + r", 0 incomplete; "
        r"holding: bumper pressed",
        log,
    ), log
    assert re.search(
        r"\[executor\]: \d+ commands \(\d+ watchdog \+ 0 bumper zero\), \d+ cycles" + RESENT + r", 0 incomplete; "
        r"state \d+ -> action \d+",
        log,
    ), log
