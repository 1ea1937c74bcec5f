#!/usr/bin/env python3
"""Is stepping B robots (B seeds) together in one numba kernel faster per robot step than stepping them
one after another? (issue 12, item 3; docs/PERFORMANCE.md "Items 3 and 4").

The work that dominates a 30-seed study: judging rollouts and the training step, i.e. per robot step the
motion with wall contact, the noisy sonar ring, the wire, the SOM state and the reinforcement (the
existing kernels of ``core/kernels.py``, on the test map, a distilled greedy policy; a robot that bumps
is put back at its start, so every robot makes every step). Four ways to step B robots, the same
``B × T`` robot steps each (T = ``--robot-steps`` / B):

- ``sequential``: robot after robot, each for T steps (what ``rlga seeds`` does, one seed at a time);
- ``lockstep``: step t of every robot, then step t + 1 (the same scalar kernels, round-robin);
- ``simd``: lockstep with the sonar's geometry computed for all B robots at once, robots innermost
  (structure of arrays, branch-free: the loop the compiler can vectorise across robots), then the noise
  draws and the SOM per robot — a prototype, its noiseless readings checked equal to ``sonar_at``'s;
- ``prange`` (``--prange``): ``sequential`` with the robots spread over numba's threads (``parallel=True``)
  against the same work in two processes (what ``--jobs 2`` does), wall and CPU time.

All draw from numba's generator; in ``lockstep``/``simd`` the robots' draws interleave (a real batched
run would need a generator per robot): timing only. CPU time per robot step (``time.process_time``), the
best of ``--repeats``.

    .venv/bin/python scripts/batched_stepping.py [--robot-steps 102400] [--repeats 3] [--prange]
"""

from __future__ import annotations

import argparse
import math
import os
import subprocess
import sys
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: single-threaded CPU figures

import numpy as np  # noqa: E402
from numba import njit, prange  # noqa: E402

from rlga_ros.core import compiled as C  # noqa: E402
from rlga_ros.core import kernels as K  # noqa: E402
from rlga_ros.core.kernel_layout import F_LIN, I_K, I_N  # noqa: E402

_MISS = 1e30


@njit(cache=True)
def _step(b, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen, states, starts,
          raw, r, scr, xs, noise):  # fmt: skip
    """One control step of robot b: motion, noisy sonar, wire, SOM, reinforcement (a bump: back to its start)."""
    s = st[b]
    bump = K.motion_step(seg, fp, ip, s, nrm[b], pen[b], fp[F_LIN], angular[pol[states[b]]])
    K.sonar_at(seg, rays, fp, ip, s[0], s[1], s[2], noise, raw, scr)
    K._wire(raw, r)
    states[b] = K.som_state_in(r, sel, m1, c1, table, fp, ip, xs)
    rew = K._wall_reward(r, bump, close, side, fp)
    if bump:
        p = starts[b % starts.shape[0]]
        s[0], s[1], s[2], s[3], s[4], s[5] = p[0], p[1], p[2], 0.0, 0.0, 0.0
    return rew


@njit(cache=True)
def run_sequential(T, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen, states,
                   starts, noise):  # fmt: skip
    n = ip[I_N]
    raw, r, xs = np.empty(n), np.empty(n), np.empty(sel.shape[0])
    scr = K.sonar_scratch(seg, ip)
    acc = 0.0
    for b in range(st.shape[0]):
        for _t in range(T):
            acc += _step(b, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen,
                         states, starts, raw, r, scr, xs, noise)  # fmt: skip
    return acc


@njit(cache=True)
def run_lockstep(T, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen, states,
                 starts, noise):  # fmt: skip
    n = ip[I_N]
    raw, r, xs = np.empty(n), np.empty(n), np.empty(sel.shape[0])
    scr = K.sonar_scratch(seg, ip)
    acc = 0.0
    for _t in range(T):
        for b in range(st.shape[0]):
            acc += _step(b, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen,
                         states, starts, raw, r, scr, xs, noise)  # fmt: skip
    return acc


