"""core.cdr reads the per-cycle messages from their bytes exactly as rclpy deserialises them."""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("rclpy")

from rclpy.serialization import deserialize_message, serialize_message  # noqa: E402

from rlga_ros.core import cdr, contract  # noqa: E402


def _f32(rng, n=None):
    special = [math.inf, -math.inf, math.nan, 0.0, -0.0, float(np.float32(1e-40))]
    x = rng.uniform(-10, 10, n if n is not None else 1).astype(np.float32).astype(float).tolist()
    for i in range(len(x)):
        if rng.random() < 0.15:
            x[i] = special[int(rng.integers(len(special)))]
    return x if n is not None else x[0]


def _same(a, b):
    return (math.isnan(a) and math.isnan(b)) or (a == b and math.copysign(1, a) == math.copysign(1, b))


def _name(rng):
    return "".join(rng.choice(list("abc_/01"), int(rng.integers(0, 12))))


def _header(m, rng):
    m.header.stamp.sec = int(rng.integers(0, 2**31))
    m.header.stamp.nanosec = int(rng.integers(0, 10**9))
    m.header.frame_id = _name(rng)


def _same_header(v, m):
    assert contract.stamp_ns(v.header.stamp) == contract.stamp_ns(m.header.stamp)
    assert v.header.frame_id == m.header.frame_id


@pytest.mark.parametrize("seed", range(5))
def test_views_equal_rclpy_messages(seed):
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from sensor_msgs.msg import JointState, LaserScan, Range

    rng = np.random.default_rng(seed)
    for _ in range(60):
        s = LaserScan()
        _header(s, rng)
        s.range_min, s.range_max, s.angle_increment = _f32(rng), _f32(rng), _f32(rng)
        s.ranges = _f32(rng, int(rng.integers(0, 20)))
        s.intensities = _f32(rng, int(rng.integers(0, 3)))
        m = deserialize_message(serialize_message(s), LaserScan)
        v = cdr.laser_scan(serialize_message(s))
        _same_header(v, m)
        assert all(_same(a, b) for a, b in zip((v.range_min, v.range_max), (m.range_min, m.range_max)))
        assert len(v.ranges) == len(m.ranges) and all(_same(a, b) for a, b in zip(v.ranges, m.ranges))
        if len(m.ranges) == 16:
            assert all(_same(a, b) for a, b in zip(contract.scan_readings(v), contract.scan_readings(m)))

        r = Range()
        _header(r, rng)
        r.radiation_type = int(rng.integers(0, 2))
        r.field_of_view, r.min_range, r.max_range, r.range, r.variance = (_f32(rng) for _ in range(5))
        m = deserialize_message(serialize_message(r), Range)
        v = cdr.range_msg(serialize_message(r))
        _same_header(v, m)
        assert v.radiation_type == m.radiation_type
        for k in ("field_of_view", "min_range", "max_range", "range"):
            assert _same(getattr(v, k), getattr(m, k)), k
        assert _same(contract.reading(v), contract.reading(m)) and contract.bumper_pressed(
            v
        ) == contract.bumper_pressed(m)

        o = Odometry()
        _header(o, rng)
        o.child_frame_id = _name(rng)
        p, t = o.pose.pose, o.twist.twist
        p.position.x, p.position.y, p.position.z = rng.normal(size=3).tolist()
        p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = rng.normal(size=4).tolist()
        t.linear.x, t.linear.y, t.linear.z, t.angular.x, t.angular.y, t.angular.z = rng.normal(size=6).tolist()
        o.pose.covariance = rng.normal(size=36)
        o.twist.covariance = rng.normal(size=36)
        m = deserialize_message(serialize_message(o), Odometry)
        v = cdr.odometry(serialize_message(o))
        _same_header(v, m)
        assert v.child_frame_id == m.child_frame_id
        assert contract.odom_value(v) == contract.odom_value(m)
        assert tuple(v.pose.pose.position) == (m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z)
        assert v.twist.twist.angular.z == m.twist.twist.angular.z

        tw = Twist()
        tw.linear.x, tw.linear.y, tw.linear.z, tw.angular.x, tw.angular.y, tw.angular.z = _f32(rng, 6)
        m = deserialize_message(serialize_message(tw), Twist)
        v = cdr.twist(serialize_message(tw))
        assert _same(v.linear.x, m.linear.x) and _same(v.angular.z, m.angular.z) and _same(v.linear.y, m.linear.y)

        j = JointState()
        _header(j, rng)
        j.name = [_name(rng) for _ in range(int(rng.integers(0, 3)))] or (["som_state"] if rng.random() < 0.5 else [])
        j.position = rng.integers(0, 50, int(rng.integers(0, 3))).astype(float).tolist()
        j.velocity = rng.normal(size=int(rng.integers(0, 2))).tolist()
        m = deserialize_message(serialize_message(j), JointState)
        v = cdr.joint_state(serialize_message(j))
        _same_header(v, m)
        assert v.name == list(m.name) and list(v.position) == list(m.position)
        assert contract.state_of(v) == contract.state_of(m)


