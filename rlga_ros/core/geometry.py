"""Vectorised ray / segment geometry (numpy only).

The sonar model casts ~80 rays per control period against ~60 wall segments, tens of thousands of
times per learning run, so the intersection is written as dense matrix algebra: every quantity the
ray/segment test needs is *linear* in a small per-ray feature vector ``[rx, ry, ox, oy, o×r, 1]``,
hence one ``(R, 6) @ (6, 3S)`` matrix product yields, for all pairs at once, the denominator and the
two numerators of the classic parametric solution. For a rigid fan of rays (the sonar ring in the
robot frame) the pose enters as a 6×6 matrix, so even the per-ray features are precomputed.

Conventions: a segment is ``(x1, y1, x2, y2)`` [m]; directions are unit vectors; a ray hits a
segment at distance ``s >= 0`` along the ray with segment parameter ``t`` in ``[0, 1]`` (both
endpoints included, so rays through a corner are never lost between two walls).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["RayHits", "SegmentSet", "RayFan", "ray_segment_intersections", "point_segment_distance"]

#: per precision: TINY is added to every denominator (|den| <= 1) so 1/den stays finite; BIG scales the
#: "outside the segment / behind the origin" penalty far beyond any distance without overflowing
_CONST = {"float64": (1e-200, 1e20), "float32": (1e-20, 1e12)}
#: keys at or above this are "no hit" (penalties are >= BIG * ulp(1), i.e. >= ~1e4 m)
_MISS = 1e3
MISS = _MISS


class RayHits(NamedTuple):
    """Nearest hit per ray; unpacks as ``dist, seg_index, cos_incidence``."""

    #: ``(R,)`` float64 distance along the ray [m], ``np.inf`` where the ray hits nothing
    dist: np.ndarray
    #: ``(R,)`` int64 index of the segment hit, ``-1`` where nothing is hit
    seg_index: np.ndarray
    #: ``(R,)`` float64 ``|cos|`` of the angle between ray and segment normal (1 = head-on, 0 = grazing);
    #: 0 where nothing is hit
    cos_incidence: np.ndarray


def _as_segments(segments: ArrayLike) -> np.ndarray:
    seg = np.asarray(segments, dtype=np.float64)
    if seg.ndim != 2 or seg.shape[1] != 4:
        raise ValueError(f"segments: expected shape (S, 4), got {seg.shape}")
    if not np.all(np.isfinite(seg)):
        raise ValueError("segments: coordinates must be finite")
    return seg


def _features(origins: np.ndarray, directions: np.ndarray) -> np.ndarray:
    """``(6, R)`` ray features ``[rx, ry, ox, oy, o×r, 1]``: everything below is linear in them."""
    F = np.empty((6, origins.shape[0]))
    F[0:2] = directions.T
    F[2:4] = origins.T
    F[4] = origins[:, 0] * directions[:, 1] - origins[:, 1] * directions[:, 0]
    F[5] = 1.0
    return F


def _check_rays(origins: ArrayLike, directions: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    o = np.asarray(origins, dtype=np.float64)
    r = np.asarray(directions, dtype=np.float64)
    if o.ndim != 2 or o.shape[1] != 2 or r.shape != o.shape:
        raise ValueError(f"origins and directions: expected equal shapes (R, 2), got {o.shape} and {r.shape}")
    return o, r


class SegmentSet:
    """Wall segments with everything the ray test needs precomputed once per map.

    ``dtype`` is the arithmetic precision of the ray test: float64 (default) is exact to ~1e-12 m;
    float32 is faster and still sub-millimetre in a 20 m world (the sonar uses it).
    Degenerate case: a ray starting exactly on the line of a parallel segment reports distance 0.
    """

    def __init__(self, segments: ArrayLike, dtype: type = np.float64) -> None:
        seg = _as_segments(segments)
        if seg.shape[0] == 0:
            raise ValueError("segments: need at least one segment")
        self.segments: np.ndarray = seg
        self.p1: np.ndarray = seg[:, 0:2].copy()
        self.p2: np.ndarray = seg[:, 2:4].copy()
        self.d: np.ndarray = self.p2 - self.p1
        self.length: np.ndarray = np.hypot(self.d[:, 0], self.d[:, 1])
        if np.any(self.length <= 0.0):
            bad = int(np.flatnonzero(self.length <= 0.0)[0])
            raise ValueError(f"segments: segment {bad} has zero length")
        self.unit: np.ndarray = self.d / self.length[:, None]
        #: left-hand unit normal of each segment (direction p1 -> p2 rotated +90°)
        self.normal: np.ndarray = np.stack([-self.unit[:, 1], self.unit[:, 0]], axis=1)
        self.dtype = np.dtype(dtype)
        if self.dtype.name not in _CONST:
            raise ValueError(f"dtype: expected float32 or float64, got {self.dtype}")
        self._tiny, self._big = _CONST[self.dtype.name]
        self._nseg = seg.shape[0]
        self._Wt = np.ascontiguousarray(self._feature_matrix().T).astype(self.dtype)
        self._work: dict[int, _Workspace] = {}

    def __len__(self) -> int:
        return self._nseg

    def distance_to(self, x: float, y: float) -> float:
        """Distance [m] from the point ``(x, y)`` to the nearest segment: :func:`point_segment_distance`
        for one point with the per-segment terms precomputed (every RL-GA restart checks clearance)."""
        qx, qy = x - self.p1[:, 0], y - self.p1[:, 1]
        t = np.clip((qx * self.unit[:, 0] + qy * self.unit[:, 1]) / self.length, 0.0, 1.0)
        t *= self.length
        ex, ey = qx - t * self.unit[:, 0], qy - t * self.unit[:, 1]
        return math.sqrt(float(np.min(ex * ex + ey * ey)))

    def _feature_matrix(self) -> np.ndarray:
        """``W (6, 3S)`` so that ``features @ W = [den | num_s | num_t']`` for every segment.

        With unit segment direction u, start p and length L (standard parametric solution):
        den = r×u (= |cos| of the incidence), s = ((p-o)×u) / den, t = ((p-o)×r) / (L·den).
        The third block is pre-scaled to ``t' = BIG·(2t - 1)``: the ray misses iff ``|t'| > BIG``.
        """
        S = self._nseg
        ux, uy = self.unit[:, 0], self.unit[:, 1]
        px, py = self.p1[:, 0], self.p1[:, 1]
        k, big, tiny = 2.0 / self.length, self._big, self._tiny
        W = np.zeros((6, 3, S))
        W[0, 0], W[1, 0], W[5, 0] = uy, -ux, tiny  # den = rx*uy - ry*ux + tiny
        W[2, 1], W[3, 1], W[5, 1] = -uy, ux, px * uy - py * ux  # p×u - o×u
        # t' = BIG * (k * (p×r - o×r) - den),  p×r = px*ry - py*rx
        W[0, 2], W[1, 2], W[4, 2], W[5, 2] = big * (-k * py - uy), big * (k * px + ux), -big * k, -big * tiny
        return W.reshape(6, 3 * S)

    def _nearest(self, F: np.ndarray, w: "_Workspace") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Raw nearest hit per ray from features ``F (6, R)``, all in preallocated buffers.

        Returns ``(key, den, idx)`` in the set's dtype: ``key >= _MISS`` means no hit, ``|den|`` is the
        incidence cosine of the hit. (The sonar uses this directly; :meth:`_solve` tidies it up.)
        """
        S, big = self._nseg, self._big
        np.matmul(self._Wt, F, out=w.M)  # (3S, R): den | num_s | num_t'
        np.divide(1.0, w.M[:S], out=w.inv)
        np.multiply(w.M[S:].reshape(2, S, -1), w.inv, out=w.st)  # s | t'
        s, tt = w.st[0], w.st[1]
        # key = s where the hit is valid, else >= BIG*ulp: outside the segment (|t'| > BIG) or
        # behind the origin (s < 0; a tiny negative s only when the origin touches the segment)
        np.abs(tt, out=w.key)
        np.subtract(w.key, big, out=w.key)
        np.multiply(s, -big, out=w.tmp)
        np.maximum(w.key, w.tmp, out=w.key)
        np.maximum(w.key, s, out=w.key)
        idx = w.key.argmin(axis=0)
        flat = idx * w.n_rays + w.cols
        return w.key.ravel()[flat], w.M.ravel()[flat], idx

    def _solve(self, F: np.ndarray, w: "_Workspace") -> RayHits:
        key, den, idx = self._nearest(F, w)
        dist = np.maximum(key.astype(np.float64), 0.0)
        cos = np.minimum(np.abs(den.astype(np.float64)), 1.0)
        miss = dist >= _MISS
        if miss.any():
            dist[miss] = np.inf
            cos[miss] = 0.0
            idx[miss] = -1
        return RayHits(dist, idx, cos)

    def _workspace(self, R: int) -> "_Workspace":
        w = self._work.get(R)
        if w is None:
            w = self._work[R] = _Workspace(self._nseg, R, self.dtype)
        return w

    def intersect(self, origins: ArrayLike, directions: ArrayLike) -> RayHits:
        """Nearest hit of each ray ``origins[i] + s * directions[i]`` (``s >= 0``); see :class:`RayHits`."""
        o, r = _check_rays(origins, directions)
        w = self._workspace(o.shape[0])
        w.F[...] = _features(o, r)
        return self._solve(w.F, w)

    def cast_fan(self, fan: "RayFan", x: float, y: float, theta: float) -> RayHits:
        """Nearest hits of a rigid ray fan placed at pose ``(x, y, theta)``; see :class:`RayFan`."""
        w = self._workspace(fan.n_rays)
        return self._solve(fan.features(x, y, theta, w.F), w)

    def cast_fan_raw(self, fan: "RayFan", x: float, y: float, theta: float) -> tuple[np.ndarray, np.ndarray]:
        """Hot-path :meth:`cast_fan`: ``(dist, cos)`` in the set's dtype; ``dist >= MISS`` means no hit."""
        w = self._workspace(fan.n_rays)
        key, den, _ = self._nearest(fan.features(x, y, theta, w.F), w)
        return key, np.abs(den, out=den)


class _Workspace:
    """Preallocated scratch arrays for one (segment set, ray count): no per-call allocation."""

    def __init__(self, S: int, R: int, dt: np.dtype) -> None:
        self.n_rays = R
        self.F = np.empty((6, R), dt)
        self.M = np.empty((3 * S, R), dt)
        self.inv = np.empty((S, R), dt)
        self.st = np.empty((2, S, R), dt)
        self.key = np.empty((S, R), dt)
        self.tmp = np.empty((S, R), dt)
        self.cols = np.arange(R)


class RayFan:
    """A rigid set of rays given in a body frame (e.g. all sonar cones), cast with :meth:`SegmentSet.cast_fan`.

    World rays are ``o = p + Rot(theta) o0`` and ``r = Rot(theta) r0``; their features are a linear
    map of the body-frame features, so placing the fan costs one 6×6 matrix product.
    """

    def __init__(self, origins: ArrayLike, directions: ArrayLike, dtype: type = np.float64) -> None:
        o, r = _check_rays(origins, directions)
        self.origins, self.directions = o, r
        self.n_rays = o.shape[0]
        self.dtype = np.dtype(dtype)
        self._F0 = _features(o, r).astype(self.dtype)
        self._T = np.zeros((6, 6), dtype=self.dtype)  # features(pose) = _T @ _F0
        self._T[4, 4] = self._T[5, 5] = 1.0

    def features(self, x: float, y: float, theta: float, out: np.ndarray | None = None) -> np.ndarray:
        """``(6, R)`` world-frame ray features at pose ``(x, y, theta)``."""
        c, s = math.cos(theta), math.sin(theta)
        T = self._T
        T[0, 0], T[0, 1] = c, -s  # rx = c r0x - s r0y
        T[1, 0], T[1, 1] = s, c  # ry = s r0x + c r0y
        T[2, 2], T[2, 3], T[2, 5] = c, -s, x  # ox = c o0x - s o0y + x
        T[3, 2], T[3, 3], T[3, 5] = s, c, y  # oy = s o0x + c o0y + y
        T[4, 0], T[4, 1] = x * s - y * c, x * c + y * s  # o×r = p×(R r0) + o0×r0
        return np.matmul(T, self._F0, out=out)


def ray_segment_intersections(origins: ArrayLike, directions: ArrayLike, segments: ArrayLike | SegmentSet) -> RayHits:
    """Nearest hit of each ray against ``segments`` (array ``(S, 4)`` or a prebuilt :class:`SegmentSet`).

    Returns ``(dist (R,), seg_index (R,), cos_incidence (R,))``; build the :class:`SegmentSet` once per
    map when calling this in a loop.
    """
    segs = segments if isinstance(segments, SegmentSet) else SegmentSet(segments)
    return segs.intersect(origins, directions)


def point_segment_distance(points: ArrayLike, segments: ArrayLike | SegmentSet) -> np.ndarray:
    """``(N,)`` distance [m] from each point to the nearest of the segments (validation, tasks)."""
    segs = segments if isinstance(segments, SegmentSet) else None
    seg = segs.segments if segs is not None else _as_segments(segments)
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if seg.shape[0] == 0:
        return np.full(p.shape[0], np.inf)
    p1 = seg[None, :, 0:2]
    d = seg[None, :, 2:4] - p1
    dd = np.einsum("nsk,nsk->ns", d, d)
    q = p[:, None, :] - p1
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(dd > 0.0, np.einsum("nsk,nsk->ns", q, d) / dd, 0.0)
    t = np.clip(t, 0.0, 1.0)
    e = q - t[..., None] * d
    return np.sqrt(np.min(np.einsum("nsk,nsk->ns", e, e), axis=1))
