"""Compiled (numba) kernels of the judge's hot path: sonar ring, robot motion with wall contact, SOM
winner search, and a whole greedy rollout with its proper-control check.

Why: a convergence check or a fresh re-test is thousands of simulator steps of a *fixed* policy, and in
Python each step costs ~80 µs of numpy call overhead and pymunk wrappers (issue 12). The same
arithmetic compiled with numba (``@njit(cache=True)``: compiled once per machine, then loaded from the
cache) runs a rollout step in a few µs. The pymunk :class:`~rlga_ros.core.simulator.Simulator` stays
the reference and the sim node's physics; these kernels re-implement its model for straight walls:

- sonar: the same cones, rays, incidence rule (hard threshold without noise, the soft specular band
  with noise), Gaussian noise, specular misses and clipping as :mod:`.sonar` (float64 geometry instead
  of the reference's float32: readings agree to ~1e-5 m);
- motion: what chipmunk does with the simulator's settings — per substep the commanded velocity minus
  its component into the walls touched in the previous substep, position integrated with that velocity
  plus the contact bias velocity, circle-vs-capsule contacts (wall half-thickness ``WALL_RADIUS``), the
  bias impulse (``collision_slop``, ``collision_bias``) solved by 10 Gauss-Seidel iterations, the bumper
  set by any contact in the period;
- the wire (float32 readings, quaternion start poses), the SOM winner search, wall following's
  reinforcement and :class:`~rlga_ros.core.tasks.ProperControl` with an early stop at the first failure.

Random numbers: a rollout seeds numba's own generator (Mersenne Twister, per thread) from its run seed
(:func:`kernel_seed`) at its start, so a rollout is a pure function of (policy, start, seed). The noise
*streams* differ from the reference's numpy ``Generator``, so frames with noise are not bit-identical:
the same distributions, checked statistically (test/test_compiled.py; docs/PERFORMANCE.md).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

try:  # numba is an install requirement; a machine without it can still run everything on pymunk
    from numba import njit
    HAVE_NUMBA = True
except ImportError:  # pragma: no cover - exercised only where numba is missing
    HAVE_NUMBA = False

    def njit(*args, **kwargs):  # noqa: D103 - the plain-Python stand-in (never called for speed)
        if args and callable(args[0]):
            return args[0]
        return lambda f: f

__all__ = ["HAVE_NUMBA", "BACKENDS", "CompiledJudge", "kernel_seed", "require_numba", "supports", "warm_up"]

BACKENDS = ("pymunk", "compiled")
_MISS = 1e30          # distance of a ray that returns no echo
_TWO_PI = 2.0 * math.pi

# indices into the packed float parameter vector ``fp``
(F_MAXR, F_MINR, F_SIG_M, F_SIG_REL, F_PSPEC, F_SOFT, F_INC_LO, F_INC_W, F_COS_CRIT, F_RADIUS, F_WALL_R,
 F_SLOP, F_BIASC, F_DT, F_VMAX, F_WMAX, F_DMIN, F_DMAX, F_NEG, F_LO, F_HI, F_INV, F_LIN) = range(23)
N_FP = 23
# indices into the packed int parameter vector ``ip``
I_N, I_K, I_SUB, I_ITER, I_P, I_LIMIT, I_NFRONT = range(7)
N_IP = 7


def require_numba(key: str = "convergence.rollouts") -> None:
    """One-line error when the compiled backend is asked for on a machine without numba."""
    if not HAVE_NUMBA:
        from .config import ConfigError
        raise ConfigError(f"{key}: 'compiled' needs numba (pip install numba, pinned in "
                          f"requirements/constraints.txt); or set {key}=pymunk")


def kernel_seed(seed: int) -> int:
    """The 32-bit seed of numba's generator for a run seed of any size (``SeedSequence`` of it)."""
    return int(np.random.SeedSequence(int(seed)).generate_state(1)[0])


