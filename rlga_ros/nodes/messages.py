"""ROS messages and QoS profiles of the topic contract (:mod:`rlga_ros.core.contract`) as rclpy objects.

Conversions between core values and ROS messages live here, in one place, through
:mod:`rlga_ros.core.wire`, so that headless runs and the node graph see bit-identical values. Reading a
message (REP 117, bumper, odometry, state) is the contract's (ROS-free, shared with the bag tools).

QoS: the profiles of :func:`rlga_ros.core.contract.sensor_qos` / ``command_qos``: lock-step mode RELIABLE,
KEEP_LAST, depth 1000 everywhere (16 Range messages per cycle must never be dropped); real-time mode
sensors best effort (depth 64), commands reliable.
"""

from __future__ import annotations

import math

from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.time import Time as RclpyTime
from sensor_msgs.msg import JointState, Range

from ..core import cdr, contract
from ..core.contract import RECORDER_MATCHED, STATE_JOINT, QosSpec
from ..core.maps import Pose
from ..core.wire import yaw_to_quaternion

# --------------------------------------------------------------------------------------------------
# QoS


def recorder_matched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1: a node that subscribes late still gets the recorder's verdict."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def latched_qos() -> QoSProfile:
    """Reliable, transient local, depth 1 (``map_markers``, ``/tf_static``): late joiners get the last one."""
    return QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def subscribe_recorder_matched(node, on_matched) -> None:
    """``on_matched(bool)`` on every ``recorder/matched`` value (sim and learner wait for True)."""
    from std_msgs.msg import Bool

    node.create_subscription(Bool, RECORDER_MATCHED, lambda msg: on_matched(bool(msg.data)), recorder_matched_qos())


def qos_profile(spec: QosSpec) -> QoSProfile:
    """The rclpy profile of a contract :class:`~rlga_ros.core.contract.QosSpec` (KEEP_LAST)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=spec.depth,
        reliability=ReliabilityPolicy.RELIABLE if spec.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if spec.transient_local else DurabilityPolicy.VOLATILE,
    )


def command_qos(mode: str) -> QoSProfile:
    """cmd_vel, initialpose, state: always reliable; deep in lock-step mode (:func:`contract.command_qos`)."""
    return qos_profile(contract.command_qos(mode))


def sensor_qos(choice: str, mode: str) -> QoSProfile:
    """Sensor topics. ``auto``: reliable in lock-step, sensor data (best effort, a queue of 64 instead of
    ``qos_profile_sensor_data``'s 5: one cycle is a burst of 16 Range messages) in real time."""
    return qos_profile(contract.sensor_qos(choice, mode))


# --------------------------------------------------------------------------------------------------
# Raw subscriptions


def subscribe_decoded(node, msg_type, topic: str, decode, callback, qos):
    """A ``raw`` subscription whose callback gets ``decode(bytes)`` (a :mod:`rlga_ros.core.cdr` view with
    the message's attribute names) instead of an rclpy message object; bytes ``decode`` does not handle
    are deserialised by rclpy. Why: rclpy builds every nested message object on receipt, several
    times over, which in the lock-step graph is a large part of a cycle (docs/TOPICS.md)."""
    from rclpy.serialization import deserialize_message

    def cb(raw: bytes) -> None:
        try:
            msg = decode(raw)
        except cdr.CdrError:
            msg = deserialize_message(raw, msg_type)
        callback(msg)

    return node.create_subscription(msg_type, topic, cb, qos, raw=True)


# --------------------------------------------------------------------------------------------------
# Time stamps


def ns_stamp(ns: int):
    """Integer nanoseconds → ``builtin_interfaces/Time``."""
    return RclpyTime(nanoseconds=int(ns)).to_msg()


# --------------------------------------------------------------------------------------------------
# Messages


def frame_prefix(node: Node, choice: str = "auto") -> str:
    """The frame-id prefix of a node: ``auto`` = its namespace (``/robot1`` → ``robot1``; REP 105 with
    several robots: ``robot1/base_link``), ``''``/``/`` = none, anything else as given."""
    if choice == "auto":
        return node.get_namespace().strip("/")
    return choice.strip("/")


def range_msgs(
    ns: int, frame_ids: list[str], fov: float, min_range: float, max_range: float, variance: float = 0.0
) -> list[Range]:
    """Reusable Range messages, one per transducer (fill ``.range`` and publish)."""
    out = []
    for fid in frame_ids:
        m = Range()
        m.header.frame_id = fid
        m.header.stamp = ns_stamp(ns)
        m.radiation_type = Range.ULTRASOUND
        m.field_of_view = float(fov)
        m.min_range, m.max_range = float(min_range), float(max_range)
        m.variance = float(variance)
        out.append(m)
    return out


def bumper_msg(ns: int, pressed: bool, frame_id: str = "bumper") -> Range:
    """REP 117 fixed-distance ranger: min_range == max_range == 0, −inf = contact, +inf = free."""
    m = Range()
    m.header.frame_id = frame_id
    m.header.stamp = ns_stamp(ns)
    m.radiation_type = Range.INFRARED
    m.field_of_view = float(2 * math.pi)
    m.min_range = m.max_range = 0.0
    m.range = -math.inf if pressed else math.inf
    return m


def odom_msg(
    ns: int, pose: Pose, v: float = 0.0, w: float = 0.0, frame_id: str = "odom", child_frame_id: str = "base_link"
) -> Odometry:
    m = Odometry()
    m.header.stamp = ns_stamp(ns)
    m.header.frame_id = frame_id
    m.child_frame_id = child_frame_id
    return fill_odom(m, pose, v, w)


def fill_odom(m: Odometry, pose: Pose, v: float = 0.0, w: float = 0.0) -> Odometry:
    """Pose and twist of an Odometry (the sim refills one message every cycle)."""
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose.x), float(pose.y)
    q = m.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(float(pose.theta))
    m.twist.twist.linear.x, m.twist.twist.angular.z = float(v), float(w)
    return m


def initialpose_msg(pose: Pose, ns: int = 0, frame_id: str = "odom") -> PoseWithCovarianceStamped:
    m = PoseWithCovarianceStamped()
    m.header.stamp = ns_stamp(ns)
    m.header.frame_id = frame_id
    m.pose.pose.position.x, m.pose.pose.position.y = float(pose.x), float(pose.y)
    q = m.pose.pose.orientation
    q.x, q.y, q.z, q.w = yaw_to_quaternion(float(pose.theta))
    return m


def twist_msg(v: float, w: float) -> Twist:
    m = Twist()
    m.linear.x, m.angular.z = float(v), float(w)
    return m


def state_msg(ns: int, state: int) -> JointState:
    """The encoder's state as a stamped scalar: JointState name ['som_state'], position [state]."""
    m = JointState()
    m.header.stamp = ns_stamp(ns)
    m.name = [STATE_JOINT]
    m.position = [float(state)]
    return m
