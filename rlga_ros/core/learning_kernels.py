"""The numba kernels of the compiled learning loop (:mod:`.compiled_learning` drives them).

They reuse the judge's kernels (:mod:`.kernels`: ``motion_step``, ``sonar_ring`` with noise, the wire,
``som_state``, the wall-following reinforcement) for the training simulator, and add what a learner does
per robot step: TTD(λ,m) (:mod:`.ttd`, the ring update and the end-of-trajectory flush), the Markov
counts (:mod:`.markov`), ε-greedy + reset for the baseline (:mod:`.baseline`), experience replay's buffer
and bursts (:mod:`.replay`, ``replay_*``) and the RL-GA's stages (:mod:`.rlga`) as a resumable state
machine. Per-generation work on whole tables (the mutable mask with the steady vector χ, the genetic
operators) stays in Python with :mod:`.genetic` itself: the kernel
returns to its driver once per local problem and once per generation (``R_EXPLORE``, ``R_GENERATION``),
at every convergence check (``R_CHECK``), at the budget and when a buffer is full; all loop state lives
in the arrays it is given, so the next call carries on exactly where it stopped.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel_layout import F_LIN, F_MAXR
from .kernels import _wall_reward, _wire, argmax_row, motion_step, som_state_in, sonar_at, sonar_scratch
from .learning_layout import (
    B_BUFFER_STEPS,
    B_BURSTS,
    B_CAP,
    B_EVERY,
    B_FIRST,
    B_NSEG,
    B_OPEN_END,
    B_OPEN_N,
    B_OPEN_NEG,
    B_OPEN_START,
    B_OPEN_TERM,
    B_PEND_A,
    B_PENDING,
    B_PRIORITISED,
    B_REPLAYED,
    B_REPLAYED_STEPS,
    B_SEG_CAP,
    B_SEGMENT_STEPS,
    B_SEGMENTS,
    B_SINCE,
    B_STEPS,
    F_START,
    G_FLAGS,
    G_GREEDY,
    G_TIMELINE,
    J_ALGO,
    J_BACKTRACK,
    J_BUDGET,
    J_CHECK_EVERY,
    J_CLOSE_TRAJ,
    J_LEARNT_MARGIN,
    J_M,
    J_PROBLEM_NEG,
    J_REPLAYS,
    J_RESET_AFTER,
    J_SOLVE_MARGIN,
    L_BETA,
    L_EPS,
    L_GAMMA,
    L_LAM,
    M_EVAL,
    M_EVAL_BEGIN,
    M_GREEDY,
    M_GREEDY_BEGIN,
    M_RESTART,
    M_TTD,
    R_BUDGET,
    R_CHECK,
    R_EXPLORE,
    R_GENERATION,
    R_GROW,
    R_REPLAY,
    R_RESTART,
    S_BEST_N,
    S_CHECKED,
    S_CHROM,
    S_EK,
    S_GEN,
    S_GN,
    S_GROW,
    S_HORIZON,
    S_LAST,
    S_LOCKED,
    S_LP,
    S_MODE,
    S_NEG,
    S_NPOP,
    S_REPLAYS,
    S_RESTART_READY,
    S_RUN,
    S_STATE,
    S_STEPS,
    S_TELEPORTS,
    S_TL_GEN,
    S_TL_LP,
    S_TL_N,
    S_TO_FAIL,
    SG_END,
    SG_LEN,
    SG_NEG,
    SG_START,
    SG_TERM,
)

_TWO_PI = 2.0 * math.pi
#: ``terminal=False`` typed as a plain bool: a literal ``False`` would compile a second specialisation of
#: :func:`ttd_end` and :func:`replay_record` (``replay_segments`` passes a runtime bool)
_NOT_TERMINAL = np.bool_(False)


@njit(cache=True, no_cfunc_wrapper=True)
def _rowmax(q, s):
    m = q[s, 0]
    for a in range(1, q.shape[1]):
        if q[s, a] > m:
            m = q[s, a]
    return m


@njit(cache=True, no_cfunc_wrapper=True)
def ttd_powers(lp, m):
    """(γλ)^j for j = 0..m, each as ``ttd_observe`` computed it per step (the same ``gl**j``)."""
    gl = lp[L_GAMMA] * lp[L_LAM]
    pw = np.empty(m + 1)
    for j in range(m + 1):
        pw[j] = gl**j
    return pw


@njit(cache=True, no_cfunc_wrapper=True)
def row_maxima(q):
    """max_a Q(s, a) of every state (``ttd_observe`` and ``ttd_end`` keep it current)."""
    out = np.empty(q.shape[0])
    for s in range(q.shape[0]):
        out[s] = _rowmax(q, s)
    return out


@njit(cache=True, no_cfunc_wrapper=True)
def ttd_observe(q, lp, m, pw, rmax, rs, ra, rr, rc, s, a, rew, s_next):
    """:meth:`TTD.observe`: ring of the last m (s, a, r) in ``rs/ra/rr``, ``rc`` = [remembered, head].

    ``pw`` = :func:`ttd_powers`, ``rmax`` = :func:`row_maxima` of ``q``, kept current here (the one entry
    updated, its row's maximum recomputed): the m powers and the m row maxima a step were a fifth of the
    TTD learning kernel's step; the same values, the same sums in the same order. Ring indices without a
    modulo."""
    n, head = rc[0], rc[1]
    i = head + n
    if i >= m:
        i -= m
    rs[i], ra[i], rr[i] = s, a, rew
    n += 1
    if n == m:
        g, lam = lp[L_GAMMA], lp[L_LAM]
        c = g * (1.0 - lam)
        z, mx = 0.0, 0.0
        cur = head  # (head + j) mod m
        for j in range(m):
            nxt = cur + 1 if cur + 1 < m else 0
            nx = rs[nxt] if j < m - 1 else s_next
            mx = rmax[nx]
            z += pw[j] * (rr[cur] + c * mx)
            cur = nxt
        z += pw[m] * mx
        s0, a0 = rs[head], ra[head]
        q[s0, a0] += lp[L_BETA] * (z - q[s0, a0])
        rmax[s0] = _rowmax(q, s0)
        head = (head + 1) % m
        n -= 1
    rc[0], rc[1] = n, head


@njit(cache=True, no_cfunc_wrapper=True)
def ttd_end(q, lp, m, rmax, rs, ra, rr, rc, s_last, terminal):
    """:meth:`TTD.end`: every remembered pair, oldest first, towards its truncated return (each update sees
    the ones before it); ``rmax`` kept current as in :func:`ttd_observe`."""
    n, head = rc[0], rc[1]
    rc[0], rc[1] = 0, 0
    if n == 0:
        return
    st = np.empty(n, np.int64)
    ac = np.empty(n, np.int64)
    rw = np.empty(n)
    nxt = np.empty(n, np.int64)
    mx = np.empty(n)
    for i in range(n):
        idx = (head + i) % m
        st[i], ac[i], rw[i] = rs[idx], ra[idx], rr[idx]
    for i in range(n - 1):
        nxt[i] = st[i + 1]
    nxt[n - 1] = s_last
    for i in range(n):
        mx[i] = rmax[nxt[i]]
    if terminal:
        mx[n - 1] = 0.0
    g, lam, beta = lp[L_GAMMA], lp[L_LAM], lp[L_BETA]
    gl, gml = g * lam, g * (1.0 - lam)
    for i in range(n):
        z = mx[n - 1]
        for k in range(n - 1, i - 1, -1):
            z = rw[k] + gml * mx[k] + gl * z
        s, a = st[i], ac[i]
        q[s, a] += beta * (z - q[s, a])
        new_max = _rowmax(q, s)
        rmax[s] = new_max
        for k in range(i + 1, n):
            if nxt[k] == s and not (terminal and k == n - 1):
                mx[k] = new_max


@njit(cache=True, no_cfunc_wrapper=True)
def ttd_sequence(q, lp, m, states, actions, rewards, s_last, terminal, cut, rs, ra, rr, rc):
    """Test helper: one TTD over a sequence (``states[k+1]`` follows ``actions[k]``), ended at ``s_last``
    unless ``cut`` is False."""
    pw, rmax = ttd_powers(lp, m), row_maxima(q)
    for k in range(actions.shape[0]):
        nx = states[k + 1] if k + 1 < states.shape[0] else s_last
        ttd_observe(q, lp, m, pw, rmax, rs, ra, rr, rc, states[k], actions[k], rewards[k], nx)
    if cut:
        ttd_end(q, lp, m, rmax, rs, ra, rr, rc, s_last, terminal)


@njit(cache=True, no_cfunc_wrapper=True)
def _remainder(th):
    return th - _TWO_PI * np.rint(th / _TWO_PI)


@njit(cache=True, no_cfunc_wrapper=True)
def _wire_yaw(th):
    """The yaw after a quaternion message (:func:`.wire.wire_pose`)."""
    h = 0.5 * th
    z, w = math.sin(h), math.cos(h)
    return math.atan2(2.0 * (w * z), 1.0 - 2.0 * (z * z))


@njit(cache=True, no_cfunc_wrapper=True)
def _sense(lf, seg, rays, fp, ip, raw, r, sel, m1, c1, table, scr, xs):
    # with noise; True as a runtime bool, so that the judge's compiled sonar_at serves here too (a
    # literal True is a specialisation of its own: one more compile of the largest kernel)
    sonar_at(seg, rays, fp, ip, lf[0], lf[1], lf[2], fp[F_MAXR] > 0.0, raw, scr)
    _wire(raw, r)
    return som_state_in(r, sel, m1, c1, table, fp, ip, xs)


@njit(cache=True, no_cfunc_wrapper=True)
def train_replay(
    actions,
    x0,
    y0,
    th0,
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
    out_pose,
    out_state,
    out_reward,
    out_bump,
    seed,
):
    """Test helper: the training simulator on recorded actions from a teleport to (x0, y0, th0); row t of the
    outputs = the frame after t actions (poses as the wire delivers them)."""
    np.random.seed(seed)
    n = ip[0]
    raw, r = np.empty(n), np.empty(n)
    nrm, pen = np.zeros((8, 2)), np.zeros(8)
    lf = np.zeros(6)
    scr = sonar_scratch(seg, ip)
    xs = np.empty(sel.shape[0])
    lf[0], lf[1], lf[2] = x0, y0, _remainder(th0)
    out_state[0] = _sense(lf, seg, rays, fp, ip, raw, r, sel, m1, c1, table, scr, xs)
    out_pose[0, 0], out_pose[0, 1], out_pose[0, 2] = lf[0], lf[1], _wire_yaw(_remainder(lf[2]))
    out_reward[0], out_bump[0] = 0.0, False
    for t in range(actions.shape[0]):
        bump = motion_step(seg, fp, ip, lf, nrm, pen, fp[F_LIN], angular[actions[t]])
        out_state[t + 1] = _sense(lf, seg, rays, fp, ip, raw, r, sel, m1, c1, table, scr, xs)
        out_reward[t + 1] = _wall_reward(r, bump, close, side, fp)
        out_bump[t + 1] = bump
        out_pose[t + 1, 0], out_pose[t + 1, 1], out_pose[t + 1, 2] = lf[0], lf[1], _wire_yaw(_remainder(lf[2]))


# -- experience replay (``replay.*``, :mod:`.replay`) -------------------------------------------------------
# The buffer is two rings: the steps (s, a, r) in ``ss/sa/sr`` (capacity buffer_steps + segment_steps: the
# closed segments hold at most buffer_steps, the open one at most segment_steps) and the segments in
# ``segs`` (start in the step ring, length, end state, terminal, holds a negative; capacity buffer_steps +
# 1), oldest first from ``rb[B_FIRST]``; ``rb`` holds the parameters and the counters (learning_layout B_*).
# ``rep`` = (rb, segs, ss, sa, sr, pool, out, lpr, pwr, rs, ra, rr, rc, pend): ``pool``/``out`` scratch of
# the draws, ``lpr`` = ``lp`` with λ = replay.lam, ``pwr`` its powers, a TTD ring of the replay's own and
# the reinforcement of the step a burst interrupted. ``learn_loop`` records every step and returns
# ``R_REPLAY`` when a burst is due; the driver runs :func:`replay_burst` and calls it again, and it finishes
# that step (the learner's reaction after the burst, as in :meth:`Learner.act`).


@njit(cache=True, no_cfunc_wrapper=True)
def replay_close(rb, segs):
    """:meth:`ReplayBuffer.close`: the open segment becomes the newest closed one, the oldest beyond
    ``buffer_steps`` are dropped."""
    n = rb[B_OPEN_N]
    if n == 0:
        return
    cap, scap = rb[B_CAP], rb[B_SEG_CAP]
    j = rb[B_FIRST] + rb[B_NSEG]
    if j >= scap:
        j -= scap
    segs[j, SG_START], segs[j, SG_LEN], segs[j, SG_END] = rb[B_OPEN_START], n, rb[B_OPEN_END]
    segs[j, SG_TERM], segs[j, SG_NEG] = rb[B_OPEN_TERM], rb[B_OPEN_NEG]
    rb[B_NSEG] += 1
    rb[B_STEPS] += n
    start = rb[B_OPEN_START] + n
    rb[B_OPEN_START] = start - cap if start >= cap else start
    rb[B_OPEN_N], rb[B_OPEN_END], rb[B_OPEN_TERM], rb[B_OPEN_NEG] = 0, -1, 0, 0
    while rb[B_STEPS] > rb[B_BUFFER_STEPS]:
        f = rb[B_FIRST]
        rb[B_STEPS] -= segs[f, SG_LEN]
        rb[B_FIRST] = f + 1 if f + 1 < scap else 0
        rb[B_NSEG] -= 1


@njit(cache=True, no_cfunc_wrapper=True)
def replay_record(rb, segs, ss, sa, sr, s, a, rew, s_next, terminal):
    """:meth:`ReplayBuffer.record`: one robot step of the open segment, closed at ``segment_steps``."""
    n = rb[B_OPEN_N]
    i = rb[B_OPEN_START] + n
    if i >= rb[B_CAP]:
        i -= rb[B_CAP]
    ss[i], sa[i], sr[i] = s, a, rew
    rb[B_OPEN_N] = n + 1
    if rew < 0.0:
        rb[B_OPEN_NEG] = 1
    rb[B_OPEN_END], rb[B_OPEN_TERM] = s_next, 1 if terminal else 0
    rb[B_SINCE] += 1
    if n + 1 >= rb[B_SEGMENT_STEPS] or terminal:
        replay_close(rb, segs)


@njit(cache=True, no_cfunc_wrapper=True)
def _draw(pool, n, k, out, c):
    """k of pool[:n] without replacement into out[c:c+k] (a partial Fisher–Yates shuffle; all of them
    without a draw when k = n: the burst sorts them anyway)."""
    if k < n:
        for t in range(k):
            j = np.random.randint(t, n)
            pool[t], pool[j] = pool[j], pool[t]
    for t in range(k):
        out[c + t] = pool[t]
    return c + k


@njit(cache=True, no_cfunc_wrapper=True)
def replay_choose(rb, segs, pool, out):
    """:meth:`ReplayBuffer.choose`, sorted: ``rb[B_PRIORITISED]`` segments (as many as there are) among
    those with a negative, the rest among all, each part without replacement (the two parts may share a
    segment); positions counted from the oldest. Numba's generator (the reference draws from the
    learner's numpy generator: the same distribution, not the same draws). Returns how many."""
    nseg, first, scap = rb[B_NSEG], rb[B_FIRST], rb[B_SEG_CAP]
    nf = np.int64(0)  # np.int64, not literal 0s: typing would compile _draw for Literal[int](0) too
    for p in range(nseg):
        j = first + p
        if j >= scap:
            j -= scap
        if segs[j, SG_NEG]:
            pool[nf] = p
            nf += 1
    k = min(rb[B_PRIORITISED], nf)
    c = _draw(pool, nf, k, out, np.int64(0))
    for p in range(nseg):
        pool[p] = p
    c = _draw(pool, nseg, min(rb[B_SEGMENTS] - k, nseg), out, c)
    # sorted by counting (positions < nseg; a segment in both parts twice): no sort kernel to compile
    pool[:nseg] = 0
    for t in range(c):
        pool[out[t]] += 1
    t = 0
    for p in range(nseg):
        for _ in range(pool[p]):
            out[t] = p
            t += 1
    return c


@njit(cache=True, no_cfunc_wrapper=True)
def replay_segments(q, m, rmax, rep, c):
    """:func:`.ttd.replay` (``times=1``) of the segments at positions ``out[:c]``, in that order, with
    λ = replay.lam; ``rmax`` kept current. Returns the steps replayed."""
    rb, segs, ss, sa, sr, out, lpr, pwr = rep[0], rep[1], rep[2], rep[3], rep[4], rep[6], rep[7], rep[8]
    rs, ra, rr, rc = rep[9], rep[10], rep[11], rep[12]
    cap, scap, first = rb[B_CAP], rb[B_SEG_CAP], rb[B_FIRST]
    steps = 0
    for t in range(c):
        j = first + out[t]
        if j >= scap:
            j -= scap
        start, n, end = segs[j, SG_START], segs[j, SG_LEN], segs[j, SG_END]
        rc[0], rc[1] = 0, 0
        i = start
        for k in range(n):
            i2 = i + 1 if i + 1 < cap else 0
            nx = ss[i2] if k + 1 < n else end
            ttd_observe(q, lpr, m, pwr, rmax, rs, ra, rr, rc, ss[i], sa[i], sr[i], nx)
            i = i2
        ttd_end(q, lpr, m, rmax, rs, ra, rr, rc, end, segs[j, SG_TERM] != 0)
        steps += n
    return steps


@njit(cache=True, no_cfunc_wrapper=True)
def replay_burst(q, m, rep):
    """One burst of :meth:`ReplayBuffer.burst`: choose, replay, count. Its own kernel, called by the driver
    when ``learn_loop`` returns ``R_REPLAY`` (so that the loop's first compile does not include it)."""
    rb = rep[0]
    rb[B_SINCE] = 0
    c = replay_choose(rb, rep[1], rep[5], rep[6])
    steps = replay_segments(q, m, row_maxima(q), rep, c)
    rb[B_BURSTS] += 1
    rb[B_REPLAYED] += c
    rb[B_REPLAYED_STEPS] += steps


@njit(cache=True, no_cfunc_wrapper=True)
def replay_test_burst(q, m, rep, c):
    """Test helper: :func:`replay_segments` of ``out[:c]`` on a table whose row maxima it computes."""
    return replay_segments(q, m, row_maxima(q), rep, c)


@njit(cache=True, no_cfunc_wrapper=True)
def _pre_act(ls, li, flags, tl):
    """Before each robot step, the points where the reference session looks at a finished step: the
    timeline row, the convergence check, the budget; then room for one more step."""
    if ls[S_LP] != ls[S_TL_LP] or ls[S_GEN] != ls[S_TL_GEN]:
        n = ls[S_TL_N]
        if n >= tl.shape[0]:
            ls[S_GROW] = G_TIMELINE
            return R_GROW
        tl[n, 0], tl[n, 1], tl[n, 2] = ls[S_STEPS], ls[S_LP], ls[S_GEN]
        ls[S_TL_N] = n + 1
        ls[S_TL_LP], ls[S_TL_GEN] = ls[S_LP], ls[S_GEN]
    steps = ls[S_STEPS]
    if steps > 0 and steps % li[J_CHECK_EVERY] == 0 and ls[S_CHECKED] != steps:
        ls[S_CHECKED] = steps
        return R_CHECK
    if steps >= li[J_BUDGET]:
        return R_BUDGET
    if steps >= flags.shape[0]:
        ls[S_GROW] = G_FLAGS
        return R_GROW
    return 0


@njit(cache=True, no_cfunc_wrapper=True)
def learn_loop(
    ls, li, lp, lf,
    q, counts, visits, t_starts, t_ends, locked, focus,
    rs, ra, rr, rc,
    flags, tl, ga,
    angular, seg, rays, fp, ip, sel, m1, c1, table, close, side,
    raw, r, nrm, pen, rep,
):  # fmt: skip
    """Run the learning loop from the state in ``ls``/``lf`` until it needs its driver; returns why (R_*).

    ``ga``: the RL-GA's arrays (greedy states and poses, population, mutable mask, fitness, the evaluated
    and the best sequence), None for the TTD baseline; ``rep``: experience replay's state
    (:mod:`.compiled_replay`), None when replay is off. A None argument prunes the code that uses it
    before typing (numba's dead-branch pruning of ``x is None`` on an argument), so each path compiles
    only what it runs: the TTD baseline neither the RL-GA's stages nor the replay buffer, a run without
    replay not the buffer (one specialisation per combination, each cached); the statements that run are
    the same in every specialisation."""
    m = li[J_M]
    pw, rmax = ttd_powers(lp, m), row_maxima(q)  # q may have changed in the driver since the last call
    n_actions = q.shape[1]
    body = lf[0:6]
    scr = sonar_scratch(seg, ip)
    xs = np.empty(sel.shape[0])
    lin = fp[F_LIN]
    while True:
        mode = ls[S_MODE]
        if mode == M_RESTART or mode == M_EVAL_BEGIN:
            # a teleport: the Markov trajectory ends, a new one starts where the robot is put
            if mode == M_RESTART and ls[S_RESTART_READY] == 0:
                return R_RESTART  # the driver draws the pose with the task's sampler and the learner's rng
            ls[S_RESTART_READY] = 0
            x, y, th = lf[F_START], lf[F_START + 1], _wire_yaw(lf[F_START + 2])
            if ls[S_LAST] >= 0:
                t_ends[ls[S_LAST]] += 1.0
            if rep is not None:
                replay_close(rep[0], rep[1])
            lf[0], lf[1], lf[2], lf[3], lf[4], lf[5] = x, y, _remainder(th), 0.0, 0.0, 0.0
            s = _sense(lf, seg, rays, fp, ip, raw, r, sel, m1, c1, table, scr, xs)
            t_starts[s] += 1.0
            visits[s] += 1.0
            ls[S_LAST], ls[S_STATE] = s, s
            ls[S_TELEPORTS] += 1
            rc[0], rc[1] = 0, 0
            ls[S_RUN] = 0
            if ga is not None and mode == M_EVAL_BEGIN:
                ga[5][0] = s  # es
                ls[S_EK] = 0
                ls[S_MODE] = M_EVAL
            else:
                ls[S_MODE] = M_TTD if li[J_ALGO] == 0 else M_GREEDY_BEGIN
            continue
        if ga is not None and mode == M_GREEDY_BEGIN:
            gs, gp = ga[0], ga[1]
            rc[0], rc[1] = 0, 0
            ls[S_RUN] = 0
            gp[0, 0], gp[0, 1], gp[0, 2] = lf[0], lf[1], _wire_yaw(_remainder(lf[2]))
            gs[0] = ls[S_STATE]
            ls[S_GN] = 1
            ls[S_MODE] = M_GREEDY
            continue
        resumed = False
        if rep is not None and rep[0][B_PENDING]:
            # called again after the replay burst that interrupted this step (R_REPLAY): its reaction below
            rep[0][B_PENDING] = 0
            a, rew, s2 = rep[0][B_PEND_A], rep[13][0], ls[S_STATE]
            resumed = True
        if not resumed:
            code = _pre_act(ls, li, flags, tl)
            if code:
                return code
            if ga is not None and mode == M_GREEDY and ls[S_GN] >= ga[0].shape[0]:
                ls[S_GROW] = G_GREEDY
                return R_GROW
            # -- the action of this mode --------------------------------------------------------------
            s = ls[S_STATE]
            if mode == M_TTD or ga is None:
                if np.random.random() < lp[L_EPS]:
                    a = np.random.randint(0, n_actions)
                else:
                    a = argmax_row(q, s)
            elif mode == M_GREEDY:
                a = argmax_row(q, s)
            else:  # M_EVAL
                pop, mutable = ga[2], ga[3]
                a = pop[ls[S_CHROM], s] if mutable[s] else argmax_row(q, s)
            # -- one robot step: simulator, wire, encoder, reinforcement, TTD, Markov counts ------------
            bump = motion_step(seg, fp, ip, body, nrm, pen, lin, angular[a])
            s2 = _sense(lf, seg, rays, fp, ip, raw, r, sel, m1, c1, table, scr, xs)
            rew = _wall_reward(r, bump, close, side, fp)
            ttd_observe(q, lp, m, pw, rmax, rs, ra, rr, rc, s, a, rew, s2)
            counts[s, s2] += 1.0
            visits[s2] += 1.0
            ls[S_LAST], ls[S_STATE] = s2, s2
            t = ls[S_STEPS]
            flags[t] = 1 if rew < 0.0 else 0
            ls[S_STEPS] = t + 1
            if rew < 0.0:
                ls[S_NEG] += 1
                ls[S_RUN] += 1
            else:
                ls[S_RUN] = 0
            if rep is not None:  # Learner.act: record the step; a due burst runs before the learner's reaction
                rb = rep[0]
                replay_record(rb, rep[1], rep[2], rep[3], rep[4], s, a, rew, s2, _NOT_TERMINAL)
                if rb[B_SINCE] >= rb[B_EVERY] and rb[B_NSEG] > 0:
                    rb[B_PENDING], rb[B_PEND_A], rep[13][0] = 1, a, rew
                    return R_REPLAY
        # -- what the learner does with it -------------------------------------------------------------
        if mode == M_TTD or ga is None:
            if ls[S_RUN] >= li[J_RESET_AFTER]:
                ttd_end(q, lp, m, rmax, rs, ra, rr, rc, s2, _NOT_TERMINAL)
                ls[S_MODE] = M_RESTART
        elif mode == M_GREEDY:
            gs, gp = ga[0], ga[1]
            gn = ls[S_GN]
            gp[gn, 0], gp[gn, 1], gp[gn, 2] = lf[0], lf[1], _wire_yaw(_remainder(lf[2]))
            gs[gn] = s2
            gn += 1
            ls[S_GN] = gn
            limit = li[J_PROBLEM_NEG]
            if ls[S_RUN] >= limit:
                ttd_end(q, lp, m, rmax, rs, ra, rr, rc, s2, _NOT_TERMINAL)
                first_bad = gn - limit  # frame index of the first negative reinforcement
                proper = first_bad - 1
                k = li[J_LEARNT_MARGIN]
                if proper > k:
                    for i in range(proper - k):
                        locked[gs[i]] = True
                lo = max(0, proper - k)
                focus[:] = False
                for i in range(lo, gn):
                    locked[gs[i]] = False
                    focus[gs[i]] = True
                n_locked = 0  # locked.sum() (an array method compiles a kernel of its own)
                for i in range(locked.shape[0]):
                    n_locked += 1 if locked[i] else 0
                ls[S_LOCKED] = n_locked
                start = max(0, first_bad - li[J_BACKTRACK])
                lf[F_START], lf[F_START + 1], lf[F_START + 2] = gp[start, 0], gp[start, 1], gp[start, 2]
                ls[S_TO_FAIL] = first_bad - start
                ls[S_HORIZON] = ls[S_TO_FAIL] + li[J_SOLVE_MARGIN]
                ls[S_LP] += 1
                if li[J_CLOSE_TRAJ] and ls[S_LAST] >= 0:
                    t_ends[ls[S_LAST]] += 1.0
                    ls[S_LAST] = -1
                ls[S_CHROM] = 0
                ls[S_MODE] = M_EVAL_BEGIN
                return R_EXPLORE
        else:  # M_EVAL
            fitness, es, ea, er, bs, ba, br = ga[4], ga[5], ga[6], ga[7], ga[8], ga[9], ga[10]
            k = ls[S_EK]
            ea[k], er[k], es[k + 1] = a, rew, s2
            k += 1
            ls[S_EK] = k
            horizon = ls[S_HORIZON]
            limit = li[J_PROBLEM_NEG]
            fit = -1
            if ls[S_RUN] >= limit:
                fit = k - limit
            elif k >= horizon:
                fit = horizon
            if fit >= 0:
                ttd_end(q, lp, m, rmax, rs, ra, rr, rc, s2, _NOT_TERMINAL)
                i = ls[S_CHROM]
                better = True
                for j in range(i):
                    if fitness[j] >= fit:
                        better = False
                fitness[i] = fit
                if better:
                    for j in range(k):
                        bs[j], ba[j], br[j] = es[j], ea[j], er[j]
                    bs[k] = es[k]
                    ls[S_BEST_N] = k
                i += 1
                ls[S_CHROM] = i
                if fit >= horizon or i >= ls[S_NPOP]:
                    nb = ls[S_BEST_N]
                    for _rep in range(li[J_REPLAYS]):  # paper II.B: the best sequence off-line
                        for j in range(nb):
                            ttd_observe(q, lp, m, pw, rmax, rs, ra, rr, rc, bs[j], ba[j], br[j], bs[j + 1])
                        ttd_end(q, lp, m, rmax, rs, ra, rr, rc, bs[nb], _NOT_TERMINAL)
                    ls[S_REPLAYS] += li[J_REPLAYS]
                    ls[S_GEN] += 1
                    ls[S_MODE] = -1  # the driver decides: next generation, carry on greedy, or restart
                    return R_GENERATION
                ls[S_MODE] = M_EVAL_BEGIN


def _refresh_cache() -> None:
    import sys

    from . import kernel_layout, kernels, learning_layout
    from .kernel_cache import refresh_cache

    refresh_cache(
        sys.modules[__name__],
        (
            kernels,
            kernel_layout,
            learning_layout,
        ),
    )


_refresh_cache()