# --------------------------------------------------------------------------------------------------
# kernels
# --------------------------------------------------------------------------------------------------
@njit(cache=True)
def sonar_ring(seg, rays, fp, ip, x, y, th, noise, out):
    """``out[:n]`` = the ring's readings at pose (x, y, th): :meth:`SonarRing.measure_xyt` compiled.

    ``seg`` (S, 7): x1, y1, ux, uy, length, x2, y2; ``rays`` (n*k, 4): origin and direction in the robot
    frame, ray ``i*k + j`` = ray j of transducer i (all rays of a cone start at its mount), the first and
    last ray of a cone its edges. ``noise``: draw noise from numba's generator. A wall wholly outside a
    cone's wedge (both ends right of its right edge, left of its left edge, or behind the mount) is
    skipped for all its rays; the others get the exact ray test, nearest hit first (lowest index on ties)."""
    n, k = ip[I_N], ip[I_K]
    c, s = math.cos(th), math.sin(th)
    maxr, minr = fp[F_MAXR], fp[F_MINR]
    soft = noise and fp[F_SOFT] > 0.0
    inc_lo, inc_w, cos_crit = fp[F_INC_LO], fp[F_INC_W], fp[F_COS_CRIT]
    cos_lo, cos_hi = math.cos(inc_lo), math.cos(min(inc_lo + inc_w, 0.5 * math.pi))
    S = seg.shape[0]
    rx = np.empty(k)
    ry = np.empty(k)
    dbest = np.empty(k)
    cbest = np.empty(k)
    for i in range(n):
        q0 = i * k
        ox = x + c * rays[q0, 0] - s * rays[q0, 1]
        oy = y + s * rays[q0, 0] + c * rays[q0, 1]
        for j in range(k):
            rx[j] = c * rays[q0 + j, 2] - s * rays[q0 + j, 3]
            ry[j] = s * rays[q0 + j, 2] + c * rays[q0 + j, 3]
            dbest[j] = _MISS
            cbest[j] = 0.0
        mid = k // 2
        cx, cy = rx[mid], ry[mid]
        if k % 2 == 0:
            cx, cy = rx[mid - 1] + rx[mid], ry[mid - 1] + ry[mid]
        for m in range(S):
            ax, ay = seg[m, 0] - ox, seg[m, 1] - oy
            bx, by = seg[m, 5] - ox, seg[m, 6] - oy
            if rx[0] * ay - ry[0] * ax < 0.0 and rx[0] * by - ry[0] * bx < 0.0:
                continue      # right of the right edge
            if rx[k - 1] * ay - ry[k - 1] * ax > 0.0 and rx[k - 1] * by - ry[k - 1] * bx > 0.0:
                continue      # left of the left edge
            if cx * ax + cy * ay < 0.0 and cx * bx + cy * by < 0.0:
                continue      # behind the mount
            ux, uy, L = seg[m, 2], seg[m, 3], seg[m, 4]
            for j in range(k):
                den = rx[j] * uy - ry[j] * ux
                if den == 0.0:
                    continue
                dist = (ax * uy - ay * ux) / den
                if dist < 0.0 or dist >= dbest[j]:
                    continue
                t = (ax * ry[j] - ay * rx[j]) / den
                if t < 0.0 or t > L:
                    continue
                dbest[j] = dist
                cbest[j] = min(abs(den), 1.0)
        best = _MISS
        for j in range(k):
            d, cs = dbest[j], cbest[j]
            if soft:
                # p_return is 1 below the band and 0 above it: a draw only inside the band
                if cs < cos_hi:
                    d = _MISS
                elif cs < cos_lo:
                    inc = math.acos(min(max(cs, 0.0), 1.0))
                    if np.random.random() >= min(max(1.0 - (inc - inc_lo) / inc_w, 0.0), 1.0):
                        d = _MISS
            elif cs < cos_crit:
                d = _MISS
            if d < best:
                best = d
        r = best
        echo = r <= maxr
        if noise:
            rc = min(r, maxr)
            sigma = math.sqrt(fp[F_SIG_M] ** 2 + (fp[F_SIG_REL] * rc) ** 2)
            r += sigma * np.random.standard_normal()
            if fp[F_PSPEC] > 0.0 and np.random.random() < fp[F_PSPEC]:
                echo = False
        if not echo:
            r = maxr
        out[i] = min(max(r, minr), maxr)


