"""The ring as one LaserScan per cycle (``sonar_layout: scan``): recorded, learnt offline, refused when wrong.

(That the lock-step graph learns the headless Q-table with it is in test_nodes_determinism.py.)
"""

from __future__ import annotations

import math
import sys
import time

import pytest
import ros_helpers

pytest.importorskip("rclpy")


def _cli(*args) -> int:
    from rlga_ros.cli import main

    return main([str(a) for a in args])


def test_scan_readings_apply_rep117_like_range():
    from sensor_msgs.msg import Range

    from rlga_ros.core import contract
    from rlga_ros.nodes.sonar_scan import scan_msg, scan_readings

    m = scan_msg(7, "base_link", 0.15, 6.5, 0.3)
    vals = [1.0 + i * 0.25 for i in range(16)]
    vals[3], vals[5], vals[9] = math.inf, -math.inf, math.nan
    m.ranges = vals
    got = scan_readings(m)
    r = Range()
    r.min_range, r.max_range = 0.15, 6.5
    for v, g in zip(vals, got):
        r.range = v
        want = contract.reading(r)
        assert (math.isnan(g) and math.isnan(want)) or g == pytest.approx(want)
    assert m.angle_increment * 16 == pytest.approx(2 * math.pi) and m.angle_min == 0.0
    assert m.scan_time == pytest.approx(0.3) and m.time_increment == 0.0


def test_recorded_scan_run_learns_offline_as_online(tmp_path, ros_domain_id, som_file):
    """`rlga launch learn --record` with sonar_layout scan: the bag has one LaserScan per cycle, no Range
    sonar topic, and `rlga learn-offline` rebuilds the online run's reinforcements from it."""
    from rlga_ros import bags
    from rlga_ros.core import artifacts

    proc = ros_helpers.recorded_learn_run(
        tmp_path, ros_domain_id, som_file, budget_minutes=2.0, params="    sonar_layout: scan\n"
    )
    assert proc.returncode == 3, proc.read_log()
    info = {t["topic"]: t for t in bags.bag_info(tmp_path / "bag")["topics"]}
    assert info["/sonar_scan"]["type"] == "sensor_msgs/msg/LaserScan" and "/sonar" not in info
    assert info["/sonar_scan"]["count"] >= 400 and info["/sonar_scan"]["count"] == info["/odom"]["count"]
    out = tmp_path / "offline"
    assert _cli("learn-offline", "--bag", tmp_path / "bag", "--out", out) == 0
    art, ref = artifacts.load(out), artifacts.load(tmp_path / "out")
    assert art.arrays["negative_flags"].tolist() == ref.arrays["negative_flags"].tolist()
    assert art.meta["offline"]["recorded_states_equal"] == art.meta["offline"]["recorded_states_checked"] > 400


def test_encoder_refuses_a_scan_that_is_not_a_16_transducer_ring(run_node, rclpy_context, som_file):
    """A 15-range scan gives one warning naming the count and no state; a 16-range one gives a state."""
    from rclpy.node import Node
    from sensor_msgs.msg import JointState

    from rlga_ros.nodes.sonar_scan import scan_msg

    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.nodes.encoder_node",
            "--ros-args",
            "-p",
            f"som:={som_file}",
            "-p",
            "sonar_layout:=scan",
            "-p",
            "mode:=lockstep",
        ]
    )
    node = Node("scan_probe", context=rclpy_context)
    from rlga_ros.core import contract
    from rlga_ros.nodes import messages

    states = []
    sub = node.create_subscription(JointState, "state", states.append, messages.command_qos("lockstep"))
    from sensor_msgs.msg import LaserScan

    pub = node.create_publisher(LaserScan, "sonar_scan", messages.sensor_qos("auto", "lockstep"))
    # matched both ways (volatile topics: a scan sent, or a state answered, before that is lost)
    matched = lambda: pub.get_subscription_count() > 0 and sub.get_publisher_count() > 0  # noqa: E731
    assert ros_helpers.spin_until(node, matched, ros_helpers.HANG_S), proc.read_log()
    bad = scan_msg(300_000_000, "base_link", 0.15, 6.5, 0.3)
    bad.ranges = [1.0] * 15
    good = scan_msg(600_000_000, "base_link", 0.15, 6.5, 0.3)
    good.ranges = [1.0 + 0.1 * i for i in range(16)]

    def sent_and_encoded():
        # sent again until encoded: the encoder's reader may not know our writer yet when our writer counts
        # it matched (and drops what came before); a resent good scan is a late duplicate of a completed
        # stamp (no second state), a resent bad one is warned about only once per number of ranges
        for m in (bad, bad, good):
            pub.publish(m)
            time.sleep(0.05)
        return ros_helpers.spin_until(node, lambda: states, 1.0)

    assert ros_helpers.spin_until(node, sent_and_encoded, ros_helpers.HANG_S), proc.read_log()
    assert [contract.stamp_ns(s.header.stamp) for s in states] == [600_000_000]
    node.destroy_node()
    log = proc.read_log()
    assert log.count("ignoring LaserScan") == 1 and "with 15 ranges" in log, log
