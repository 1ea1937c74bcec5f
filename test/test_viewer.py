"""What a viewer (RViz, Foxglove) needs from a bag: every Range and marker placed in ``odom`` through
/tf_static and /tf at its stamp, the markers present; ``rlga bag render`` draws a bag."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import pytest
import ros_helpers

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = [ROOT / "bags" / "learn_lockstep", ROOT / "bags" / "execute_realtime"]


def _cli(*args) -> int:
    from rlga_ros.cli import main

    return main([str(a) for a in args])


@pytest.mark.parametrize("bag", SAMPLES, ids=lambda p: p.name)
def test_sample_bag_places_every_reading_and_marker_in_odom(bag):
    from rlga_ros.bags import view as bagview

    rep = bagview.tf_report(bag)
    assert rep["tf_static"] == 1 and rep["tf"] > 0, rep
    assert rep["map_markers"] == 1 and rep["markers"] > 0, rep
    assert rep["ranges"] >= 17 * rep["markers"] - 17, rep  # 16 sonar + bumper per cycle
    assert rep["unplaced"] == 0, rep["examples"]
    assert {"odom", "base_link", "bumper", *(f"sonar_{i:02d}" for i in range(16))} <= set(rep["frames"])


def test_tf_report_finds_a_missing_transform(tmp_path):
    """The check can fail: the same bag without /tf leaves every Range unplaced."""
    from test_bags import _copy_bag

    from rlga_ros.bags import view as bagview

    bag = _copy_bag(SAMPLES[1], tmp_path / "no_tf", drop=("/tf",))
    rep = bagview.tf_report(bag)
    assert rep["tf"] == 0 and rep["unplaced"] >= rep["ranges"] > 0  # only the walls (in odom) are placed


def test_recorded_transforms_match_the_odometry_and_the_sonar_geometry():
    """/tf carries exactly each odometry pose at its stamp; /tf_static the mounts the simulator fires from."""
    from rlga_ros import bags
    from rlga_ros.core.sonar import SonarConfig

    r = bags.open_reader(SAMPLES[1])
    odom, tf, static = {}, {}, None
    try:
        for c, _t, raw in r.messages():
            m = r.deserialize(raw, c.msgtype)
            if c.topic == "/odom":
                odom[(m.header.stamp.sec, m.header.stamp.nanosec)] = m.pose.pose
            elif c.topic == "/tf":
                (t,) = m.transforms
                assert (t.header.frame_id, t.child_frame_id) == ("odom", "base_link")
                tf[(t.header.stamp.sec, t.header.stamp.nanosec)] = t.transform
            elif c.topic == "/tf_static":
                static = {t.child_frame_id: t.transform for t in m.transforms}
    finally:
        r.close()
    assert tf.keys() == odom.keys()
    for k, p in odom.items():
        assert (tf[k].translation.x, tf[k].translation.y, tf[k].rotation.z, tf[k].rotation.w) == (
            p.position.x,
            p.position.y,
            p.orientation.z,
            p.orientation.w,
        )
    s = SonarConfig()
    for i in range(16):
        t = static[f"sonar_{i:02d}"]
        a = i * 2 * math.pi / 16
        assert t.translation.x == pytest.approx(s.mount_radius * math.cos(a))
        assert t.translation.y == pytest.approx(s.mount_radius * math.sin(a))
        yaw = 2 * math.atan2(t.rotation.z, t.rotation.w)
        assert math.remainder(yaw - a, 2 * math.pi) == pytest.approx(0.0, abs=1e-9)


def test_bag_render_gif(tmp_path, capsys):
    from PIL import Image

    out = tmp_path / "run.gif"
    assert _cli("bag", "render", SAMPLES[1], "--out", out, "--every", "2") == 0
    with Image.open(out) as im:
        n = im.n_frames
    from rlga_ros.bags import view as bagview

    run = bagview.read_run(SAMPLES[1])
    assert n == len(range(0, len(run.stamps), 2)) > 5
    assert "wrote" in capsys.readouterr().err


def test_bag_render_errors(tmp_path, capsys, monkeypatch):
    assert _cli("bag", "render", SAMPLES[1], "--out", tmp_path / "x.avi") == 2
    assert "expected a .gif or .mp4" in capsys.readouterr().err
    monkeypatch.setenv("PATH", str(tmp_path))  # no ffmpeg
    assert _cli("bag", "render", SAMPLES[1], "--out", tmp_path / "x.mp4") == 2
    assert "needs ffmpeg" in capsys.readouterr().err
    assert not (tmp_path / "x.mp4").exists()


def test_sim_publishes_latched_map_markers_and_cycle_markers(run_node, rclpy_context):
    """A late subscriber gets the walls (transient local); every cycle's markers carry the cycle's stamp."""
    from rclpy.node import Node
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from sensor_msgs.msg import Range
    from visualization_msgs.msg import MarkerArray

    from rlga_ros.nodes.messages import sensor_qos

    proc = run_node(
        [sys.executable, "-m", "rlga_ros.nodes.sim_node", "--ros-args", "-p", "mode:=realtime", "-p", "map:=test"]
    )
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", ros_helpers.HANG_S), proc.read_log()
    node = Node("viewer_probe", context=rclpy_context)
    walls, cycles, sonar = [], [], []
    latched = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    node.create_subscription(MarkerArray, "map_markers", walls.append, latched)
    node.create_subscription(MarkerArray, "markers", cycles.append, sensor_qos("sensor_data", "realtime"))
    node.create_subscription(Range, "sonar", sonar.append, sensor_qos("sensor_data", "realtime"))
    assert ros_helpers.spin_until(node, lambda: walls and len(cycles) >= 3, ros_helpers.HANG_S), proc.read_log()
    assert walls and walls[0].markers[0].ns == "walls" and walls[0].markers[0].header.frame_id == "odom"
    m = cycles[-1].markers
    assert [x.ns for x in m] == ["footprint"] + ["sonar"] * 16 + ["action"]
    assert [x.header.frame_id for x in m[1:17]] == [f"sonar_{i:02d}" for i in range(16)]
    # the callbacks of two topics run in any order: wait until the sonar of some marked cycle came in
    key = lambda x: (x.header.stamp.sec, x.header.stamp.nanosec)  # noqa: E731
    assert ros_helpers.spin_until(
        node, lambda: {key(c.markers[0]) for c in cycles} & {key(s) for s in sonar}, ros_helpers.HANG_S
    )
    assert all(len({key(x) for x in c.markers}) == 1 for c in cycles)  # one stamp per array
    assert all(len(x.points) % 3 == 0 and x.points for x in m[1:17])


def test_foxglove_layout_names_topics_of_the_sample_bags():
    """config/foxglove/rlga_layout.json is valid JSON and every topic it shows is in a recorded bag."""
    import re

    from rlga_ros import bags

    layout = json.loads((ROOT / "config" / "foxglove" / "rlga_layout.json").read_text())
    text = json.dumps(layout["configById"])
    shown = set(re.findall(r'"(/[a-z_/]+?)(?:\.|")', text)) - {"/initialpose"}
    recorded = {t["topic"] for b in SAMPLES for t in bags.bag_info(b)["topics"]}
    assert shown and shown <= recorded, shown - recorded
    panels = set(layout["configById"])
    leaves = set(re.findall(r'"([A-Za-z0-9]+![a-z]+)"', json.dumps(layout["layout"])))
    assert leaves == panels


def test_namespaced_graph_prefixes_every_frame_and_still_learns(tmp_path, ros_domain_id, som_file):
    """`rlga launch learn --ns robot1 --record`: frames robot1/base_link, robot1/sonar_00 ... (REP 105 with
    several robots), the consumers still find their transducers (400 steps learnt), and the bag's
    /tf_static and /tf place every reading in robot1/odom."""
    from rlga_ros.bags import view as bagview

    proc = ros_helpers.recorded_learn_run(
        tmp_path, ros_domain_id, som_file, budget_minutes=1.0, args=["--ns", "robot1"], timeout=120
    )
    assert proc.returncode == 3, proc.read_log()  # 1 robot-minute: the budget ends it
    metrics = json.loads((tmp_path / "out" / "metrics.json").read_text())
    assert metrics["learning_steps"] == 200 and metrics["ros"]["dropped_cycles"] == 0
    rep = bagview.tf_report(tmp_path / "bag", root="robot1/odom")
    assert rep["unplaced"] == 0 and rep["ranges"] > 16 * 200, rep
    assert {"robot1/odom", "robot1/base_link", "robot1/bumper", "robot1/sonar_00", "robot1/sonar_15"} <= set(
        rep["frames"]
    )
    assert not any(f in rep["frames"] for f in ("base_link", "sonar_00"))
