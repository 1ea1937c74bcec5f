"""The numba kernels behind :mod:`.compiled` (imported only when the compiled backend is used: numba's
own import costs ~0.4 s CPU, which no process on the pymunk path should pay).

``@njit(cache=True)``: compiled once per machine into numba's cache (``__pycache__`` beside this file,
or ``NUMBA_CACHE_DIR``), then loaded in well under a second. What each kernel models and why: the
docstring of :mod:`.compiled`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel_layout import (
    F_BIASC,
    F_COS_CRIT,
    F_DMAX,
    F_DMIN,
    F_DT,
    F_HI,
    F_INC_LO,
    F_INC_W,
    F_INV,
    F_LIN,
    F_LO,
    F_MAXR,
    F_MINR,
    F_NEG,
    F_PSPEC,
    F_RADIUS,
    F_SIG_M,
    F_SIG_REL,
    F_SLOP,
    F_SOFT,
    F_VMAX,
    F_WALL_R,
    F_WMAX,
    I_ITER,
    I_K,
    I_LIMIT,
    I_N,
    I_NFRONT,
    I_P,
    I_SUB,
)

_MISS = 1e30  # distance of a ray that returns no echo
_TWO_PI = 2.0 * math.pi


@njit(cache=True, no_cfunc_wrapper=True)
def argmax_row(q, s):
    """The greedy action of state ``s``: the first maximum of ``q[s]`` (``np.argmax``'s tie rule); the
    learning loop's and the genetic operators' one copy."""
    best, arg = q[s, 0], 0
    for a in range(1, q.shape[1]):
        if q[s, a] > best:
            best, arg = q[s, a], a
    return arg


@njit(cache=True, no_cfunc_wrapper=True)
def sonar_scratch(seg, ip):
    """The work space of :func:`sonar_at` for this map and ring (allocated once per rollout, not per call)."""
    return np.empty((9, max(ip[I_N] * ip[I_K], seg.shape[0])))


@njit(cache=True, no_cfunc_wrapper=True)
def sonar_ring(seg, rays, fp, ip, x, y, th, noise, out):
    """``out[:n]`` = the ring's readings at pose (x, y, th): :meth:`SonarRing.measure_xyt` compiled
    (:func:`sonar_at` with its own work space; the rollouts call that one)."""
    sonar_at(seg, rays, fp, ip, x, y, th, noise, out, sonar_scratch(seg, ip))


@njit(cache=True, error_model="numpy", no_cfunc_wrapper=True)
def sonar_at(seg, rays, fp, ip, x, y, th, noise, out, scr):
    """:func:`sonar_ring` in the work space ``scr`` (:func:`sonar_scratch`: ray directions, nearest hits,
    the walls' end points in columns, the cull mask).

    Two passes: the geometry of every ray (no draw), then per transducer in order its rays' incidence
    draws and its noise, the same draws in the same order as one pass per transducer (~9 % less a noisy
    ring: the geometry loop has no calls into the generator). ``error_model='numpy'``: no zero-division
    checks (every divisor here is non-zero: ``den == 0`` is skipped first), the same arithmetic.

    ``seg`` (S, 7): x1, y1, ux, uy, length, x2, y2; ``rays`` (n*k, 4): origin and direction in the robot
    frame, ray ``i*k + j`` = ray j of transducer i (all rays of a cone start at its mount), the first and
    last ray of a cone its edges. ``noise``: draw noise from numba's generator. A wall wholly outside a
    cone's wedge (both ends right of its right edge, left of its left edge, or behind the mount) is
    skipped for all its rays (no ray can hit it, so the cull decides nothing: it is computed for all walls
    at once without branches, which the compiler vectorises); the others get the exact ray test, nearest
    hit first (lowest index on ties)."""
    n, k = ip[I_N], ip[I_K]
    c, s = math.cos(th), math.sin(th)
    S = seg.shape[0]
    rx, ry, dbest, cbest = scr[0], scr[1], scr[2], scr[3]  # dbest, cbest: ray i*k + j
    x1, y1, x2, y2, keep = scr[4], scr[5], scr[6], scr[7], scr[8]
    for m in range(S):
        x1[m], y1[m], x2[m], y2[m] = seg[m, 0], seg[m, 1], seg[m, 5], seg[m, 6]
    for i in range(n):
        q0 = i * k
        ox = x + c * rays[q0, 0] - s * rays[q0, 1]
        oy = y + s * rays[q0, 0] + c * rays[q0, 1]
        for j in range(k):
            rx[j] = c * rays[q0 + j, 2] - s * rays[q0 + j, 3]
            ry[j] = s * rays[q0 + j, 2] + c * rays[q0 + j, 3]
            dbest[q0 + j] = _MISS
            cbest[q0 + j] = 0.0
        mid = k // 2
        cx, cy = rx[mid], ry[mid]
        if k % 2 == 0:
            cx, cy = rx[mid - 1] + rx[mid], ry[mid - 1] + ry[mid]
        r0x, r0y, r1x, r1y = rx[0], ry[0], rx[k - 1], ry[k - 1]
        for m in range(S):
            ax, ay = x1[m] - ox, y1[m] - oy
            bx, by = x2[m] - ox, y2[m] - oy
            right = (r0x * ay - r0y * ax < 0.0) & (r0x * by - r0y * bx < 0.0)
            left = (r1x * ay - r1y * ax > 0.0) & (r1x * by - r1y * bx > 0.0)
            behind = (cx * ax + cy * ay < 0.0) & (cx * bx + cy * by < 0.0)
            keep[m] = 0.0 if right | left | behind else 1.0
        for m in range(S):
            if keep[m] == 0.0:
                continue
            ax, ay = seg[m, 0] - ox, seg[m, 1] - oy
            ux, uy, L = seg[m, 2], seg[m, 3], seg[m, 4]
            for j in range(k):
                den = rx[j] * uy - ry[j] * ux
                if den == 0.0:
                    continue
                dist = (ax * uy - ay * ux) / den
                if dist < 0.0 or dist >= dbest[q0 + j]:
                    continue
                t = (ax * ry[j] - ay * rx[j]) / den
                if t < 0.0 or t > L:
                    continue
                dbest[q0 + j] = dist
                cbest[q0 + j] = min(abs(den), 1.0)
    sonar_readings(fp, ip, dbest, cbest, noise, out)


@njit(cache=True, error_model="numpy", no_cfunc_wrapper=True)
def sonar_readings(fp, ip, dbest, cbest, noise, out):
    """:func:`sonar_at`'s second pass: ``out[i]`` = transducer i's reading from the nearest hit
    ``dbest[i*k + j]`` and the incidence cosine ``cbest[i*k + j]`` of each of its rays (``_MISS``: none),
    per transducer in order its rays' incidence draws (soft band) or the hard cut, then its noise and a
    specular miss, clipped to [min_range, max_range]. Also the batched stepping prototype's
    (scripts/batched_stepping.py: one column of its geometry)."""
    n, k = ip[I_N], ip[I_K]
    maxr, minr = fp[F_MAXR], fp[F_MINR]
    soft = noise and fp[F_SOFT] > 0.0
    inc_lo, inc_w, cos_crit = fp[F_INC_LO], fp[F_INC_W], fp[F_COS_CRIT]
    cos_lo, cos_hi = math.cos(inc_lo), math.cos(min(inc_lo + inc_w, 0.5 * math.pi))
    for i in range(n):
        q0 = i * k
        best = _MISS
        for j in range(k):
            d, cs = dbest[q0 + j], cbest[q0 + j]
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


@njit(cache=True, no_cfunc_wrapper=True)
def _contacts(seg, fp, x, y, nrm, pen, near):
    """Circle-vs-capsule contacts of the body at (x, y): unit normals (robot → wall) and overlaps;
    returns their count (chipmunk's CircleToSegment for every wall, in wall order). ``near``: bit m set
    for every wall m that can be touched (:func:`_near_walls`), or -1 for all walls."""
    reach = fp[F_RADIUS] + fp[F_WALL_R]
    cnt = 0
    for m in range(seg.shape[0]):
        if near != -1 and not (near >> m) & 1:
            continue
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


@njit(cache=True, no_cfunc_wrapper=True)
def _near_walls(seg, x, y, radius):
    """Bit m set for every wall m within ``radius`` of (x, y) (maps of up to 63 walls; -1: all walls).
    A broad phase for one control period: a wall farther than the body's reach plus its displacement
    cannot be touched, so leaving it out changes no contact and no order."""
    S = seg.shape[0]
    if S > 63:
        return -1
    bits = 0
    r2 = radius * radius
    for m in range(S):
        ux, uy, L = seg[m, 2], seg[m, 3], seg[m, 4]
        qx, qy = x - seg[m, 0], y - seg[m, 1]
        t = min(max(qx * ux + qy * uy, 0.0), L)
        dx, dy = seg[m, 0] + t * ux - x, seg[m, 1] + t * uy - y
        if dx * dx + dy * dy < r2:
            bits |= 1 << m
    return bits


@njit(cache=True, no_cfunc_wrapper=True)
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
    # broad phase: the walls within reach of the start plus a margin; if the body moves farther than the
    # margin within this period (it does not at the robot's speeds), every wall is tested again
    reach = fp[F_RADIUS] + fp[F_WALL_R]
    margin = 2.0 * (abs(v) * dt * ip[I_SUB] + reach)
    x0, y0 = x, y
    near = _near_walls(seg, x0, y0, reach + margin + 1e-6)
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
        if near != -1 and (x - x0) * (x - x0) + (y - y0) * (y - y0) >= margin * margin:
            near = -1
        cnt = _contacts(seg, fp, x, y, nrm, pen, near)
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
        th = th - _TWO_PI * np.rint(th / _TWO_PI)  # np.round(x) is np.rint(x): numba compiles round_ndigits for it
    st[0], st[1], st[2], st[3], st[4], st[5] = x, y, th, bx, by, cnt
    return touched


@njit(cache=True, no_cfunc_wrapper=True)
def som_state(r, sel, m1, c1, table, fp, ip):
    """State of readings ``r`` (float64, already through the wire): :meth:`StateEncoder.encode` compiled
    (:func:`som_state_in` with a work space of its own; the rollouts and the training step pass theirs)."""
    return som_state_in(r, sel, m1, c1, table, fp, ip, np.empty(sel.shape[0]))


@njit(cache=True, no_cfunc_wrapper=True)
def som_state_in(r, sel, m1, c1, table, fp, ip, xs):
    """:func:`som_state` in the work space ``xs`` (``sel.shape[0]`` long: one allocation per rollout,
    not one per step).

    ``m1`` is block-diagonal: group 0 owns the first ``ip[I_NFRONT]`` columns, group 1 the rest; each node's
    score sums only its own columns (the zeros add nothing), then argmin per group (first minimum)."""
    p, nf = ip[I_P], ip[I_NFRONT]
    lo, hi, inv = fp[F_LO], fp[F_HI], fp[F_INV] > 0.0
    ncol = sel.shape[0]
    for col in range(ncol):
        xv = min(max(r[sel[col]], lo), hi)
        xs[col] = 1.0 / xv if inv else xv
    w0 = arg = 0  # the two winners (no array: a per-call allocation)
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
        if g == 0:
            w0 = arg
    return table[w0 * p + arg]


# numpy's SeedSequence hash (bit_generator.pyx), for the run seeds of a check: ~10 µs an object in
# Python, ~0.1 µs here. uint32 arithmetic in int64 (products wrap; the low 32 bits, all that is kept, are
# the same), tested against numpy; one small function (uint64 types and helpers compiled three times as long)
_M32 = 0xFFFFFFFF


@njit(cache=True, no_cfunc_wrapper=True)
def seed_state(words, n, pool):
    """``SeedSequence(entropy).generate_state(1)[0]`` for the entropy's uint32 words ``words[:n]`` (an
    int is its 32-bit words, least significant first, ``[0]`` for 0; a list of ints their words one
    after another; no spawn key; pool size 4); ``pool``: 4 int64 of work space."""
    h = 0x43B0D7E5
    for k in range(4 + 12 + 4 * max(n - 4, 0)):  # the pool filled, mixed, then the rest of the entropy
        if k < 4:
            i_dst, v = k, words[k] if k < n else 0
        elif k < 16:
            i_src, j = (k - 4) // 3, (k - 4) % 3
            i_dst, v = j + (j >= i_src), pool[i_src]
        else:
            i_dst, v = (k - 16) % 4, words[4 + (k - 16) // 4]
        v = (v ^ h) & _M32  # hashmix
        h = (h * 0x931E8875) & _M32
        v = (v * h) & _M32
        v ^= v >> 16
        if k < 4:
            pool[i_dst] = v
        else:  # mix
            r = (0xCA01F9DD * pool[i_dst] - 0x4973F715 * v) & _M32
            pool[i_dst] = r ^ (r >> 16)
    v = ((pool[0] ^ 0x8B51F9DD) * ((0x8B51F9DD * 0x58F38DED) & _M32)) & _M32
    return v ^ (v >> 16)


@njit(cache=True, no_cfunc_wrapper=True)
def run_kernel_seed(words, n, hashed):
    """The rollout seed of a run whose noise seed is ``SeedSequence(words[:n]).generate_state(1)[0]``
    (``hashed``: a check's plan) or the int of ``words[:n]`` itself; :func:`.compiled.kernel_seed` of it."""
    pool = np.empty(5, np.int64)
    s = seed_state(words, n, pool)
    if not hashed:
        return s
    pool[4] = s
    return seed_state(pool[4:], n - n + 1, pool)


@njit(cache=True, no_cfunc_wrapper=True)
def seed_noise(seed):
    """Seed numba's generator of this thread (what :func:`rollout` does at its start)."""
    np.random.seed(seed)


@njit(cache=True, no_cfunc_wrapper=True)
def draw_normals(out):
    """``out[:]`` = standard normal draws from numba's generator (a check of its state handling)."""
    for i in range(out.shape[0]):
        out[i] = np.random.standard_normal()


@njit(cache=True, no_cfunc_wrapper=True)
def _wire(r, out):
    for i in range(r.shape[0]):
        out[i] = np.float64(np.float32(r[i]))


@njit(cache=True, no_cfunc_wrapper=True)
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


@njit(cache=True, no_cfunc_wrapper=True)
def rollout(
    policy,
    angular,
    seg,
    rays,
    fp,
    ip,
    sel,
    m1,
    c1,
    table,
    close,
    side,
    x0,
    y0,
    th0,
    steps,
    seed,
    noise,
    record,
    rec_pose,
    rec_r,
    rec_state,
    rec_reward,
    rec_bump,
    end,
):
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
    scr = sonar_scratch(seg, ip)
    xs = np.empty(sel.shape[0])
    sonar_at(seg, rays, fp, ip, x0, y0, th0, noise, raw, scr)
    _wire(raw, r)
    state = som_state_in(r, sel, m1, c1, table, fp, ip, xs)
    if record:
        rec_pose[0, 0], rec_pose[0, 1], rec_pose[0, 2] = x0, y0, th0
        for i in range(n):  # element by element: a slice assignment compiles a broadcast check
            rec_r[0, i] = r[i]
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
        sonar_at(seg, rays, fp, ip, st[0], st[1], th, noise, raw, scr)
        _wire(raw, r)
        state = som_state_in(r, sel, m1, c1, table, fp, ip, xs)
        rew = _wall_reward(r, bump, close, side, fp)
        if record:
            rec_pose[k + 1, 0], rec_pose[k + 1, 1], rec_pose[k + 1, 2] = st[0], st[1], th
            for i in range(n):
                rec_r[k + 1, i] = r[i]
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


# -- timing loops of ``rlga bench`` (each kernel's cost as the rollout pays it, no Python call in between) --
@njit(cache=True, no_cfunc_wrapper=True)
def bench_sonar(n, seg, rays, fp, ip, x, y, th, out):
    seed_noise(1)
    noise = fp[F_MAXR] > 0.0  # True, as a runtime bool (a literal True would compile its own sonar_at)
    scr = sonar_scratch(seg, ip)
    for i in range(n):
        sonar_at(seg, rays, fp, ip, x, y, th + 1e-3 * (i % 1000), noise, out, scr)


@njit(cache=True, no_cfunc_wrapper=True)
def bench_simulator(n, seg, rays, fp, ip, st, nrm, pen, ang, starts, out):
    """Motion (random actions) + sonar per step, back to a start pose on contact (as ``rlga bench``'s
    pymunk simulator stage does)."""
    seed_noise(1)
    noise = fp[F_MAXR] > 0.0
    scr = sonar_scratch(seg, ip)
    for i in range(n):
        bump = motion_step(seg, fp, ip, st, nrm, pen, fp[F_LIN], ang[(i * 7919) % ang.shape[0]])
        sonar_at(seg, rays, fp, ip, st[0], st[1], st[2], noise, out, scr)
        if bump:
            s = starts[i % starts.shape[0]]
            st[0], st[1], st[2], st[3], st[4], st[5] = s[0], s[1], s[2], 0.0, 0.0, 0.0


@njit(cache=True, no_cfunc_wrapper=True)
def bench_som(n, r, sel, m1, c1, table, fp, ip):
    acc = 0
    for i in range(n):
        r[i % 16] = 0.15 + 0.001 * (i % 1000)
        acc += som_state(r, sel, m1, c1, table, fp, ip)
    return acc


def _refresh_cache() -> None:
    import sys

    from . import kernel_layout
    from .kernel_cache import refresh_cache

    refresh_cache(sys.modules[__name__], (kernel_layout,))


_refresh_cache()
