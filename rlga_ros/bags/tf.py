"""``/tf_static`` and ``/tf`` written into a bag with rosbags' type store (no rclpy, no tf2_msgs wheel).

Why the recorder writes them instead of recording them: rclpy can only subscribe to types it can
import, and this venv has no ``tf2_msgs`` (a ROS install has; the sim then also publishes TF live).
The transforms are exactly what a TF broadcaster would have sent:

- ``/tf_static`` once, before the first recorded message: ``base_link → sonar_XX`` (the mounts of
  :func:`rlga_ros.core.frames.static_mounts`) and ``base_link → bumper``; stamp = that first log time.
- ``/tf`` for every ``odom`` message, at its log time: ``header.frame_id → child_frame_id`` with the
  message's stamp and pose (so a namespaced or remapped odometry keeps its own frame names).
"""

from __future__ import annotations

import sys

from .. import bags
from ..core import frames


def _stamp(ts, ns: int):
    return ts.types["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))


def transform(ts, stamp, parent: str, child: str, x: float, y: float, z: float, q) -> object:
    """A rosbags ``geometry_msgs/msg/TransformStamped``."""
    T = ts.types
    return T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id=parent),
        child_frame_id=child,
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z)),
            rotation=T["geometry_msgs/msg/Quaternion"](x=float(q[0]), y=float(q[1]), z=float(q[2]), w=float(q[3])),
        ),
    )


def static_message(ts, mounts: list[frames.Mount], ns: int) -> bytes:
    """CDR of a ``tf2_msgs/msg/TFMessage`` with every mount."""
    st = _stamp(ts, ns)
    msg = ts.types[bags.TF](
        transforms=[transform(ts, st, m.parent, m.child, m.x, m.y, 0.0, frames.yaw_quaternion(m.yaw)) for m in mounts]
    )
    return bytes(ts.serialize_cdr(msg, bags.TF))


def odom_message(ts, odom_cdr: bytes) -> bytes:
    """CDR of the ``TFMessage`` that an odometry message (CDR) implies: its frame → its child frame."""
    o = ts.deserialize_cdr(odom_cdr, bags.ODOM)
    p, q = o.pose.pose.position, o.pose.pose.orientation
    msg = ts.types[bags.TF](
        transforms=[
            transform(ts, o.header.stamp, o.header.frame_id, o.child_frame_id, p.x, p.y, p.z, (q.x, q.y, q.z, q.w))
        ]
    )
    return bytes(ts.serialize_cdr(msg, bags.TF))


class TfWriter:
    """Adds the two TF connections to an open rosbags ``Writer`` and writes them as messages go by."""

    def __init__(self, writer, mounts: list[frames.Mount], mode: str = "lockstep"):
        self.ts = bags.typestore()
        self.writer = writer
        self.mounts = mounts
        static_spec, tf_spec = bags.TF_TOPICS
        self.static_conn = bags.add_connection(writer, static_spec.name, static_spec, mode)
        self.tf_conn = bags.add_connection(writer, tf_spec.name, tf_spec, mode)
        self.static_done = False
        self.errors = 0

    def before(self, t: int, odom_cdr: bytes | None = None) -> None:
        """Call before writing a message at log time ``t``; ``odom_cdr`` if that message is odometry."""
        try:
            if not self.static_done:
                self.static_done = True
                self.writer.write(self.static_conn, t, static_message(self.ts, self.mounts, t))
            if odom_cdr is not None:
                self.writer.write(self.tf_conn, t, odom_message(self.ts, odom_cdr))
        except Exception as e:  # a damaged odometry message must not stop the recording of the rest
            self.errors += 1
            if self.errors == 1:
                print(f"[recorder] WARNING: could not write TF: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
