"""Coordinate frames of the robot (REP 103 axes, REP 105 names) and the shapes a viewer draws.

Why here and not in a node: the sim (markers), the recorder (``/tf_static``, ``/tf`` in bags) and
``rlga bag render`` must place the same 16 transducers the simulator fires from, so the mounts come
from :class:`~rlga_ros.core.sonar.SonarConfig` in one place.

Frames: ``odom`` (the sim's world frame: ground truth, so it never drifts, and a teleport is a jump of
``odom → base_link``), ``base_link`` (robot centre, x forward, y left, z up), ``sonar_00`` …
``sonar_15`` (transducer *i* on the body circle at *i*·360/16° CCW from the front, x along its beam),
``bumper`` (= ``base_link``: a ring round the whole body). With a namespace every name gets the prefix
``ns/`` (``robot1/base_link``; :func:`prefixed`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .sonar import SonarConfig

ODOM = "odom"
BASE = "base_link"
BUMPER = "bumper"


def prefixed(frame: str, prefix: str = "") -> str:
    """``frame`` under a namespace prefix (``robot1`` → ``robot1/base_link``; '' or '/' → unchanged)."""
    prefix = prefix.strip("/")
    return f"{prefix}/{frame}" if prefix else frame


@dataclass(frozen=True)
class Mount:
    """A child frame fixed in its parent: translation [m] and yaw [rad] (planar robot, z = 0)."""

    parent: str
    child: str
    x: float
    y: float
    yaw: float


def sonar_mounts(cfg: SonarConfig, frame_ids: list[str], base: str = BASE) -> list[Mount]:
    """``base → frame_ids[i]``: transducer ``i`` at ``mount_radius`` on angle ``i·2π/n``, facing out."""
    n = len(frame_ids)
    out = []
    for i, fid in enumerate(frame_ids):
        a = i * 2.0 * math.pi / n
        out.append(Mount(base, fid, cfg.mount_radius * math.cos(a), cfg.mount_radius * math.sin(a), a))
    return out


def static_mounts(cfg: SonarConfig, frame_ids: list[str], base: str = BASE, bumper: str = BUMPER) -> list[Mount]:
    """Everything ``/tf_static`` carries: the 16 transducers and the bumper ring."""
    return sonar_mounts(cfg, frame_ids, base) + [Mount(base, bumper, 0.0, 0.0, 0.0)]


def yaw_quaternion(yaw: float) -> tuple[float, float, float, float]:
    """(x, y, z, w) of a rotation about z."""
    return 0.0, 0.0, math.sin(yaw / 2.0), math.cos(yaw / 2.0)


def cone_points(fov: float, r: float, segments: int = 4) -> list[tuple[float, float]]:
    """A sonar cone of range ``r`` in its own frame as a triangle fan: 3 points per triangle."""
    r = max(float(r), 0.0)
    edge = [
        (r * math.cos(-fov / 2 + fov * k / segments), r * math.sin(-fov / 2 + fov * k / segments))
        for k in range(segments + 1)
    ]
    pts: list[tuple[float, float]] = []
    for a, b in zip(edge, edge[1:]):
        pts += [(0.0, 0.0), a, b]
    return pts


def circle_points(radius: float, n: int = 24) -> list[tuple[float, float]]:
    """A closed polyline round ``radius`` (n + 1 points, first = last): the robot footprint."""
    return [(radius * math.cos(2 * math.pi * k / n), radius * math.sin(2 * math.pi * k / n)) for k in range(n + 1)]