@njit(cache=True, error_model="numpy")
def sonar_geometry_batch(seg, rays, ip, X, Y, TH, D, CS):
    """Nearest hit and its |cos incidence| of every ray of B robots, robots innermost and branch-free
    (``D``, ``CS``: (n*k, B)); the same hits as ``sonar_at`` (strict ``<`` in wall order)."""
    n, k = ip[I_N], ip[I_K]
    B = X.shape[0]
    c, s = np.cos(TH), np.sin(TH)
    for q in range(n * k):
        for b in range(B):
            D[q, b] = _MISS
            CS[q, b] = 0.0
    for q in range(n * k):
        for m in range(seg.shape[0]):
            x1, y1, ux, uy, L = seg[m, 0], seg[m, 1], seg[m, 2], seg[m, 3], seg[m, 4]
            for b in range(B):
                ox = X[b] + c[b] * rays[q, 0] - s[b] * rays[q, 1]
                oy = Y[b] + s[b] * rays[q, 0] + c[b] * rays[q, 1]
                rx = c[b] * rays[q, 2] - s[b] * rays[q, 3]
                ry = s[b] * rays[q, 2] + c[b] * rays[q, 3]
                ax, ay = x1 - ox, y1 - oy
                den = rx * uy - ry * ux
                dist = (ax * uy - ay * ux) / den
                t = (ax * ry - ay * rx) / den
                ok = (den != 0.0) & (dist >= 0.0) & (dist < D[q, b]) & (t >= 0.0) & (t <= L)
                D[q, b] = dist if ok else D[q, b]
                CS[q, b] = min(abs(den), 1.0) if ok else CS[q, b]


@njit(cache=True)
def run_simd(T, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen, states,
             starts, noise):  # fmt: skip
    n, k = ip[I_N], ip[I_K]
    B = st.shape[0]
    raw, r, xs = np.empty(n), np.empty(n), np.empty(sel.shape[0])
    X, Y, TH = np.empty(B), np.empty(B), np.empty(B)
    D, CS = np.empty((n * k, B)), np.empty((n * k, B))
    bumps = np.zeros(B, np.bool_)
    acc = 0.0
    for _t in range(T):
        for b in range(B):
            s = st[b]
            bumps[b] = K.motion_step(seg, fp, ip, s, nrm[b], pen[b], fp[F_LIN], angular[pol[states[b]]])
            X[b], Y[b], TH[b] = s[0], s[1], s[2]
        sonar_geometry_batch(seg, rays, ip, X, Y, TH, D, CS)
        for b in range(B):
            K.sonar_readings(fp, ip, D[:, b], CS[:, b], noise, raw)  # sonar_at's second pass
            K._wire(raw, r)
            states[b] = K.som_state_in(r, sel, m1, c1, table, fp, ip, xs)
            acc += K._wall_reward(r, bumps[b], close, side, fp)
            if bumps[b]:
                p = starts[b % starts.shape[0]]
                s = st[b]
                s[0], s[1], s[2], s[3], s[4], s[5] = p[0], p[1], p[2], 0.0, 0.0, 0.0
    return acc


@njit(cache=True, parallel=True)
def run_prange(T, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen, states,
               starts, noise):  # fmt: skip
    """``run_sequential`` with the robots spread over numba's threads (each its own work space)."""
    n = ip[I_N]
    B = st.shape[0]
    out = np.zeros(B)
    for b in prange(B):
        raw, r, xs = np.empty(n), np.empty(n), np.empty(sel.shape[0])
        scr = K.sonar_scratch(seg, ip)
        acc = 0.0
        for _t in range(T):
            acc += _step(b, pol, angular, seg, rays, fp, ip, sel, m1, c1, table, close, side, st, nrm, pen,
                         states, starts, raw, r, scr, xs, noise)  # fmt: skip
        out[b] = acc
    return out.sum()


def setup():
    from rlga_ros.bench import _judge_policy

    policy, cfg, enc, world, task, acts = _judge_policy()
    j = C.CompiledJudge(world, enc, task, acts, cfg.robot, cfg.sonar)
    starts = np.array([j.start_pose(s) for s in world.starts])
    return j, np.ascontiguousarray(policy, dtype=np.int64), starts


def fresh(B, starts):
    st = np.zeros((B, 6))
    st[:, :3] = starts[np.arange(B) % len(starts)]
    return st, np.zeros((B, 8, 2)), np.zeros((B, 8)), np.zeros(B, np.int64)


