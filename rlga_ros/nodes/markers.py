"""``visualization_msgs/MarkerArray``s of the sim, for RViz / Foxglove (docs/TOPICS.md, "Viewer").

- ``map_markers`` (latched: reliable, transient local, depth 1): the map's walls as one LINE_LIST in
  ``odom`` and its start poses as small arrows; published once, so a viewer that joins late gets it.
- ``markers`` (every cycle, the cycle's stamp): the robot footprint (LINE_STRIP in ``base_link``),
  the 16 sonar cones (TRIANGLE_LIST each in its ``sonar_XX`` frame, drawn to the reading; red < 0.5 m,
  orange < 1.5 m, green farther, faint grey for no echo) and the action the period was driven with
  (ARROW in ``base_link`` to where that command takes the robot in 3 periods).

Message objects are built once and only their points, colours and stamps change per cycle; cone
points are cached per centimetre of range.
"""

from __future__ import annotations

import math

from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from ..core import frames


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=float(r), g=float(g), b=float(b), a=float(a))


def _marker(ns: str, mid: int, mtype: int, frame: str) -> Marker:
    m = Marker()
    m.header.frame_id = frame
    m.ns, m.id, m.type, m.action = ns, mid, mtype, Marker.ADD
    m.pose.orientation.w = 1.0
    m.scale.x = m.scale.y = m.scale.z = 1.0
    m.lifetime = Duration()
    return m


def map_markers(world, odom: str = frames.ODOM) -> MarkerArray:
    """Walls (LINE_LIST, 2 cm) and start poses (arrows) of a :class:`~rlga_ros.core.maps.WorldMap`."""
    walls = _marker("walls", 0, Marker.LINE_LIST, odom)
    walls.scale.x = 0.02
    walls.color = _color(0.1, 0.1, 0.1)
    walls.points = [Point(x=float(x), y=float(y)) for x1, y1, x2, y2 in world.segments for x, y in ((x1, y1), (x2, y2))]
    out = [walls]
    for i, s in enumerate(world.starts):
        a = _marker("starts", i, Marker.ARROW, odom)
        a.scale.x, a.scale.y, a.scale.z = 0.01, 0.04, 0.05
        a.color = _color(0.3, 0.3, 0.9, 0.6)
        a.points = [
            Point(x=float(s.x), y=float(s.y)),
            Point(x=float(s.x + 0.3 * math.cos(s.theta)), y=float(s.y + 0.3 * math.sin(s.theta))),
        ]
        out.append(a)
    return MarkerArray(markers=out)


class RobotMarkers:
    """The per-cycle MarkerArray: footprint, 16 cones, action arrow (reused message objects)."""

    NO_ECHO = _color(0.6, 0.6, 0.6, 0.08)

    def __init__(
        self,
        radius: float,
        sonar_frames: list[str],
        fov: float,
        max_range: float,
        period: float,
        base: str = frames.BASE,
    ):
        self.fov, self.max_range, self.period = float(fov), float(max_range), float(period)
        foot = _marker("footprint", 0, Marker.LINE_STRIP, base)
        foot.scale.x = 0.02
        foot.color = _color(0.1, 0.3, 0.8)
        foot.points = [Point(x=x, y=y) for x, y in frames.circle_points(radius)] + [Point(), Point(x=float(radius))]
        self._cones: dict[int, list] = {}
        self.cones = []
        for i, fid in enumerate(sonar_frames):
            m = _marker("sonar", i, Marker.TRIANGLE_LIST, fid)
            self.cones.append(m)
        self.action = _marker("action", 0, Marker.ARROW, base)
        self.action.scale.x, self.action.scale.y, self.action.scale.z = 0.03, 0.07, 0.08
        self.action.color = _color(0.9, 0.1, 0.6)
        self.msg = MarkerArray(markers=[foot, *self.cones, self.action])

    def _cone(self, r: float) -> list:
        """Cone points for range ``r`` rounded to 1 cm (cached: building Point objects dominated the cost)."""
        key = int(round(r * 100))
        pts = self._cones.get(key)
        if pts is None:
            pts = self._cones[key] = [Point(x=x, y=y) for x, y in frames.cone_points(self.fov, key / 100)]
        return pts

    def _cone_color(self, r: float) -> ColorRGBA:
        if not r < self.max_range - 1e-6:
            return self.NO_ECHO
        if r < 0.5:
            return _color(0.9, 0.1, 0.1, 0.45)
        if r < 1.5:
            return _color(1.0, 0.6, 0.0, 0.35)
        return _color(0.2, 0.7, 0.2, 0.25)

    def update(self, stamp, ranges, v: float, w: float) -> MarkerArray:
        """The array for one cycle: ``ranges`` [m] (inf/NaN drawn as no echo), the period's command."""
        for m, r in zip(self.cones, ranges):
            r = float(r)
            if not math.isfinite(r):
                r = self.max_range
            m.header.stamp = stamp
            m.color = self._cone_color(r)
            m.points = self._cone(min(r, self.max_range))
        # where (v, w) takes the robot in 3 periods (an arc; a straight line when w ~ 0)
        t = 3 * self.period
        if abs(w) < 1e-9:
            x, y = v * t, 0.0
        else:
            x, y = v / w * math.sin(w * t), v / w * (1 - math.cos(w * t))
        self.action.points = [Point(), Point(x=float(x), y=float(y))]
        for m in self.msg.markers:
            m.header.stamp = stamp
        return self.msg
