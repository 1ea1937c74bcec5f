"""The ring as one ``sensor_msgs/LaserScan`` of 16 ranges (``sonar_layout: scan``), beside 16 Range messages.

Why: in the graph every DDS message costs ~140 µs of CPU per cycle on each side, so the 16 Range
messages of a ring cycle are most of a lock-step cycle's cost; drivers that already pack the ring in one
message (a LaserScan relay of the Nomad's sonars, or ``ros2 topic`` bridges) need no split either. The
Range layouts stay the default: they carry each transducer's frame, field of view and variance (REP 117),
which a LaserScan cannot.

The contract of the scan (docs/TOPICS.md, "One message per ring"):

- topic ``<sonar_topic>_scan`` (default ``sonar_scan``), frame = the robot's ``base_link``;
- ``ranges[i]`` = transducer ``i``'s reading exactly as its Range would carry it (from the transducer's
  face, float32, REP 117: ``+inf`` no echo, ``-inf`` closer than ``range_min``, NaN invalid); the ring is
  ``angle_min = 0``, ``angle_increment = 2π/16`` (transducer i faces i·22.5°, counter-clockwise), so a
  viewer draws the rays from the robot's centre, short by the ring radius — use the Range layout or the
  markers to draw cones;
- ``time_increment = 0`` (one stamp per ring, as the sim's Range messages), ``scan_time`` = the period.

A scan with another number of ranges is refused with a warning (once per distinct length), not guessed.
Its topic and how it is read (:func:`~rlga_ros.core.contract.scan_topic`, ``scan_readings``) are the
ROS-free contract's, shared with ``rlga learn-offline``; this module builds and subscribes the message.
"""

from __future__ import annotations

import math
from typing import Callable

from sensor_msgs.msg import LaserScan

from ..core import cdr
from ..core.contract import N_SONARS, scan_readings, scan_topic, stamp_ns
from .messages import ns_stamp, subscribe_decoded

__all__ = ["scan_msg", "scan_readings", "scan_topic", "subscribe_scan"]


def scan_msg(ns: int, frame_id: str, range_min: float, range_max: float, period: float) -> LaserScan:
    """A reusable scan of the ring (fill ``.ranges`` with 16 values and publish)."""
    m = LaserScan()
    m.header.frame_id = frame_id
    m.header.stamp = ns_stamp(ns)
    m.angle_min = 0.0
    m.angle_increment = 2.0 * math.pi / N_SONARS
    m.angle_max = m.angle_increment * (N_SONARS - 1)
    m.time_increment = 0.0
    m.scan_time = float(period)
    m.range_min, m.range_max = float(range_min), float(range_max)
    return m


def subscribe_scan(
    node,
    topic: str,
    qos,
    on_reading: Callable[[int, int, float], None],
    on_ring: Callable[[int, list[float]], None] | None = None,
    raw: bool = False,
) -> None:
    """One LaserScan subscription that hands its 16 readings to ``on_ring(ns, values)`` in one call, or
    without ``on_ring`` each to ``on_reading(ns, index, value)``; ``raw``: read from the message's bytes
    (:func:`rlga_ros.core.cdr.laser_scan`, the same values)."""
    refused: set[int] = set()

    def cb(msg: LaserScan) -> None:
        n = len(msg.ranges)
        if n != N_SONARS:
            if n not in refused:
                refused.add(n)
                node.get_logger().warn(
                    f"ignoring LaserScan on {topic!r} with {n} ranges (a sonar ring scan has "
                    f"{N_SONARS}: sonar_layout scan, docs/TOPICS.md)"
                )
            return
        ns = stamp_ns(msg.header.stamp)
        if on_ring is not None:
            on_ring(ns, scan_readings(msg))
            return
        for i, v in enumerate(scan_readings(msg)):
            on_reading(ns, i, v)

    if raw:
        subscribe_decoded(node, LaserScan, topic, cdr.laser_scan, cb, qos)
    else:
        node.create_subscription(LaserScan, topic, cb, qos)