def time_mode(fn, j, pol, starts, B, T, repeats, noise=True):
    best_cpu = best_wall = math.inf
    for _ in range(repeats):
        st, nrm, pen, states = fresh(B, starts)
        K.seed_noise(1)
        c, w = time.process_time(), time.perf_counter()
        fn(T, pol, j.angular, j.seg, j.rays, j.fp, j.ip, j.sel, j.m1, j.c1, j.table, j.close, j.side,
           st, nrm, pen, states, starts, noise)  # fmt: skip
        best_cpu = min(best_cpu, time.process_time() - c)
        best_wall = min(best_wall, time.perf_counter() - w)
    return best_cpu, best_wall


def check_geometry(j, starts):
    """The batch geometry's noiseless readings equal sonar_at's at 512 poses (else the timing is void)."""
    rng = np.random.default_rng(0)
    B = 512
    X = starts[np.arange(B) % len(starts), 0] + rng.normal(0, 0.3, B)
    Y = starts[np.arange(B) % len(starts), 1] + rng.normal(0, 0.3, B)
    TH = starts[np.arange(B) % len(starts), 2] + rng.normal(0, 1.0, B)
    n, k = j.ip[I_N], j.ip[I_K]
    D, CS = np.empty((n * k, B)), np.empty((n * k, B))
    sonar_geometry_batch(j.seg, j.rays, j.ip, X, Y, TH, D, CS)
    a, b = np.empty(n), np.empty(n)
    for i in range(B):
        K.sonar_ring(j.seg, j.rays, j.fp, j.ip, X[i], Y[i], TH[i], False, a)
        K.sonar_readings(j.fp, j.ip, D[:, i], CS[:, i], False, b)
        if not np.array_equal(a, b):
            raise SystemExit(f"batch geometry differs from sonar_at at pose {i}: {a} vs {b}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--robot-steps", type=int, default=102_400)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--batches", default="1,8,64,512")
    ap.add_argument("--prange", action="store_true", help="also numba threads against two processes")
    ap.add_argument("--child", type=int, default=0, help=argparse.SUPPRESS)
    a = ap.parse_args()
    j, pol, starts = setup()
    modes = {"sequential": run_sequential, "lockstep": run_lockstep, "simd": run_simd}
    if a.child:  # one of the two processes of the --jobs 2 comparison: B robots sequentially
        time_mode(run_sequential, j, pol, starts, 1, 10, 1)
        c, w = time_mode(run_sequential, j, pol, starts, a.child, a.robot_steps // a.child, 1)
        print(c, w)
        return
    for f in modes.values():  # compile / load outside the timing
        time_mode(f, j, pol, starts, 2, 3, 1)
    check_geometry(j, starts)
    print(f"CPU µs per robot step (best of {a.repeats}; {a.robot_steps} robot steps per figure; noisy sonar)")
    print(f"{'B':>5} " + " ".join(f"{m:>12}" for m in modes))
    for B in (int(x) for x in a.batches.split(",")):
        T = max(a.robot_steps // B, 1)
        row = [1e6 * time_mode(f, j, pol, starts, B, T, a.repeats)[0] / (B * T) for f in modes.values()]
        print(f"{B:>5} " + " ".join(f"{v:12.2f}" for v in row), flush=True)
    if a.prange:
        import numba

        B = 64
        T = a.robot_steps // B
        time_mode(run_prange, j, pol, starts, 2, 3, 1)
        c, w = time_mode(run_prange, j, pol, starts, B, T, a.repeats)
        print(f"prange over {B} robots, {numba.get_num_threads()} threads: {1e6 * c / (B * T):.2f} µs CPU, "
              f"{1e6 * w / (B * T):.2f} µs wall a robot step")  # fmt: skip
        procs = [
            subprocess.Popen(
                [sys.executable, __file__, "--child", str(B // 2), "--robot-steps", str(a.robot_steps // 2)],
                stdout=subprocess.PIPE,
                text=True,
            )  # fmt: skip
            for _ in range(2)
        ]
        w0 = time.perf_counter()
        outs = [p.communicate()[0].split() for p in procs]
        cpu = sum(float(o[-2]) for o in outs)
        wall = max(float(o[-1]) for o in outs)
        print(f"two processes, {B // 2} robots each: {1e6 * cpu / (B * T):.2f} µs CPU, {1e6 * wall / (B * T):.2f} µs "
              f"wall a robot step (kernel time; whole processes {time.perf_counter() - w0:.1f} s wall)")  # fmt: skip


if __name__ == "__main__":
    main()
