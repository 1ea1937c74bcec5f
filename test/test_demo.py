"""`rlga demo` learns through the node graph (sim, encoder, learner over real DDS) and leaves the
artefacts, the negatives and a test-map plot; the executor then drives the saved policy in the test map."""

from __future__ import annotations

import math
import os
import re
import signal
import sys

import pytest
import ros_helpers

pytest.importorskip("rclpy")

PROGRESS = re.compile(
    r"^\[learner\] \[[# ]{24}\]\s+[\d.]+/2 robot-min \| phase \w+, negatives \d+, .*"
    r"(last check \d+/\d+ proper(, \d+/\d+ runs \(best \d+\))?|no check yet) \|",
    re.M,
)


@pytest.fixture(scope="module")
def demo(tmp_path_factory, domain_allocator, som_file):
    """One short graph demo (2 robot-minutes: cannot converge) shared by the tests of this module."""
    tmp = tmp_path_factory.mktemp("demo")
    out = tmp / "out"
    domain = domain_allocator.next()
    proc = ros_helpers.start_process(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "demo",
            "--budget-minutes",
            "2",
            "--out",
            str(out),
            "--domain-id",
            str(domain),
            "--set",
            f"som={som_file}",
        ],
        ros_helpers.subprocess_env(domain),
        tmp / "demo.log",
    )
    try:
        rc = proc.wait(timeout=180)
    finally:
        ros_helpers.stop_process(proc, grace=20)
    return rc, proc.read_log(), out, domain


def test_demo_learns_through_the_graph(demo):
    rc, log, out, domain = demo
    assert rc == 3, log  # mirrors `rlga learn`: 3 = budget ended, not converged
    for f in (
        "policy.npz",
        "meta.json",
        "som.npz",
        "metrics.json",
        "negatives.csv",
        "trajectory_test.png",
        "learning_curve.png",
    ):
        assert (out / f).is_file() and (out / f).stat().st_size > 0, (f, log)
    assert "rlga launch learn --mode lockstep" in log, log
    assert "[launch] all nodes ready" in log, log
    assert len(PROGRESS.findall(log)) >= 2, log  # first and final progress line at least
    assert "[INFO]" not in log and "RLGA_READY" not in log, log  # node INFO logs are filtered by default
    assert "did NOT converge within the budget: 2.0 robot-minutes" in log, log
    assert f"rlga launch execute --policy {out} --map test" in log, log
    assert (out / "negatives.csv").read_text().startswith("window_end_min,negatives\n4.7,")
    import json

    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["learning_steps"] == 400 and not metrics["converged"] and metrics["ros"]["mode"] == "lockstep"
    assert ros_helpers.processes_on_domain(domain) == [], log


def test_execute_demo_policy_in_test_map(demo, run_node, rclpy_context, ros_domain_id):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data

    _, _, out, _ = demo
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "launch",
            "execute",
            "--policy",
            str(out),
            "--map",
            "test",
            "--mode",
            "realtime",
            "--domain-id",
            str(ros_domain_id),
        ],
        grace=20,
    )
    node = Node("execute_probe", context=rclpy_context)
    cmds, poses = [], []
    node.create_subscription(Twist, "cmd_vel", cmds.append, 10)
    node.create_subscription(
        Odometry,
        "odom",
        lambda m: poses.append((m.pose.pose.position.x, m.pose.pose.position.y)),
        qos_profile_sensor_data,
    )
    try:
        assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", timeout=ros_helpers.HANG_S), proc.read_log()
        assert ros_helpers.spin_until(node, lambda: cmds and poses, ros_helpers.HANG_S), (
            proc.read_log()
        )  # probe discovered
        cmds.clear(), poses.clear()

        def driving():  # the robot drives: commands, most of them forward, and it moved (no speed bound)
            return (
                len(cmds) >= 10
                and len([c for c in cmds if c.linear.x > 0.0]) >= 5
                and len(poses) >= 10
                and math.dist(poses[0], poses[-1]) > 0.3
            )

        ok = ros_helpers.spin_until(node, driving, 120)  # generous: a hang, not a speed check
    finally:
        node.destroy_node()
    moving = [c for c in cmds if c.linear.x > 0.0]
    assert ok, (len(cmds), len(moving), len(poses), poses[:1], poses[-1:], proc.read_log())
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=ros_helpers.HANG_S) == 0, proc.read_log()
    log = proc.read_log()
    assert "map 'test'" in log and "mode realtime" in log, log
    assert re.search(r"\[executor\] \[executor\] [1-9]\d* commands", log), log
    assert ros_helpers.processes_on_domain(ros_domain_id) == [], log
