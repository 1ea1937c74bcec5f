"""The few messages the encoder and learner take every cycle, read straight from their CDR bytes (no ROS).

Why: rclpy turns every received message into Python message objects, nested ones several times over
(an ``Odometry`` is ~30 objects and ~40 µs of CPU), and in the lock-step graph that is a large part of
a cycle's cost. The nodes subscribe these topics ``raw`` and read only what the topic contract's readers
(:mod:`rlga_ros.core.contract`) use, into small read-only views with the same attribute names, so the
contract's functions (``stamp_ns``, ``scan_readings``, ``reading``, ``bumper_pressed``, ``odom_value``,
``state_of``) apply unchanged. Values are bit-identical to rclpy's: float32 fields widen to the same
Python floats, float64 are the same doubles (``test/test_cdr.py`` compares both on random messages).

Format: a 4-byte encapsulation header (``00 01`` little-endian CDR, ``00 00`` big-endian) and the
body, each primitive aligned to its size from the body's start; a string is a uint32 length (with the
NUL) and its bytes; a sequence a uint32 count and its elements. Anything else (another encapsulation,
a short buffer) raises :class:`CdrError`; the nodes then let rclpy deserialise the message.
"""

from __future__ import annotations

import struct
from typing import NamedTuple

__all__ = ["CdrError", "laser_scan", "range_msg", "odometry", "joint_state", "twist"]


class CdrError(ValueError):
    """Bytes this reader does not handle (the caller falls back to rclpy's deserialisation)."""


class Stamp(NamedTuple):
    sec: int
    nanosec: int


class Header(NamedTuple):
    stamp: Stamp
    frame_id: str


class ScanView(NamedTuple):
    header: Header
    range_min: float
    range_max: float
    ranges: tuple[float, ...]


class RangeView(NamedTuple):
    header: Header
    radiation_type: int
    field_of_view: float
    min_range: float
    max_range: float
    range: float


class JointStateView(NamedTuple):
    header: Header
    name: list[str]
    position: tuple[float, ...]


class Vector3(NamedTuple):
    x: float
    y: float
    z: float


class Quaternion(NamedTuple):
    x: float
    y: float
    z: float
    w: float


class Pose(NamedTuple):
    position: Vector3
    orientation: Quaternion


class Twist(NamedTuple):
    linear: Vector3
    angular: Vector3


class _WithCovariance(NamedTuple):
    pose: Pose | None = None
    twist: Twist | None = None


class OdometryView(NamedTuple):
    header: Header
    child_frame_id: str
    pose: _WithCovariance
    twist: _WithCovariance


_ENDIAN = {b"\x00\x01": "<", b"\x00\x00": ">"}
_S = {(e, f): struct.Struct(e + f) for e in "<>" for f in ("iI", "iII", "I", "7f", "4f", "7d", "6d")}


class _Reader:
    __slots__ = ("b", "p", "e")

    def __init__(self, buf: bytes):
        e = _ENDIAN.get(bytes(buf[:2]))
        if e is None or len(buf) < 8:
            raise CdrError(f"not a CDR message (encapsulation {bytes(buf[:4]).hex()}, {len(buf)} bytes)")
        self.b, self.p, self.e = buf, 4, e

    def take(self, fmt: str, size: int, align: int):
        self.p += -(self.p - 4) % align
        try:
            v = _S[self.e, fmt].unpack_from(self.b, self.p)
        except struct.error as err:
            raise CdrError(f"short CDR message: {err}") from None
        self.p += size
        return v

    def u32(self) -> int:
        return self.take("I", 4, 4)[0]

    def byte(self) -> int:
        if self.p >= len(self.b):
            raise CdrError("short CDR message")
        self.p += 1
        return self.b[self.p - 1]

    def string(self) -> str:
        n = self.u32()
        if n == 0 or self.p + n > len(self.b):
            raise CdrError("bad CDR string")
        s = bytes(self.b[self.p : self.p + n - 1]).decode("utf-8", errors="replace")
        self.p += n
        return s

    def seq(self, kind: str, size: int) -> tuple:
        n = self.u32()
        if n == 0:
            return ()
        self.p += -(self.p - 4) % size
        if self.p + n * size > len(self.b):
            raise CdrError("bad CDR sequence")
        v = struct.unpack_from(f"{self.e}{n}{kind}", self.b, self.p)
        self.p += n * size
        return v

    def header(self) -> Header:
        """At the body's start (offset 4): stamp and frame_id in one unpack (the per-cycle hot path)."""
        try:
            sec, nanosec, n = _S[self.e, "iII"].unpack_from(self.b, 4)
        except struct.error as err:
            raise CdrError(f"short CDR message: {err}") from None
        if n == 0 or 16 + n > len(self.b):
            raise CdrError("bad CDR string")
        self.p = 16 + n
        return Header(Stamp(sec, nanosec), bytes(self.b[16 : 15 + n]).decode("utf-8", errors="replace"))


def laser_scan(buf: bytes) -> ScanView:
    """``sensor_msgs/LaserScan``: header, range_min, range_max, ranges (intensities are not read)."""
    r = _Reader(buf)
    h = r.header()
    f = r.take("7f", 28, 4)
    return ScanView(h, f[5], f[6], r.seq("f", 4))


