"""Values as they come out of ROS messages, so headless runs see exactly what the node graph sees.

``sensor_msgs/Range.range`` is float32 and poses travel as quaternions, so a reading or a heading that
crossed DDS is not bit-identical to the simulator's float64. A learner is chaotic: one flipped encoder
state changes everything after it. The headless loop therefore passes its values through the same
conversions the messages impose (:func:`wire_ranges`, :func:`wire_pose`); then a lock-step graph and a
headless run with one seed learn the *same* Q-table, which a test checks.
"""

from __future__ import annotations

import math

import numpy as np

from .maps import Pose


def yaw_to_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation by ``yaw`` about z."""
    h = 0.5 * yaw
    return 0.0, 0.0, math.sin(h), math.cos(h)


def quaternion_to_yaw(x: float, y: float, z: float, w: float) -> float:
    """Yaw of a quaternion (any norm), in (-π, π]."""
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def wire_pose(pose: Pose) -> Pose:
    """The pose after a trip through a quaternion message."""
    return Pose(float(pose.x), float(pose.y), quaternion_to_yaw(*yaw_to_quaternion(pose.theta)))


def wire_ranges(ranges: np.ndarray) -> np.ndarray:
    """Readings after a trip through float32 ``sensor_msgs/Range.range``, back as float64."""
    return np.asarray(ranges, dtype=np.float32).astype(np.float64)