def test_bad_bytes_raise_cdr_error():
    from sensor_msgs.msg import LaserScan

    good = serialize_message(LaserScan())
    for bad in (b"", b"\x00\x07\x00\x00" + good[4:], good[:10], good[:-8] if len(good) > 40 else good[:20]):
        with pytest.raises(cdr.CdrError):
            cdr.laser_scan(bad)
    s = LaserScan()
    s.ranges = [1.0] * 16
    b = bytearray(serialize_message(s))
    b[-8 - 64 : -8] = b""  # ranges count says 16, the bytes are gone
    with pytest.raises(cdr.CdrError):
        cdr.laser_scan(bytes(b))


@pytest.mark.parametrize("seed", range(3))
def test_templates_give_the_messages_rclpy_serialises(seed):
    """A Template with its numbers overwritten deserialises (by rclpy) to the message filled with them."""
    from geometry_msgs.msg import Twist
    from nav_msgs.msg import Odometry
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState, LaserScan, Range

    from rlga_ros.core.maps import Pose
    from rlga_ros.core.wire import yaw_to_quaternion
    from rlga_ros.nodes import messages
    from rlga_ros.nodes.sonar_scan import scan_msg

    try:  # a bag reader checks the message size exactly (rclpy's serialize_message can pad the end)
        from rosbags.typesys import Stores, get_typestore

        strict = get_typestore(Stores.ROS2_JAZZY).deserialize_cdr
    except ImportError:  # pragma: no cover - rosbags is in the test extra
        strict = None
    rng = np.random.default_rng(seed)
    frame = _name(rng) or "base_link"
    scan = scan_msg(0, frame, 0.15, 6.5, 0.3)
    scan.ranges = [0.0] * 16
    ts = cdr.Template("laser_scan", serialize_message(scan))
    rs = [
        cdr.Template("range", serialize_message(m))
        for m in messages.range_msgs(0, [frame, "sonar_03"], 0.4, 0.15, 6.5, 0.01)
    ]
    od = cdr.Template("odometry", serialize_message(messages.odom_msg(0, Pose(0, 0, 0), 0, 0, _name(rng), frame)))
    ck = cdr.Template("clock", serialize_message(Clock()))
    js = cdr.Template("joint_state", serialize_message(messages.state_msg(0, 0)))
    tw = cdr.Template("twist", serialize_message(messages.twist_msg(0.0, 0.0)))
    for _ in range(50):
        ns = int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
        vals = _f32(rng, 16)
        ts.stamp(ns)
        ts.floats("ranges", vals)
        m = deserialize_message(ts.bytes(), LaserScan)
        assert contract.stamp_ns(m.header.stamp) == ns and m.header.frame_id == frame
        assert all(_same(a, b) for a, b in zip(m.ranges, vals)) and len(m.ranges) == 16
        assert (m.range_min, m.range_max, m.scan_time) == (np.float32(0.15), np.float32(6.5), np.float32(0.3))

        for t in rs:
            v = _f32(rng)
            t.stamp(ns)
            t.floats("range", (v,))
            m = deserialize_message(t.bytes(), Range)
            assert contract.stamp_ns(m.header.stamp) == ns and _same(m.range, v)
            assert (m.min_range, m.max_range) == (np.float32(0.15), np.float32(6.5)) and m.variance == np.float32(0.01)

        p = Pose(*rng.normal(size=3).tolist())
        v, w = rng.normal(size=2).tolist()
        od.stamp(ns)
        od.floats("pose", (p.x, p.y, 0.0, *yaw_to_quaternion(p.theta)), "d")
        od.floats("twist", (v, 0.0, 0.0, 0.0, 0.0, w), "d")
        want = messages.odom_msg(ns, p, v, w, "x", frame)
        m = deserialize_message(od.bytes(), Odometry)
        want.header.frame_id = m.header.frame_id
        assert m == want and contract.odom_value(m) == contract.odom_value(want)

        ck.stamp(ns)
        assert contract.stamp_ns(deserialize_message(ck.bytes(), Clock).clock) == ns

        s = int(rng.integers(0, 500))
        js.stamp(ns)
        js.floats("position", (float(s),), "d")
        assert deserialize_message(js.bytes(), JointState) == messages.state_msg(ns, s)

        tw.floats("twist", (v, 0.0, 0.0, 0.0, 0.0, w), "d")
        assert deserialize_message(tw.bytes(), Twist) == messages.twist_msg(v, w)
        if strict is not None:
            for t, typ in ((ts, "LaserScan"), (rs[0], "Range"), (js, "JointState")):
                strict(t.bytes(), f"sensor_msgs/msg/{typ}")
            strict(od.bytes(), "nav_msgs/msg/Odometry")
            strict(ck.bytes(), "rosgraph_msgs/msg/Clock")
            strict(tw.bytes(), "geometry_msgs/msg/Twist")
