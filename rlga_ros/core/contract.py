"""The topic contract of the node graph, without ROS: names, QoS, how a message is read, cycle assembly.

Why here. The nodes (rclpy), the bag tools (``rosbags`` only), the launcher and ``rlga learn-offline`` must
agree on the same facts: 16 transducers named ``sonar_00`` … ``sonar_15``, the encoder's state as a
``JointState`` named ``som_state``, the readiness line ``RLGA_READY <node>``, queue depths, REP 117 and how
the messages of one ring become a cycle. Written once here, they cannot drift apart; the node shells
(:mod:`rlga_ros.nodes`) only turn these values into rclpy objects. docs/TOPICS.md is the prose version.

The readers take anything shaped like the message (an rclpy message or a ``rosbags`` one): they use
attributes only (``msg.header.stamp.sec``, ``msg.range``, ``msg.max_range`` ...).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Iterable

from .cycles import N_SONARS, Cycle, CycleConfig, StampAssembler, WindowAssembler, make_assembler
from .fields import ParamError
from .maps import Pose
from .wire import quaternion_to_yaw

__all__ = [
    "N_SONARS",
    "SONAR_FRAME_FORMAT",
    "STATE_JOINT",
    "READY_PREFIX",
    "LOCKSTEP_DEPTH",
    "SENSOR_DATA_DEPTH",
    "RECORDER_NODE",
    "RECORDER_MATCHED",
    "QosSpec",
    "command_qos",
    "sensor_qos",
    "stamp_ns",
    "sonar_frame_ids",
    "unprefixed",
    "scan_topic",
    "sonar_topics",
    "scan_readings",
    "FrameIndex",
    "reading",
    "bumper_pressed",
    "pose_of",
    "odom_value",
    "state_of",
    "add_reading",
    "add_extra",
    "Cycle",
    "CycleConfig",
    "StampAssembler",
    "WindowAssembler",
    "make_assembler",
    "ParamError",
]

SONAR_FRAME_FORMAT = "sonar_%02d"
"""frame_id of transducer i (``SONAR_FRAME_FORMAT % i``), also its frame in ``/tf_static``."""
STATE_JOINT = "som_state"
"""The one joint name of a ``state`` message (the encoder's state as a stamped scalar)."""
READY_PREFIX = "RLGA_READY"
"""A node prints ``RLGA_READY <name> [detail]`` on stdout once it is up; ``rlga launch`` waits for it."""
LOCKSTEP_DEPTH = 1000
"""Queue depth of reliable topics in lock-step mode. One cycle is 19 messages, but a bag played faster than
recorded into a consumer that stalls (GC, a loaded machine) delivers a burst when it resumes: a KEEP_LAST
reader replaces what it has not taken yet, so the queue holds ~50 cycles (a 0.75 s stall at 20x)."""
SENSOR_DATA_DEPTH = 64
"""Queue depth of best-effort sensor topics: ``qos_profile_sensor_data`` has 5, one ring is a burst of 16."""
REALTIME_COMMAND_DEPTH = 10
"""Queue depth of the reliable command topics in real-time mode."""
RECORDER_NODE = "recorder"
"""Node name of the recorder (the sim looks for its readers before the start-up cycle)."""
RECORDER_MATCHED = "recorder/matched"
"""Latched ``std_msgs/Bool`` of the recorder: True once it has matched every awaited topic."""


# --------------------------------------------------------------------------------------------------
# QoS


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile as the contract states it (KEEP_LAST history); the nodes build the rclpy profile."""

    reliable: bool
    depth: int
    transient_local: bool = False


def command_qos(mode: str) -> QosSpec:
    """cmd_vel, initialpose, state, /clock: always reliable; deep in lock-step mode."""
    return QosSpec(True, LOCKSTEP_DEPTH if mode == "lockstep" else REALTIME_COMMAND_DEPTH)


def sensor_qos(choice: str, mode: str) -> QosSpec:
    """Sensor topics. ``auto``: reliable in lock-step, sensor data (best effort) in real time."""
    if choice == "auto":
        choice = "reliable" if mode == "lockstep" else "sensor_data"
    if choice == "reliable":
        return QosSpec(True, LOCKSTEP_DEPTH)
    if choice == "sensor_data":
        return QosSpec(False, SENSOR_DATA_DEPTH)
    raise ParamError(f"parameter sensor_qos: must be auto, sensor_data or reliable, got {choice!r}")


# --------------------------------------------------------------------------------------------------
# Names


def stamp_ns(stamp: Any) -> int:
    """``builtin_interfaces/Time`` → integer nanoseconds (the key cycles are assembled by)."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def sonar_frame_ids(fmt: str = SONAR_FRAME_FORMAT, explicit: Iterable[str] = ()) -> list[str]:
    """The 16 frame ids, transducer order: ``explicit`` if given (16 names), else ``fmt % i``."""
    ids = [str(x) for x in explicit]
    if ids:
        if len(ids) != N_SONARS or len(set(ids)) != N_SONARS:
            raise ParamError(f"parameter sonar_frame_ids: needs {N_SONARS} distinct names, got {ids}")
        return ids
    try:
        return [fmt % i for i in range(N_SONARS)]
    except (TypeError, ValueError) as e:
        raise ParamError(f"parameter sonar_frame_format: {fmt!r} is not a %-format for an index ({e})") from None


def unprefixed(frame_id: str) -> str:
    """``robot1/sonar_03`` → ``sonar_03``: consumers match transducers by their own frame name."""
    return frame_id.rsplit("/", 1)[-1]


def scan_topic(prefix: str = "sonar") -> str:
    """The ring's LaserScan topic (``sonar_layout: scan``) for a ``sonar_topic`` prefix: ``sonar_scan``."""
    return f"{prefix}_scan"


def sonar_topics(layout: str, prefix: str = "sonar") -> list[str]:
    """Topic per transducer: all ``prefix`` (single_topic), ``prefix_00`` … ``prefix_15`` (per_topic) or all
    the one scan topic (scan)."""
    if layout == "single_topic":
        return [prefix] * N_SONARS
    if layout == "scan":
        return [scan_topic(prefix)] * N_SONARS
    return [f"{prefix}_{i:02d}" for i in range(N_SONARS)]


class FrameIndex:
    """frame_id → transducer index, for sonar on one topic; a namespaced frame (``robot1/sonar_03``) is
    the same transducer as ``sonar_03``."""

    def __init__(self, frame_ids: Iterable[str]):
        self.index = {fid: i for i, fid in enumerate(frame_ids)}

    def __call__(self, frame_id: str) -> int | None:
        i = self.index.get(frame_id)
        return self.index.get(unprefixed(frame_id)) if i is None else i


# --------------------------------------------------------------------------------------------------
# Reading messages


def reading(msg: Any) -> float:
    """One sonar reading in metres (float32 → float64), REP 117: +inf → max_range, −inf → min_range.

    NaN (an invalid measurement) stays NaN; the consumer drops the cycle.
    """
    r = float(msg.range)
    if math.isinf(r):
        return float(msg.max_range) if r > 0 else float(msg.min_range)
    return r


def scan_readings(msg: Any) -> list[float]:
    """The readings of a ring ``LaserScan`` in metres, REP 117 as :func:`reading`: +inf → range_max,
    −inf → range_min, NaN stays NaN (the consumer drops the cycle)."""
    hi, lo = float(msg.range_max), float(msg.range_min)
    out = []
    for r in msg.ranges:
        r = float(r)
        out.append((hi if r > 0 else lo) if math.isinf(r) else r)
    return out


def bumper_pressed(msg: Any) -> bool:
    """Contact from a ``sensor_msgs/Range`` (REP 117 fixed-distance ranger: anything but a reading beyond
    max_range = contact, NaN included, to fail safe) or a ``std_msgs/Bool``."""
    if hasattr(msg, "max_range"):
        return not (float(msg.range) > float(msg.max_range))
    return bool(msg.data)


def pose_of(msg_pose: Any) -> Pose:
    """geometry_msgs/Pose → core Pose (yaw through :func:`rlga_ros.core.wire.quaternion_to_yaw`)."""
    o = msg_pose.orientation
    return Pose(float(msg_pose.position.x), float(msg_pose.position.y), quaternion_to_yaw(o.x, o.y, o.z, o.w))


def odom_value(msg: Any) -> tuple[Pose, tuple[float, float]]:
    """``nav_msgs/Odometry`` → (pose, (v, w)): the sim puts the command a period was driven with in the twist."""
    tw = msg.twist.twist
    return pose_of(msg.pose.pose), (float(tw.linear.x), float(tw.angular.z))


def state_of(msg: Any) -> int | None:
    """The state index in a ``state`` message, or None if it is not a well-formed one."""
    if len(msg.position) != 1 or (msg.name and msg.name[0] != STATE_JOINT):
        return None
    s = float(msg.position[0])
    if not (math.isfinite(s) and s >= 0 and s.is_integer()):
        return None
    return int(s)


# --------------------------------------------------------------------------------------------------
# Cycle assembly from messages (the assemblers themselves: rlga_ros.core.cycles)


def add_reading(assembler: Any, msg: Any, index: int, now: float | None = None) -> Cycle | None:
    """Feed one ``Range`` of transducer ``index`` to ``assembler``; the cycle it completes, if any."""
    return assembler.add_range(stamp_ns(msg.header.stamp), index, reading(msg), now)


def add_extra(assembler: Any, msg: Any, key: str, value: Any) -> Cycle | None:
    """Feed ``value`` (bumper, odometry, state) of the stamped ``msg`` to ``assembler`` by its stamp."""
    return assembler.add(stamp_ns(msg.header.stamp), key, value)