@njit(cache=True)
def _contacts(seg, fp, x, y, nrm, pen):
    """Circle-vs-capsule contacts of the body at (x, y): unit normals (robot → wall) and overlaps;
    returns their count (chipmunk's CircleToSegment for every wall)."""
    reach = fp[F_RADIUS] + fp[F_WALL_R]
    cnt = 0
    for m in range(seg.shape[0]):
        ux, uy, L = seg[m, 2], seg[m, 3], seg[m, 4]
        qx, qy = x - seg[m, 0], y - seg[m, 1]
        # chipmunk clamps the parameter of the (unnormalised) segment delta; same point
        t = min(max((qx * ux + qy * uy) / L, 0.0), 1.0) * L
        dx, dy = seg[m, 0] + t * ux - x, seg[m, 1] + t * uy - y
        d2 = dx * dx + dy * dy
        if d2 < reach * reach and cnt < nrm.shape[0]:
            d = math.sqrt(d2)
            if d > 0.0:
                nrm[cnt, 0], nrm[cnt, 1] = dx / d, dy / d
            else:
                nrm[cnt, 0], nrm[cnt, 1] = -uy, ux
            pen[cnt] = reach - d
            cnt += 1
    return cnt


@njit(cache=True)
def motion_step(seg, fp, ip, st, nrm, pen, v, w):
    """One control period of :meth:`Simulator.step` (clipped command, substeps, sliding, contact bias).

    ``st`` = [x, y, theta, bias_vx, bias_vy, n_contacts]: the body, its pending bias velocity and how many
    contacts of the last substep are in ``nrm``; updated in place. Returns the bumper."""
    vmax, wmax = fp[F_VMAX], fp[F_WMAX]
    v = min(max(v, -vmax), vmax)
    w = min(max(w, -wmax), wmax)
    dt, slop, biasc = fp[F_DT], fp[F_SLOP], fp[F_BIASC]
    x, y, th, bx, by = st[0], st[1], st[2], st[3], st[4]
    cnt = int(st[5])
    touched = False
    for _ in range(ip[I_SUB]):
        vx, vy = v * math.cos(th), v * math.sin(th)
        for j in range(cnt):
            into = vx * nrm[j, 0] + vy * nrm[j, 1]
            if into > 0.0:
                vx -= into * nrm[j, 0]
                vy -= into * nrm[j, 1]
        x += (vx + bx) * dt
        y += (vy + by) * dt
        th += w * dt
        bx = by = 0.0
        cnt = _contacts(seg, fp, x, y, nrm, pen)
        if cnt:
            touched = True
            # bias impulses: each contact wants (bias velocity · -n) >= biasc * max(0, pen - slop) / dt
            acc = np.zeros(cnt)
            for _it in range(ip[I_ITER]):
                for j in range(cnt):
                    target = biasc * max(pen[j] - slop, 0.0) / dt
                    vbn = -(bx * nrm[j, 0] + by * nrm[j, 1])
                    old = acc[j]
                    acc[j] = max(old + (target - vbn), 0.0)
                    dj = acc[j] - old
                    bx -= nrm[j, 0] * dj
                    by -= nrm[j, 1] * dj
    if abs(th) > 2.0 * _TWO_PI:
        th = th - _TWO_PI * np.round(th / _TWO_PI)
    st[0], st[1], st[2], st[3], st[4], st[5] = x, y, th, bx, by, cnt
    return touched


@njit(cache=True)
def som_state(r, sel, m1, c1, table, fp, ip):
    """State of readings ``r`` (float64, already through the wire): :meth:`StateEncoder.encode` compiled.

    ``m1`` is block-diagonal: group 0 owns the first ``ip[I_NFRONT]`` columns, group 1 the rest; each node's
    score sums only its own columns (the zeros add nothing), then argmin per group (first minimum)."""
    p, nf = ip[I_P], ip[I_NFRONT]
    lo, hi, inv = fp[F_LO], fp[F_HI], fp[F_INV] > 0.0
    ncol = sel.shape[0]
    xs = np.empty(ncol)
    for col in range(ncol):
        xv = min(max(r[sel[col]], lo), hi)
        xs[col] = 1.0 / xv if inv else xv
    win = np.zeros(2, np.int64)
    for g in range(2):
        c0, c1_ = (0, nf) if g == 0 else (nf, ncol)
        best, arg = np.inf, 0
        for node in range(p):
            row = g * p + node
            acc = 0.0
            for col in range(c0, c1_):
                acc += m1[row, col] * xs[col]
            sc = acc + c1[row]
            if sc < best:
                best, arg = sc, node
        win[g] = arg
    return table[win[0] * p + win[1]]


