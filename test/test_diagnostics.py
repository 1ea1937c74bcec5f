"""/diagnostics: honest levels that change with what a node sees, numbers as one key per number."""

from __future__ import annotations

import sys

import pytest
import ros_helpers


def test_report_levels_only_rise_and_values_are_numbers():
    pytest.importorskip("rclpy")
    from rlga_ros.nodes import diagnostics as diag

    r = diag.Report(values={"a": 3, "b": 0.25, "c": True, "phase": "greedy"})
    r.worse(diag.WARN, "x")
    r.worse(diag.OK, "y")
    assert r.level == diag.WARN and r.message == "x; y"
    msg = diag.status_msg("/n", r)
    assert {kv.key: kv.value for kv in msg.values} == {"a": "3", "b": "0.25", "c": "1", "phase": "greedy"}
    w = diag.Window()
    assert w.delta("d", 2) == 2 and w.delta("d", 2) == 0 and w.delta("d", 5) == 3


def _ranges(node_pub, stamp_ns, indices):
    from sensor_msgs.msg import Range

    from rlga_ros.nodes import messages

    for i in indices:
        m = Range()
        m.header.stamp = messages.ns_stamp(stamp_ns)
        m.header.frame_id = f"sonar_{i:02d}"
        m.min_range, m.max_range, m.range = 0.15, 6.5, 1.0
        node_pub.publish(m)


def test_encoder_diagnostics_warn_on_incomplete_cycles_and_recover(run_node, rclpy_context):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node
    from sensor_msgs.msg import Range

    from rlga_ros.nodes.messages import sensor_qos

    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.encoder_node",
            "--ros-args",
            "-p",
            "mode:=lockstep",
            "-p",
            "diagnostics_period:=0.2",
        ]
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY encoder", ros_helpers.HANG_S), proc.read_log()
    node = Node("diag_probe", context=rclpy_context)
    got = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda a: got.extend(a.status), 10)
    pub = node.create_publisher(Range, "sonar", sensor_qos("reliable", "lockstep"))
    assert ros_helpers.spin_until(node, lambda: pub.get_subscription_count() >= 1 and got, ros_helpers.HANG_S)
    k = [1]

    def cycles(n, incomplete=False):
        for _ in range(n):
            if incomplete:  # half a cycle, then a complete newer one: the half is dropped
                _ranges(pub, k[0] * 300_000_000, range(8))
                k[0] += 1
            _ranges(pub, k[0] * 300_000_000, range(16))
            k[0] += 1
            ros_helpers.spin_until(node, lambda: False, 0.05)

    def next_status(pred, start, timeout=ros_helpers.HANG_S):
        ok = ros_helpers.spin_until(node, lambda: any(pred(s) for s in got[start:]), timeout)
        return ok, got[start:]

    start = len(got)
    cycles(10)
    ok, seen = next_status(lambda s: s.level == DiagnosticStatus.OK and int(_kv(s)["cycles_in_window"]) > 0, start)
    assert ok, [(s.level, s.message) for s in seen]
    # from the first report that counted a cycle on, all OK (before it, a slow start may rightly warn of
    # "no complete sonar cycle yet": the encoder has idled for 3 s)
    counted = [s for s in seen if int(_kv(s)["cycles_encoded"]) > 0]
    assert not any(s.level != DiagnosticStatus.OK for s in counted), [(s.level, s.message) for s in counted]
    start = len(got)
    cycles(3, incomplete=True)
    # the 3 drops may straddle windows (period 0.2 s): wait for the report that counts all 3; every report
    # whose window saw drops warns with their number, and the total is exactly 3
    ok, seen = next_status(lambda s: int(_kv(s)["incomplete_dropped"]) == 3, start)
    assert ok, [(s.level, s.message, _kv(s)["incomplete_dropped"]) for s in seen]
    prev = 0
    for s in seen:
        n = int(_kv(s)["incomplete_dropped"])
        assert s.name == "/encoder" and n >= prev, (s.name, n, prev)
        if n > prev:
            assert s.level == DiagnosticStatus.WARN and f"{n - prev} incomplete sonar cycles dropped" in s.message, (
                s.level,
                s.message,
                n,
                prev,
            )
        prev = n
    start = len(got)
    cycles(10)
    ok, seen = next_status(lambda s: s.level == DiagnosticStatus.OK, start)  # recovered: the window moved on
    assert ok, [(s.level, s.message) for s in seen]
    ok, seen = next_status(
        lambda s: s.level == DiagnosticStatus.WARN and "no complete sonar cycle for" in s.message, len(got)
    )
    assert ok, [(s.level, s.message) for s in seen]  # a stall (> 3 s without a cycle)


def _kv(status) -> dict:
    return {kv.key: kv.value for kv in status.values}


def test_executor_diagnostics_warn_while_holding_without_sonar(run_node, rclpy_context, policy_dir):
    """No driver: the executor holds (zero Twist) and says so at WARN, with the reason as text."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from rclpy.node import Node

    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.executor_node",
            "--ros-args",
            "-p",
            f"policy_dir:={policy_dir}",
            "-p",
            "diagnostics_period:=0.2",
        ]
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY executor", ros_helpers.HANG_S), proc.read_log()
    node = Node("diag_probe", context=rclpy_context)
    got = []
    node.create_subscription(DiagnosticArray, "/diagnostics", lambda a: got.extend(a.status), 10)
    assert ros_helpers.spin_until(
        node, lambda: any(s.level == DiagnosticStatus.WARN for s in got), ros_helpers.HANG_S
    ), got
    s = next(s for s in got if s.level == DiagnosticStatus.WARN)
    kv = _kv(s)
    assert s.name == "/executor" and "holding: no complete sonar cycle yet" in s.message
    assert kv["holding"] == "1" and kv["reason"] == "no complete sonar cycle yet" and int(kv["zero_watchdog"]) > 0