def range_msg(buf: bytes) -> RangeView:
    """``sensor_msgs/Range`` (sonar transducers, the bumper): everything but ``variance``."""
    r = _Reader(buf)
    h = r.header()
    rad = r.byte()
    fov, lo, hi, rng = r.take("4f", 16, 4)
    return RangeView(h, rad, fov, lo, hi, rng)


def joint_state(buf: bytes) -> JointStateView:
    """``sensor_msgs/JointState``: header, name, position (velocity and effort are not read)."""
    r = _Reader(buf)
    h = r.header()
    names = [r.string() for _ in range(r.u32())]
    return JointStateView(h, names, r.seq("d", 8))


def odometry(buf: bytes) -> OdometryView:
    """``nav_msgs/Odometry``: header, child_frame_id, pose.pose, twist.twist (covariances are skipped)."""
    r = _Reader(buf)
    h = r.header()
    child = r.string()
    p = r.take("7d", 56, 8)
    r.p += 36 * 8  # pose.covariance (float64[36]; already 8-aligned)
    t = r.take("6d", 48, 8)
    if r.p + 36 * 8 > len(r.b):
        raise CdrError("short CDR message")
    pose = Pose(Vector3(p[0], p[1], p[2]), Quaternion(p[3], p[4], p[5], p[6]))
    twist = Twist(Vector3(t[0], t[1], t[2]), Vector3(t[3], t[4], t[5]))
    return OdometryView(h, child, _WithCovariance(pose=pose), _WithCovariance(twist=twist))


def twist(buf: bytes) -> Twist:
    """``geometry_msgs/Twist`` (``cmd_vel``): linear and angular."""
    r = _Reader(buf)
    t = r.take("6d", 48, 8)
    return Twist(Vector3(t[0], t[1], t[2]), Vector3(t[3], t[4], t[5]))


# --------------------------------------------------------------------------------------------------
# Writing: a message serialised once (the template), then only its changing fields overwritten


class Template:
    """The CDR bytes of one message with its variable-length parts (frame ids, names, sequence lengths)
    fixed, and the offsets of the fields a publisher changes every cycle.

    Why: a node that publishes the same message every cycle with new numbers (the sim's scan, bumper,
    odometry and ``/clock``; the encoder's state; the learner's ``cmd_vel``) need not turn Python
    message objects into C structures and serialise them each time: overwriting the numbers in the
    template's bytes gives what rclpy would serialise (the same fields; padding bytes are not
    specified by CDR and differ between serialisations: ``test/test_cdr.py``). ``kind`` names the
    layout: ``laser_scan`` (stamp, ranges), ``range`` (stamp, range), ``odometry`` (stamp, pose, twist),
    ``clock`` (stamp), ``joint_state`` (stamp, position), ``twist`` (linear, angular)."""

    __slots__ = ("buf", "e", "off", "n")

    def __init__(self, kind: str, template: bytes):
        r = _Reader(template)
        self.e, self.off, self.n = r.e, {}, 0
        if kind == "twist":
            r.p += -(r.p - 4) % 8
            self.off["twist"] = r.p
            r.p += 48
        elif kind == "clock":
            self.off["stamp"] = 4
            r.p += 8
        else:
            self.off["stamp"] = 4
            r.header()
            if kind == "laser_scan":
                r.take("7f", 28, 4)
                self.n = r.u32()
                self.off["ranges"] = r.p
                r.p += 4 * self.n
                r.seq("f", 4)  # intensities
            elif kind == "range":
                r.byte()
                r.take("4f", 16, 4)  # field_of_view, min_range, max_range, range
                self.off["range"] = r.p - 4
                r.p += 4  # variance
            elif kind == "odometry":
                r.string()
                r.take("7d", 56, 8)  # pose.pose: position, orientation
                self.off["pose"] = r.p - 56
                self.off["twist"] = r.p + 36 * 8  # after pose.covariance
                r.p = self.off["twist"] + 48 + 36 * 8
            elif kind == "joint_state":
                for _ in range(r.u32()):
                    r.string()
                self.n = r.u32()
                r.p += -(r.p - 4) % 8
                self.off["position"] = r.p
                r.p += 8 * self.n
                r.seq("d", 8)  # velocity
                r.seq("d", 8)  # effort
            else:
                raise ValueError(f"no CDR template for {kind!r}")
        if r.p > len(template):
            raise CdrError(f"short CDR template for {kind}")
        # rclpy's serialize_message may return a buffer longer than the message (JointState: 8 bytes);
        # what a publisher sends, and what a bag reader checks, is the message's own size
        self.buf = bytearray(template[: r.p])

    def stamp(self, ns: int) -> None:
        """``header.stamp`` (or a Clock's ``clock``) = ``ns`` nanoseconds (as rclpy's Time.to_msg, ns >= 0)."""
        struct.pack_into(self.e + "iI", self.buf, 4, *divmod(int(ns), 1_000_000_000))

    def floats(self, key: str, values, fmt: str = "f") -> None:
        """Overwrite ``len(values)`` float32 (``fmt='f'``) or float64 (``'d'``) at field ``key``."""
        struct.pack_into(f"{self.e}{len(values)}{fmt}", self.buf, self.off[key], *values)

    def bytes(self) -> bytes:
        return bytes(self.buf)