@njit(cache=True)
def seed_noise(seed):
    """Seed numba's generator of this thread (what :func:`rollout` does at its start)."""
    np.random.seed(seed)


@njit(cache=True)
def _wire(r, out):
    for i in range(r.shape[0]):
        out[i] = np.float64(np.float32(r[i]))


@njit(cache=True)
def _wall_reward(r, bumper, close, side, fp):
    if bumper:
        return fp[F_NEG]
    lo = np.inf
    for i in close:
        lo = min(lo, r[i])
    hi = np.inf
    for i in side:
        hi = min(hi, r[i])
    if lo < fp[F_DMIN] or hi > fp[F_DMAX]:
        return fp[F_NEG]
    return 0.0


@njit(cache=True)
def rollout(policy, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side,
            x0, y0, th0, steps, seed, noise, record, rec_pose, rec_r, rec_state, rec_reward, rec_bump, end):
    """A greedy wall-following run from (x0, y0, th0): :func:`run_policy` with ``stop_on_failure``.

    Returns (steps run, proper steps, failed, negatives); ``end`` gets the final pose. With ``record``,
    row t of the ``rec_*`` arrays is the frame after t steps (row 0: the start)."""
    if noise:
        np.random.seed(seed)
    n = ip[I_N]
    raw = np.empty(n)
    r = np.empty(n)
    st = np.zeros(6)
    st[0], st[1], st[2] = x0, y0, th0
    nrm = np.zeros((8, 2))
    pen = np.zeros(8)
    sonar_ring(seg, rays, fp, ip, x0, y0, th0, noise, raw)
    _wire(raw, r)
    state = som_state(r, sel, m1, c1, table, fp, ip)
    if record:
        rec_pose[0, 0], rec_pose[0, 1], rec_pose[0, 2] = x0, y0, th0
        rec_r[0, :] = r
        rec_state[0] = state
        rec_reward[0] = 0.0
        rec_bump[0] = False
    lin = fp[F_LIN]
    limit = ip[I_LIMIT]
    run = 0
    negatives = 0
    proper = steps
    failed = False
    done = steps
    for k in range(steps):
        a = policy[state]
        bump = motion_step(seg, fp, ip, st, nrm, pen, lin, angular[a])
        th = st[2]
        sonar_ring(seg, rays, fp, ip, st[0], st[1], th, noise, raw)
        _wire(raw, r)
        state = som_state(r, sel, m1, c1, table, fp, ip)
        rew = _wall_reward(r, bump, close, side, fp)
        if record:
            rec_pose[k + 1, 0], rec_pose[k + 1, 1], rec_pose[k + 1, 2] = st[0], st[1], th
            rec_r[k + 1, :] = r
            rec_state[k + 1] = state
            rec_reward[k + 1] = rew
            rec_bump[k + 1] = bump
        if rew < 0.0:
            negatives += 1
            run += 1
        else:
            run = 0
        if run >= limit:
            failed = True
            proper = k + 1 - limit
            done = k + 1
            break
    end[0], end[1], end[2] = st[0], st[1], st[2]
    return done, proper, failed, negatives


# --------------------------------------------------------------------------------------------------
# Python side: packing a judge's world, encoder and task into the kernels' arrays
# --------------------------------------------------------------------------------------------------
def supports(task, policy) -> bool:
    """The compiled rollout covers wall following with a state → action table (else: pymunk)."""
    return getattr(task, "name", None) == "wall_following" and not callable(policy)


