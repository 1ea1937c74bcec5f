"""Map files (``config/maps/*.yaml``) -> :class:`WorldMap`: thin wall segments, start poses, door.

Maps are data, not code, so that a new environment needs no Python, and they are validated
strictly because a silently wrong map (a start inside a wall, a door that is not a gap) wastes hours
of robot learning time. Every :class:`MapError` names ``file:line`` and the problem.

Format ``rlga_map/1`` (coordinates in metres, angles in degrees where the key ends in ``_deg``)::

    format: rlga_map/1
    name: training
    description: free text
    walls:                        # polylines of thin walls; each needs >= 2 points
      - {points: [[0, 0], [10, 0], [10, 6]], closed: false}   # closed: also join last -> first
    starts:                       # [x, y, theta_deg]; at least one
      - [1.0, 0.6, 0]
    wall_side: right              # optional, default right: the side the followed wall is on
    door: {center: [x, y], width: 0.9, normal_deg: 90}  # optional; normal = heading that passes through
    start_region: [[x, y], ...]   # optional polygon (>= 3 points) of random starts, e.g. before the door
    start_heading_spread_deg: 30  # optional: random start heading = door normal ± spread (default 30)

Required keys: ``format``, ``name``, ``walls``, ``starts``. Unknown keys are errors (typos must not
be ignored). The door's frame ends (``center ± width/2`` across the normal) must lie on walls and
the opening between them must be free of walls.

The first wall is the outer boundary: a closed polyline that does not cross itself, with every other
wall, start pose, the start region and the door inside it (a robot outside the walls, or inside a
boundary that crosses itself, would learn nothing useful and sonar rays would escape to infinity).
Size caps (``MAX_*`` below) keep a hostile map from taking the machine: why these numbers is in
``config/maps/README.md``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from .errors import RlgaError
from .geometry import point_segment_distance
from .paths import maps_dir, resolve_map
from .safe_load import compose_yaml, construct_yaml, decode_utf8, read_capped

__all__ = ["FORMAT", "Pose", "Door", "WorldMap", "MapError", "load_map", "parse_map", "available_maps"]

FORMAT = "rlga_map/1"
#: Nomad200 body radius [m] used to check that starts are not inside walls
ROBOT_RADIUS = 0.24
#: extra clearance between a start pose's body and any wall [m]
START_CLEARANCE = 0.01
#: how far a door frame end may be from a wall, and how free the opening must be [m]
DOOR_TOLERANCE = 0.01

#: caps (config/maps/README.md says why): file size, segments over all walls, points of one polyline,
#: start poses, start-region vertices, |coordinate| [m]
MAX_MAP_BYTES = 1 << 20
MAX_SEGMENTS = 10_000
MAX_POINTS = 10_000
MAX_STARTS = 1_000
MAX_REGION_POINTS = 1_000
MAX_COORD = 1_000.0
#: a point this close to the outer boundary counts as on it (inner walls may end on the boundary) [m]
ON_BOUNDARY = 1e-6

_TOP_KEYS = {
    "format",
    "name",
    "description",
    "walls",
    "starts",
    "wall_side",
    "door",
    "start_region",
    "start_heading_spread_deg",
}
_REQUIRED = ("format", "name", "walls", "starts")


class MapError(RlgaError, ValueError):
    """A map file is missing or invalid; the message is ``file:line: problem``."""


@dataclass(frozen=True)
class Pose:
    """Planar pose: position [m], heading [rad] CCW from the world x axis."""

    x: float
    y: float
    theta: float


@dataclass(frozen=True)
class Door:
    """A door opening: centre [m], clear width between frame ends [m], and the pass-through heading.

    ``normal`` [rad] points from the start side to the far side: a robot with that heading, centred
    on the door, drives straight through.
    """

    center: tuple[float, float]
    width: float
    normal: float

    def frame_points(self) -> np.ndarray:
        """``(2, 2)`` the two door-frame ends: ``center ± width/2`` along the door line."""
        t = np.array([-math.sin(self.normal), math.cos(self.normal)])
        c = np.asarray(self.center, dtype=np.float64)
        return np.stack([c - 0.5 * self.width * t, c + 0.5 * self.width * t])


@dataclass(frozen=True)
class WorldMap:
    """A loaded, validated map. ``segments`` is ``(S, 4)`` float64 ``x1, y1, x2, y2`` [m]."""

    name: str
    source: str
    segments: np.ndarray = field(repr=False)
    starts: tuple[Pose, ...]
    start_region: np.ndarray | None = field(default=None, repr=False)
    door: Door | None = None
    wall_side: str = "right"
    bounds: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    description: str = ""
    start_heading_spread_deg: float = 30.0
    robot_radius: float = ROBOT_RADIUS
    outer: np.ndarray | None = field(default=None, repr=False)

    def contains(self, x: float, y: float) -> bool:
        """Is ``(x, y)`` inside the outer wall (walls.0), boundary included? (A teleport target must be.)"""
        if not (math.isfinite(x) and math.isfinite(y)):
            return False
        if self.outer is None:
            xmin, ymin, xmax, ymax = self.bounds
            return xmin <= x <= xmax and ymin <= y <= ymax
        return bool(_inside(np.asarray([[x, y]]), self.outer)[0])

    def sample_start(self, rng: np.random.Generator) -> Pose:
        """A random start: uniform in ``start_region`` (heading = door normal ± spread) if the map has
        one, else a uniformly chosen pose of ``starts``. Region samples closer than the robot radius
        (+1 cm) to a wall are redrawn."""
        if self.start_region is None:
            return self.starts[int(rng.integers(len(self.starts)))]
        poly = self.start_region
        lo, hi = poly.min(axis=0), poly.max(axis=0)
        spread = math.radians(self.start_heading_spread_deg)
        for _ in range(1000):
            x, y = rng.uniform(lo, hi)
            if not _point_in_polygon(x, y, poly):
                continue
            if point_segment_distance([[x, y]], self.segments)[0] < self.robot_radius + START_CLEARANCE:
                continue
            centre = self.door.normal if self.door is not None else rng.uniform(-math.pi, math.pi)
            theta = centre + (rng.uniform(-spread, spread) if self.door is not None else 0.0)
            return Pose(float(x), float(y), float(math.remainder(theta, 2 * math.pi)))
        raise RuntimeError(f"{self.source}: no free start found in start_region after 1000 draws")


def _point_in_polygon(x: float, y: float, poly: np.ndarray) -> bool:
    """Even-odd rule (ray casting to +x)."""
    inside = False
    n = len(poly)
    for i in range(n):
        x1, y1 = poly[i]
        x2, y2 = poly[(i + 1) % n]
        if (y1 > y) != (y2 > y) and x < x1 + (y - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def _crosses(a: np.ndarray, b: np.ndarray, seg: np.ndarray, eps: float = 1e-9) -> bool:
    """Does segment ``a-b`` touch or cross any of ``seg`` (collinear overlaps included)?"""
    return bool(np.any(_crossing_mask(a, b, seg, eps)))


def _crossing_mask(a: np.ndarray, b: np.ndarray, seg: np.ndarray, eps: float = 1e-9) -> np.ndarray:
    """Per segment of ``seg``: does ``a-b`` touch or cross it (collinear overlaps included)?"""
    p, q = seg[:, 0:2], seg[:, 2:4]

    def orient(u, v, w):
        return (v[..., 0] - u[..., 0]) * (w[..., 1] - u[..., 1]) - (v[..., 1] - u[..., 1]) * (w[..., 0] - u[..., 0])

    def on_seg(u, v, w):  # w within the bounding box of u-v (used when collinear)
        return (
            (np.minimum(u[..., 0], v[..., 0]) - eps <= w[..., 0])
            & (w[..., 0] <= np.maximum(u[..., 0], v[..., 0]) + eps)
            & (np.minimum(u[..., 1], v[..., 1]) - eps <= w[..., 1])
            & (w[..., 1] <= np.maximum(u[..., 1], v[..., 1]) + eps)
        )

    A, B = np.broadcast_to(a, p.shape), np.broadcast_to(b, p.shape)
    o1, o2, o3, o4 = orient(A, B, p), orient(A, B, q), orient(p, q, A), orient(p, q, B)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((np.abs(o1) <= eps) & on_seg(A, B, p))
        | ((np.abs(o2) <= eps) & on_seg(A, B, q))
        | ((np.abs(o3) <= eps) & on_seg(p, q, A))
        | ((np.abs(o4) <= eps) & on_seg(p, q, B))
    )
    return proper | touch


def available_maps() -> list[str]:
    """Names of the shipped maps (``config/maps/*.yaml``)."""
    d = maps_dir()
    return sorted(p.stem for p in d.glob("*.yaml")) if d.is_dir() else []


def load_map(name_or_path: str | Path, robot_radius: float = ROBOT_RADIUS) -> WorldMap:
    """Load and validate a map by bare name (``"training"``) or path; raises :class:`MapError`."""
    path = resolve_map(name_or_path)
    if not path.exists():
        names = ", ".join(available_maps()) or "(none)"
        raise MapError(
            f"{path}: map file not found (from {str(name_or_path)!r}); available maps in {maps_dir()}: {names}"
        )
    data = read_capped(path, MAX_MAP_BYTES, "map file", MapError)
    return parse_map(decode_utf8(data, str(path), MapError), str(path), robot_radius=robot_radius)


# -- parsing -------------------------------------------------------------------------------------


class _Doc:
    """YAML data plus the source line of every key and item (from the composed node tree)."""

    def __init__(self, text: str, source: str) -> None:
        self.source = source
        # aliases, depth, expanded size and bytes checked before anything is built (safe_load)
        node = compose_yaml(text, source, max_bytes=MAX_MAP_BYTES, error=MapError, precheck=_check_counts)
        self.data = construct_yaml(node, source, error=MapError)
        self.lines: dict[tuple, int] = {}
        self.key_lines: dict[tuple, int] = {}
        if node is not None:
            self._index(node, ())

    def _index(self, node: yaml.Node, path: tuple) -> None:
        self.lines[path] = node.start_mark.line + 1
        if isinstance(node, yaml.MappingNode):
            for k, v in node.value:
                key = k.value if isinstance(k, yaml.ScalarNode) else None
                self.key_lines[path + (key,)] = k.start_mark.line + 1
                self._index(v, path + (key,))
        elif isinstance(node, yaml.SequenceNode):
            for i, v in enumerate(node.value):
                self._index(v, path + (i,))

    def line(self, path: tuple, key: bool = False) -> int:
        """Line of ``path`` (its key if ``key``), else of the nearest enclosing node."""
        if key and path in self.key_lines:
            return self.key_lines[path]
        while path not in self.lines and path:
            path = path[:-1]
        return self.lines.get(path, 1)

    def error(self, path: tuple, problem: str, key: bool = False) -> MapError:
        where = ".".join(str(p) for p in path) or "document"
        if len(problem) > 400:  # a huge value quoted in the message stays one readable line
            problem = problem[:400] + f"... ({len(problem)} characters)"
        return MapError(f"{self.source}:{self.line(path, key)}: {where}: {problem}")


def _check_counts(node: yaml.Node | None, source: str) -> None:
    """Wall, point and start counts checked on the node graph, before any Python object is built."""
    if not isinstance(node, yaml.MappingNode):
        return
    top = {k.value: v for k, v in node.value if isinstance(k, yaml.ScalarNode)}
    walls, starts = top.get("walls"), top.get("starts")
    if isinstance(walls, yaml.SequenceNode):
        points = 0
        for w in walls.value:
            if isinstance(w, yaml.MappingNode):
                for k, v in w.value:
                    if isinstance(k, yaml.ScalarNode) and k.value == "points" and isinstance(v, yaml.SequenceNode):
                        points += len(v.value)
        if len(walls.value) > MAX_SEGMENTS or points > MAX_SEGMENTS + len(walls.value):
            raise MapError(
                f"{source}:{walls.start_mark.line + 1}: walls: {len(walls.value)} walls with {points} "
                f"points: more than the {MAX_SEGMENTS} segments a map may have"
            )
    if isinstance(starts, yaml.SequenceNode) and len(starts.value) > MAX_STARTS:
        raise MapError(
            f"{source}:{starts.start_mark.line + 1}: starts: {len(starts.value)} start poses, more than {MAX_STARTS}"
        )


def _number(doc: _Doc, value: Any, path: tuple) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise doc.error(path, f"expected a number, got {value!r}")
    try:
        x = float(value)
    except OverflowError:
        raise doc.error(path, f"number too large (an integer of {len(str(abs(value)))} digits)") from None
    if not math.isfinite(x):
        raise doc.error(path, f"expected a finite number, got {value!r}")
    return x


def _coord(doc: _Doc, value: Any, path: tuple) -> float:
    x = _number(doc, value, path)
    if abs(x) > MAX_COORD:
        raise doc.error(
            path,
            f"coordinate {x:g} m is beyond the ±{MAX_COORD:g} m limit (sonar and physics "
            f"lose precision far from the origin)",
        )
    return x


def _point(doc: _Doc, value: Any, path: tuple) -> tuple[float, float]:
    if not isinstance(value, list) or len(value) != 2:
        raise doc.error(path, f"expected a point [x, y], got {value!r}")
    return _coord(doc, value[0], path + (0,)), _coord(doc, value[1], path + (1,))


def _check_keys(doc: _Doc, value: dict, path: tuple, allowed: set[str], required: tuple[str, ...]) -> None:
    for k in value:
        if k not in allowed:
            raise doc.error(path + (k,), f"unknown key {k!r} (allowed: {', '.join(sorted(allowed))})", key=True)
    for k in required:
        if k not in value:
            raise doc.error(path, f"missing required key {k!r}")


def parse_map(text: str, source: str = "<string>", robot_radius: float = ROBOT_RADIUS) -> WorldMap:
    """Parse and validate map YAML ``text``; ``source`` (a path) is used in error messages."""
    doc = _Doc(text, source)
    data = doc.data
    if not isinstance(data, dict):
        raise MapError(
            f"{source}:{doc.line(())}: document: expected a mapping with keys "
            f"{', '.join(_REQUIRED)}, got {type(data).__name__}"
        )
    _check_keys(doc, data, (), _TOP_KEYS, ())
    if "format" not in data:
        raise doc.error((), f"missing required key 'format' (expected {FORMAT!r})")
    if data["format"] != FORMAT:
        raise doc.error(("format",), f"unknown format/version {data['format']!r}, expected {FORMAT!r}")
    _check_keys(doc, data, (), _TOP_KEYS, _REQUIRED)

    name = data["name"]
    if not isinstance(name, str) or not name:
        raise doc.error(("name",), f"expected a non-empty string, got {name!r}")
    description = data.get("description", "")
    if description is None:
        description = ""
    if not isinstance(description, str):
        raise doc.error(("description",), f"expected a string, got {description!r}")

    segments, seg_paths, outer = _parse_walls(doc, data["walls"])
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    _check_outer(doc, outer, seg, seg_paths)

    starts = _parse_starts(doc, data["starts"], seg, robot_radius, outer)

    wall_side = data.get("wall_side", "right")
    if wall_side not in ("right", "left"):
        raise doc.error(("wall_side",), f"expected 'right' or 'left', got {wall_side!r}")

    door = _parse_door(doc, data["door"], seg) if "door" in data else None
    if door is not None and not _inside(np.asarray([door.center]), outer)[0]:
        raise doc.error(("door",), f"door centre {list(door.center)} is outside the outer wall (walls.0)")

    region = None
    if "start_region" in data:
        region = _parse_region(doc, data["start_region"], door)
        out = ~_inside(region, outer)
        if out.any():
            i = int(np.flatnonzero(out)[0])
            raise doc.error(
                ("start_region", i), f"start_region point {region[i].tolist()} is outside the outer wall (walls.0)"
            )
    spread = 30.0
    if "start_heading_spread_deg" in data:
        spread = _number(doc, data["start_heading_spread_deg"], ("start_heading_spread_deg",))
        if not 0.0 <= spread <= 180.0:
            raise doc.error(("start_heading_spread_deg",), f"must be in [0, 180], got {spread}")

    pts = seg.reshape(-1, 2)
    bounds = (float(pts[:, 0].min()), float(pts[:, 1].min()), float(pts[:, 0].max()), float(pts[:, 1].max()))
    seg.setflags(write=False)
    outer.setflags(write=False)
    if region is not None:
        region.setflags(write=False)
    return WorldMap(
        name=name,
        source=source,
        segments=seg,
        starts=starts,
        start_region=region,
        door=door,
        wall_side=wall_side,
        bounds=bounds,
        description=description,
        start_heading_spread_deg=spread,
        robot_radius=robot_radius,
        outer=outer,
    )


def _parse_walls(doc: _Doc, walls: Any) -> tuple[list[tuple[float, ...]], list[tuple]]:
    if not isinstance(walls, list) or not walls:
        raise doc.error(("walls",), "expected a non-empty list of polylines {points: [[x, y], ...], closed: bool}")
    n_points = sum(len(w["points"]) for w in walls if isinstance(w, dict) and isinstance(w.get("points"), list))
    if n_points > MAX_SEGMENTS + len(walls) or len(walls) > MAX_SEGMENTS:
        raise doc.error(
            ("walls",),
            f"{len(walls)} walls with {n_points} points: more than the {MAX_SEGMENTS} segments a map may have",
        )
    segments, paths = [], []
    outer = None
    for i, wall in enumerate(walls):
        wp = ("walls", i)
        if not isinstance(wall, dict):
            raise doc.error(wp, f"expected a mapping {{points: [...], closed: bool}}, got {wall!r}")
        _check_keys(doc, wall, wp, {"points", "closed"}, ("points",))
        closed = wall.get("closed", False)
        if not isinstance(closed, bool):
            raise doc.error(wp + ("closed",), f"expected true or false, got {closed!r}")
        points = wall["points"]
        if not isinstance(points, list):
            raise doc.error(wp + ("points",), f"expected a list of points, got {points!r}")
        if len(points) < 2:
            raise doc.error(wp + ("points",), f"a polyline needs at least 2 points, got {len(points)}")
        if len(points) > MAX_POINTS:
            raise doc.error(wp + ("points",), f"{len(points)} points, more than {MAX_POINTS}")
        pts = [_point(doc, p, wp + ("points", j)) for j, p in enumerate(points)]
        n = len(pts)
        pairs = [(j, j + 1) for j in range(n - 1)]
        if i == 0 and not closed:
            raise doc.error(
                wp,
                "the first wall is the outer boundary and must be closed (closed: true); "
                "an open boundary lets the robot and the sonar out of the map",
            )
        if closed:
            if n < 3:
                raise doc.error(wp + ("points",), f"a closed polyline needs at least 3 points, got {n}")
            pairs.append((n - 1, 0))
        if i == 0:
            outer = np.asarray(pts, dtype=np.float64)
        for a, b in pairs:
            (x1, y1), (x2, y2) = pts[a], pts[b]
            if math.hypot(x2 - x1, y2 - y1) <= 1e-9:
                raise doc.error(wp + ("points", b), f"zero-length segment: point {b} repeats point {a} {list(pts[a])}")
            segments.append((x1, y1, x2, y2))
            paths.append(wp + ("points", b))
    if len(segments) > MAX_SEGMENTS:
        raise doc.error(("walls",), f"{len(segments)} wall segments, more than {MAX_SEGMENTS}")
    return segments, paths, outer


def _check_outer(doc: _Doc, outer: np.ndarray, seg: np.ndarray, seg_paths: list[tuple]) -> None:
    """The outer boundary (walls.0) is a simple polygon with non-zero area and holds every other wall."""
    crossing = _self_crossing(outer)
    if crossing is not None:
        i, j = crossing
        n = len(outer)
        raise doc.error(
            ("walls", 0),
            f"the outer wall crosses itself: segment {i}-{(i + 1) % n} "
            f"{outer[i].tolist()}->{outer[(i + 1) % n].tolist()} meets segment "
            f"{j}-{(j + 1) % n} {outer[j].tolist()}->{outer[(j + 1) % n].tolist()}",
        )
    x, y = outer[:, 0], outer[:, 1]
    if abs(0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))) < 1e-6:
        raise doc.error(("walls", 0), "the outer wall encloses no area")
    inner = seg[len(outer) :].reshape(-1, 2)
    if len(inner):
        out = ~_inside(inner, outer)
        if out.any():
            k = int(np.flatnonzero(out)[0])
            wall = seg_paths[len(outer) + k // 2][:2]
            raise doc.error(wall, f"wall point {inner[k].tolist()} is outside the outer wall (walls.0)")


def _inside(points: np.ndarray, poly: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Even-odd rule for many points at once; points on the boundary (within ON_BOUNDARY) count as inside."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    a, b = poly, np.roll(poly, -1, axis=0)
    out = np.zeros(len(points), dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        for s in range(0, len(points), chunk):
            px, py = points[s : s + chunk, 0:1], points[s : s + chunk, 1:2]
            straddle = (a[:, 1] > py) != (b[:, 1] > py)
            xcross = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / (b[:, 1] - a[:, 1])
            out[s : s + chunk] = (np.count_nonzero(straddle & (px < xcross), axis=1) % 2) == 1
    rest = np.flatnonzero(~out)
    if len(rest):
        edges = np.concatenate([a, b], axis=1)
        out[rest] = point_segment_distance(points[rest], edges) <= ON_BOUNDARY
    return out


def _self_crossing(poly: np.ndarray, eps: float = 1e-9) -> tuple[int, int] | None:
    """First pair (i, j) of edges of the closed polygon ``poly`` that cross or touch, apart from the
    shared corner of neighbours (neighbours folding back over each other count). Bounding boxes sorted
    by x prune the pairs: about 0.1 s for 10,000 edges."""
    n = len(poly)
    a, b = poly, np.roll(poly, -1, axis=0)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    d = b - a
    order = np.argsort(lo[:, 0], kind="stable")
    lo_x_sorted = lo[order, 0]
    for i in range(n):
        k = int(np.searchsorted(lo_x_sorted, hi[i, 0] + eps, side="right"))
        cand = order[:k]
        cand = cand[
            (cand > i)
            & (hi[cand, 0] >= lo[i, 0] - eps)
            & (hi[cand, 1] >= lo[i, 1] - eps)
            & (lo[cand, 1] <= hi[i, 1] + eps)
        ]
        if not len(cand):
            continue
        nb = (cand == i + 1) | ((i == 0) & (cand == n - 1))
        for j in cand[nb]:  # neighbours: only a fold-back (collinear, opposite) is a crossing
            cross = d[i, 0] * d[j, 1] - d[i, 1] * d[j, 0]
            if abs(cross) <= eps * max(1.0, float(np.hypot(*d[i]) * np.hypot(*d[j]))) and float(d[i] @ d[j]) < 0:
                return i, int(j)
        others = cand[~nb]
        if len(others):
            hits = _crossing_mask(a[i], b[i], np.concatenate([a[others], b[others]], axis=1), eps)
            if hits.any():
                return i, int(others[np.flatnonzero(hits)[0]])
    return None


def _parse_starts(doc: _Doc, starts: Any, seg: np.ndarray, robot_radius: float, outer: np.ndarray) -> tuple[Pose, ...]:
    if not isinstance(starts, list) or not starts:
        raise doc.error(("starts",), "expected a non-empty list of [x, y, theta_deg]")
    if len(starts) > MAX_STARTS:
        raise doc.error(("starts",), f"{len(starts)} start poses, more than {MAX_STARTS}")
    poses = []
    for i, s in enumerate(starts):
        sp = ("starts", i)
        if not isinstance(s, list) or len(s) != 3:
            raise doc.error(sp, f"expected [x, y, theta_deg], got {s!r}")
        x, y = _coord(doc, s[0], sp + (0,)), _coord(doc, s[1], sp + (1,))
        th = _number(doc, s[2], sp + (2,))
        if abs(th) > 3600:
            raise doc.error(sp + (2,), f"heading {th:g} deg: expected a value in [-3600, 3600]")
        if not _inside(np.asarray([[x, y]]), outer)[0]:
            raise doc.error(sp, f"start pose ({x}, {y}) is outside the outer wall (walls.0)")
        dist = float(point_segment_distance([[x, y]], seg)[0])
        if dist < robot_radius + START_CLEARANCE:
            raise doc.error(
                sp,
                f"start pose ({x}, {y}) is inside a wall: its centre is {dist:.3f} m from the "
                f"nearest wall, needs >= robot radius {robot_radius} + {START_CLEARANCE} m",
            )
        poses.append(Pose(x, y, math.remainder(math.radians(th), 2 * math.pi)))
    return tuple(poses)


def _parse_door(doc: _Doc, door: Any, seg: np.ndarray) -> Door:
    dp = ("door",)
    if not isinstance(door, dict):
        raise doc.error(dp, f"expected a mapping {{center: [x, y], width: w, normal_deg: a}}, got {door!r}")
    _check_keys(doc, door, dp, {"center", "width", "normal_deg"}, ("center", "width", "normal_deg"))
    center = _point(doc, door["center"], dp + ("center",))
    width = _number(doc, door["width"], dp + ("width",))
    if width <= 0.0:
        raise doc.error(dp + ("width",), f"door width must be > 0, got {width}")
    if width > 2 * MAX_COORD:
        raise doc.error(dp + ("width",), f"door width {width:g} m is beyond the {2 * MAX_COORD:g} m limit")
    normal = math.remainder(math.radians(_number(doc, door["normal_deg"], dp + ("normal_deg",))), 2 * math.pi)
    d = Door(center=center, width=width, normal=normal)
    ends = d.frame_points()
    gap = point_segment_distance(ends, seg)
    if np.any(gap > DOOR_TOLERANCE):
        raise doc.error(
            dp,
            f"door is not on a wall gap: frame end(s) {np.round(ends[gap > DOOR_TOLERANCE], 3).tolist()} "
            f"are {np.round(gap.max(), 3)} m from the nearest wall (center {list(center)}, "
            f"width {width}, normal_deg {math.degrees(normal):.1f})",
        )
    a, b = ends[0], ends[1]
    shrink = (b - a) / width * DOOR_TOLERANCE
    if _crosses(a + shrink, b - shrink, seg):
        raise doc.error(
            dp, f"door is not on a wall gap: a wall crosses the opening between {np.round(ends, 3).tolist()}"
        )
    return d


def _parse_region(doc: _Doc, region: Any, door: Door | None) -> np.ndarray:
    rp = ("start_region",)
    if not isinstance(region, list) or len(region) < 3:
        raise doc.error(rp, f"expected a polygon of >= 3 points [[x, y], ...], got {region!r}")
    if len(region) > MAX_REGION_POINTS:
        raise doc.error(rp, f"{len(region)} points, more than {MAX_REGION_POINTS}")
    poly = np.array([_point(doc, p, rp + (i,)) for i, p in enumerate(region)], dtype=np.float64)
    x, y = poly[:, 0], poly[:, 1]
    area = 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1)))
    if abs(area) < 1e-6:
        raise doc.error(rp, "start_region polygon has zero area")
    if door is not None:
        n = np.array([math.cos(door.normal), math.sin(door.normal)])
        if float((poly.mean(axis=0) - np.asarray(door.center)) @ n) >= 0.0:
            raise doc.error(rp, "start_region is not on the start side of the door (behind it along normal_deg)")
    return poly