def pack_segments(segments) -> np.ndarray:
    """(S, 7) x1, y1, ux, uy, length, x2, y2 of each wall."""
    s = np.asarray(segments, dtype=np.float64)
    d = s[:, 2:4] - s[:, 0:2]
    L = np.hypot(d[:, 0], d[:, 1])
    return np.ascontiguousarray(np.column_stack([s[:, 0], s[:, 1], d[:, 0] / L, d[:, 1] / L, L, s[:, 2], s[:, 3]]))


def pack_rays(sonar_cfg) -> np.ndarray:
    """(n*k, 4) origin and direction of every ray in the robot frame, as :class:`SonarRing` builds them."""
    n, k = sonar_cfg.n_transducers, sonar_cfg.rays_per_cone
    angles = np.arange(n) * (2.0 * math.pi / n)
    half = math.radians(sonar_cfg.field_of_view_deg) / 2.0
    offs = np.linspace(-half, half, k) if k > 1 else np.zeros(1)
    out = np.empty((n * k, 4))
    for i in range(n):
        for j in range(k):
            a = angles[i] + offs[j]
            out[i * k + j] = (sonar_cfg.mount_radius * math.cos(angles[i]),
                              sonar_cfg.mount_radius * math.sin(angles[i]), math.cos(a), math.sin(a))
    return out


def pack_params(sonar_cfg, robot_cfg, encoder=None, task_params=None, linear_speed: float = 0.1524,
                failure_negatives: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """The float (``fp``) and int (``ip``) parameter vectors of the kernels."""
    from .simulator import COLLISION_BIAS, COLLISION_SLOP, WALL_RADIUS
    c, rc = sonar_cfg, robot_cfg
    fp = np.zeros(N_FP)
    ip = np.zeros(N_IP, dtype=np.int64)
    soft = c.incidence_soft_deg > 0.0
    dt = rc.control_period / rc.substeps
    fp[F_MAXR], fp[F_MINR] = c.max_range, c.min_range
    fp[F_SIG_M], fp[F_SIG_REL], fp[F_PSPEC] = c.noise_sigma_m, c.noise_sigma_rel, c.p_specular_miss
    fp[F_SOFT] = 1.0 if soft else 0.0
    fp[F_INC_LO] = math.radians(max(0.0, c.critical_incidence_deg - c.incidence_soft_deg))
    fp[F_INC_W] = math.radians(2.0 * c.incidence_soft_deg) if soft else 1.0
    fp[F_COS_CRIT] = math.cos(math.radians(c.critical_incidence_deg)) - 1e-6
    fp[F_RADIUS], fp[F_WALL_R], fp[F_SLOP] = rc.radius, WALL_RADIUS, COLLISION_SLOP
    fp[F_BIASC] = 1.0 - COLLISION_BIAS ** dt
    fp[F_DT], fp[F_VMAX], fp[F_WMAX] = dt, rc.linear_speed, rc.max_angular_speed
    fp[F_LIN] = linear_speed
    ip[I_N], ip[I_K], ip[I_SUB], ip[I_ITER] = c.n_transducers, c.rays_per_cone, rc.substeps, 10
    ip[I_LIMIT] = failure_negatives
    if task_params is not None:
        fp[F_DMIN], fp[F_DMAX], fp[F_NEG] = task_params.d_min, task_params.d_max, task_params.negative
    if encoder is not None:
        ecfg = encoder.config
        fp[F_LO], fp[F_HI] = ecfg.min_range, ecfg.clip_range
        fp[F_INV] = 1.0 if ecfg.transform == "inverse" else 0.0
        ip[I_P] = encoder.config.first_nodes
        ip[I_NFRONT] = len(ecfg.front_sonars)
    return fp, ip


def encoder_arrays(encoder) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(sel, m1, c1, table) of a :class:`~rlga_ros.core.som.StateEncoder` (its precomputed terms)."""
    return (np.ascontiguousarray(encoder._sel, dtype=np.int64), np.ascontiguousarray(encoder._m1),
            np.ascontiguousarray(encoder._c1), np.ascontiguousarray(encoder._table, dtype=np.int64))


@dataclass
class Rollout:
    """What :meth:`CompiledJudge.run` returns (the fields :class:`EvalResult` needs, plus records)."""

    steps: int
    proper_steps: int
    failed: bool
    negatives: int
    end: tuple[float, float, float]
    poses: np.ndarray | None = None
    ranges: np.ndarray | None = None
    states: np.ndarray | None = None
    rewards: np.ndarray | None = None
    bumpers: np.ndarray | None = None


class CompiledJudge:
    """Greedy wall-following rollouts of one (map, encoder, task, actions, robot, sonar) in the kernels."""

    def __init__(self, world, encoder, task, actions, robot_cfg, sonar_cfg):
        require_numba()
        if getattr(task, "name", None) != "wall_following":
            raise ValueError(f"compiled rollouts cover wall_following only, not {getattr(task, 'name', task)!r}")
        self.world = world
        self.seg = pack_segments(world.segments)
        self.rays = pack_rays(sonar_cfg)
        self.fp, self.ip = pack_params(sonar_cfg, robot_cfg, encoder, task.p, actions.linear_speed,
                                       task.failure_negatives)
        self.sel, self.m1, self.c1, self.table = encoder_arrays(encoder)
        if self.m1.shape[0] != 2 * self.ip[I_P]:
            raise ValueError("compiled rollouts need a two-group encoder")
        self.close = np.asarray(task.p.close_sonars, dtype=np.int64)
        self.side = np.asarray(task.p.side_sonars, dtype=np.int64)
        self.angular = np.asarray(actions.angular_speeds, dtype=np.float64)
        self.n = sonar_cfg.n_transducers
        self._empty = (np.zeros((1, 3)), np.zeros((1, self.n)), np.zeros(1, np.int64), np.zeros(1),
                       np.zeros(1, np.bool_))

    def run(self, policy, start, seed: int | None, steps: int, record: bool = False) -> Rollout:
        """One greedy run from ``start`` (a Pose, passed through the wire as the env does) with noise
        seeded by ``seed`` (None: noiseless)."""
        from .wire import wire_pose
        p = wire_pose(start)
        th0 = math.remainder(float(p.theta), _TWO_PI)
        pol = np.ascontiguousarray(policy, dtype=np.int64)
        if record:
            bufs = (np.zeros((steps + 1, 3)), np.zeros((steps + 1, self.n)), np.zeros(steps + 1, np.int64),
                    np.zeros(steps + 1), np.zeros(steps + 1, np.bool_))
        else:
            bufs = self._empty
        end = np.zeros(3)
        noise = seed is not None
        done, proper, failed, neg = rollout(
            pol, self.angular, self.seg, self.rays, self.fp, self.ip, self.sel, self.m1, self.c1, self.table,
            self.close, self.side, float(p.x), float(p.y), th0, int(steps),
            kernel_seed(seed) if noise else 0, noise, record, *bufs, end)
        out = Rollout(int(done), int(proper), bool(failed), int(neg), (float(end[0]), float(end[1]),
                                                                          math.remainder(float(end[2]), _TWO_PI)))
        if record:
            k = int(done) + 1
            out.poses, out.ranges, out.states, out.rewards, out.bumpers = (b[:k] for b in bufs)
            out.poses[:, 2] = np.remainder(out.poses[:, 2] + math.pi, _TWO_PI) - math.pi
        return out


def warm_up() -> float:
    """Compile (or load from the cache) every kernel once; returns the seconds it took."""
    import time
    from .actions import ActionSet
    from .config import LearningConfig
    from .maps import load_map
    from .som import StateEncoder
    from .tasks import make_task
    from .learning import resolve_som
    t0 = time.perf_counter()
    cfg = LearningConfig()
    world = load_map(cfg.convergence.test_map)
    enc = StateEncoder.load(resolve_som(cfg.som))
    judge = CompiledJudge(world, enc, make_task(cfg.task, world, cfg), ActionSet(), cfg.robot, cfg.sonar)
    judge.run(np.zeros(enc.n_states, dtype=np.int64), world.starts[0], 1, 5, record=True)
    judge.run(np.zeros(enc.n_states, dtype=np.int64), world.starts[0], None, 5, record=False)
    return time.perf_counter() - t0
