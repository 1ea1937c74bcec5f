#!/usr/bin/env python3
"""Where a compiled robot step's time goes (issue 12, docs/PERFORMANCE.md "Per-step cost").

Prints, CPU time throughout (``time.process_time``):

- per map: walls, wall × cone pairs per pose, how many survive the per-cone wedge cull, and how many
  walls lie within max range (+ 0.3 m) of the robot: what a range cull could still remove;
- the sonar's cost at 50,000 poses near the starts, without and with noise, and of the cull alone;
- in a compiled learning run of each learner (seed 1, 20,000 robot steps, checks every 200): the checks'
  runs and steps, the kernel time per check step, the Python around each run and each check, and (RL-GA)
  χ (``genetic_kernels.active_states_balanced``, then ``active_states`` if a chain is unbalanced) per call
  and per robot step.

With ``--jit``: instead, in a fresh process with an empty numba cache, the CPU seconds of the judge's
warm-up and of the learning loops' (``learning.warm_up_compiled``), then each compiled function's compile
time from numba's ``numba:compile`` events (exclusive: without the compiles nested in it, its callees and
numba's own overloads, which have rows of their own), the part of it in LLVM (``numba:llvm_lock`` held:
optimisation and code generation; the rest is numba's typing and lowering in Python), and every kernel
compiled for more than one signature.

    .venv/bin/python scripts/kernel_profile.py [--jit]
"""

from __future__ import annotations

import dataclasses
import math
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: single-threaded CPU figures

import numpy as np  # noqa: E402
from numba import njit

from rlga_ros.core import compiled as C
from rlga_ros.core import genetic_kernels as GK
from rlga_ros.core import kernels as K
from rlga_ros.core.actions import ActionSet
from rlga_ros.core.config import LearningConfig
from rlga_ros.core.kernel_layout import F_MAXR, I_K, I_N
from rlga_ros.core.learning import build_run, resolve_som
from rlga_ros.core.maps import load_map
from rlga_ros.core.som import StateEncoder
from rlga_ros.core.tasks import make_task


@njit
def _count(seg, rays, fp, ip, xs, ys, ths):
    """(surviving wall × cone pairs, walls within max range + 0.3 m), summed over the poses."""
    n, k = ip[I_N], ip[I_K]
    surv = near = 0
    for p in range(xs.shape[0]):
        x, y, th = xs[p], ys[p], ths[p]
        c, s = math.cos(th), math.sin(th)
        for m in range(seg.shape[0]):
            t = min(max((x - seg[m, 0]) * seg[m, 2] + (y - seg[m, 1]) * seg[m, 3], 0.0), seg[m, 4])
            dx, dy = seg[m, 0] + t * seg[m, 2] - x, seg[m, 1] + t * seg[m, 3] - y
            near += dx * dx + dy * dy < (fp[F_MAXR] + 0.3) ** 2
        for i in range(n):
            q0, q1, qm = i * k, i * k + k - 1, i * k + k // 2
            ox = x + c * rays[q0, 0] - s * rays[q0, 1]
            oy = y + s * rays[q0, 0] + c * rays[q0, 1]
            r0x, r0y = c * rays[q0, 2] - s * rays[q0, 3], s * rays[q0, 2] + c * rays[q0, 3]
            r1x, r1y = c * rays[q1, 2] - s * rays[q1, 3], s * rays[q1, 2] + c * rays[q1, 3]
            cx, cy = c * rays[qm, 2] - s * rays[qm, 3], s * rays[qm, 2] + c * rays[qm, 3]
            for m in range(seg.shape[0]):
                ax, ay, bx, by = seg[m, 0] - ox, seg[m, 1] - oy, seg[m, 5] - ox, seg[m, 6] - oy
                if r0x * ay - r0y * ax < 0.0 and r0x * by - r0y * bx < 0.0:
                    continue
                if r1x * ay - r1y * ax > 0.0 and r1x * by - r1y * bx > 0.0:
                    continue
                if cx * ax + cy * ay < 0.0 and cx * bx + cy * by < 0.0:
                    continue
                surv += 1
    return surv, near


@njit
def _sonar_loop(seg, rays, fp, ip, xs, ys, ths, noise, out):
    scr = K.sonar_scratch(seg, ip)
    K.seed_noise(5)
    for p in range(xs.shape[0]):
        K.sonar_at(seg, rays, fp, ip, xs[p], ys[p], ths[p], noise, out, scr)


def maps_and_sonar(poses: int = 50_000) -> None:
    cfg = LearningConfig()
    enc = StateEncoder.load(resolve_som(cfg.som))
    for name in ("training", "test"):
        world = load_map(name)
        j = C.CompiledJudge(world, enc, make_task("wall_following", world, cfg), ActionSet(), cfg.robot, cfg.sonar)
        rng = np.random.default_rng(0)
        st = np.array([[s.x, s.y, s.theta] for s in world.starts])
        i = rng.integers(0, len(st), poses)
        xs = st[i, 0] + rng.normal(0, 0.3, poses)
        ys = st[i, 1] + rng.normal(0, 0.3, poses)
        ths = st[i, 2] + rng.normal(0, 1.0, poses)
        surv, near = _count(j.seg, j.rays, j.fp, j.ip, xs, ys, ths)
        S = j.seg.shape[0]
        print(
            f"{name}: {S} walls, {16 * S} wall x cone pairs a pose, {surv / poses:.1f} survive the wedge cull "
            f"({surv / poses / 16:.1f} a cone); {near / poses:.1f} walls within max range + 0.3 m"
        )
        out = np.empty(16)
        for noise in (False, True):
            _sonar_loop(j.seg, j.rays, j.fp, j.ip, xs[:10], ys[:10], ths[:10], noise, out)
            c = time.process_time()
            _sonar_loop(j.seg, j.rays, j.fp, j.ip, xs, ys, ths, noise, out)
            us = 1e6 * (time.process_time() - c) / poses
            print(f"  sonar_at {'with' if noise else 'without'} noise: {us:.2f} µs a ring")


def loop(algo: str, steps: int = 20_000, report: bool = True) -> None:
    cfg = LearningConfig(algo=algo)
    cfg = dataclasses.replace(
        cfg,
        learning=dataclasses.replace(cfg.learning, backend="compiled"),
        convergence=dataclasses.replace(
            cfg.convergence, rollouts="compiled", budget_minutes=steps * cfg.robot.control_period / 60.0
        ),
    )
    build_run(dataclasses.replace(cfg, convergence=dataclasses.replace(cfg.convergence, budget_minutes=0.5)), 1).run()
    run = build_run(cfg, 1)
    sess = run.session
    t = {"runs": 0, "steps": 0, "kernel": 0.0, "run": 0.0, "check": 0.0, "chi": 0.0, "chi_calls": 0}
    judge_run, rollout = C.CompiledJudge.run_prepared, K.rollout

    def timed_run(self, *a, **kw):  # a check's run (ConvergenceCheck calls run_prepared)
        c = time.process_time()
        r = judge_run(self, *a, **kw)
        t["run"] += time.process_time() - c
        t["runs"] += 1
        t["steps"] += r[0]
        return r

    def timed_rollout(*a):
        c = time.process_time()
        r = rollout(*a)
        t["kernel"] += time.process_time() - c
        return r

    def timed_chi(chi, count):
        def timed(*a):
            c = time.process_time()
            r = chi(*a)
            t["chi"] += time.process_time() - c
            t["chi_calls"] += count  # a call of active_states after active_states_balanced is the same χ
            return r

        return staticmethod(timed)

    check = sess._do_check

    def timed_check():
        c = time.process_time()
        check()
        t["check"] += time.process_time() - c

    C.CompiledJudge.run_prepared, K.rollout, sess._do_check = timed_run, timed_rollout, timed_check
    gk = getattr(sess, "_gk", None)  # the RL-GA's genetic kernels (TTD has none)
    if gk is not None:
        sess._gk = type("_GK", (), {n: staticmethod(getattr(gk, n)) for n in dir(gk) if not n.startswith("__")})
        sess._gk.active_states_balanced = timed_chi(GK.active_states_balanced, 1)
        sess._gk.active_states = timed_chi(GK.active_states, 0)
    try:
        c = time.process_time()
        sess.run()
        total = time.process_time() - c
    finally:
        C.CompiledJudge.run_prepared, K.rollout = judge_run, rollout
    n, nc = sess.robot_steps, len(sess.checks)
    if not report:
        return
    print(
        f"{algo}: {n} robot steps in {total:.3f} s CPU ({n / total:,.0f}/s); {nc} checks, {t['runs']} runs, "
        f"{t['steps']} check steps ({t['steps'] / n:.2f} a robot step); kernel {1e6 * t['kernel'] / t['steps']:.2f} "
        f"µs a check step; Python {1e6 * (t['run'] - t['kernel']) / t['runs']:.0f} µs around each run and "
        f"{1e6 * (t['check'] - t['run']) / nc:.0f} µs around each check; checks {1e6 * t['check'] / n:.2f} µs "
        f"a robot step"
    )
    if t["chi_calls"]:
        print(
            f"  chi solve: {t['chi_calls']} calls, {1e6 * t['chi'] / t['chi_calls']:.0f} µs each, "
            f"{1e6 * t['chi'] / n:.2f} µs a robot step"
        )


def jit() -> None:
    """(in the fresh process) compile everything, timing each compile."""
    import numba
    from numba.core import event

    from rlga_ros.core import learning, learning_kernels, reactive_kernels

    class Listener(event.Listener):
        """Each compile's CPU time without the compiles nested in it (its callees, numba's overloads),
        and of that the part spent holding numba's LLVM lock (optimisation passes and code generation)."""

        def __init__(self):
            self.t, self.stack, self.llvm0 = {}, [], 0.0

        def on_start(self, e):
            if e.kind == "numba:llvm_lock":
                self.llvm0 = time.process_time()
                return
            self.stack.append([e.data["dispatcher"].py_func.__qualname__, time.process_time(), 0.0, 0.0])

        def on_end(self, e):
            dt = time.process_time() - (self.llvm0 if e.kind == "numba:llvm_lock" else self.stack[-1][1])
            if e.kind == "numba:llvm_lock":
                if self.stack:
                    self.stack[-1][3] += dt
                return
            name, _, nested, llvm = self.stack.pop()
            if self.stack:
                self.stack[-1][2] += dt
            self.t.setdefault(name, []).append((dt - nested, llvm))

    lis = Listener()
    event.register("numba:compile", lis)
    event.register("numba:llvm_lock", lis)
    c0 = time.process_time()
    C.warm_up()
    c1 = time.process_time()
    learning.warm_up_compiled()
    c2 = time.process_time()
    print(f"judge {c1 - c0:.2f} s CPU, learning loops + reactive {c2 - c1:.2f} s, all {c2 - c0:.2f} s")
    rows = [r for ts in lis.t.values() for r in ts]
    print(f"  compiles {len(rows)}: {sum(r[0] for r in rows):.2f} s CPU, of it LLVM {sum(r[1] for r in rows):.2f} s")
    for name, ts in sorted(lis.t.items(), key=lambda kv: -sum(r[0] for r in kv[1]))[:25]:
        exc, llvm = sum(r[0] for r in ts), sum(r[1] for r in ts)
        print(f"  {exc:6.2f} s (LLVM {llvm:5.2f})  x{len(ts)}  {name}")
    for mod in (K, learning_kernels, GK, reactive_kernels):
        for name in dir(mod):
            f = getattr(mod, name)
            if (
                isinstance(f, numba.core.registry.CPUDispatcher)
                and len(f.signatures) > 1
                and f.__module__ == mod.__name__
            ):
                print(f"  {len(f.signatures)} signatures: {mod.__name__}.{name}: {f.signatures}")


def main() -> None:
    if "--jit" in sys.argv:
        with tempfile.TemporaryDirectory(prefix="rlga_numba_") as d:
            env = dict(os.environ, NUMBA_CACHE_DIR=d)
            subprocess.run([sys.executable, __file__, "--jit-child"], env=env, check=True)
        return
    if "--jit-child" in sys.argv:
        jit()
        return
    C.warm_up()
    maps_and_sonar()
    for algo in ("rlga", "ttd"):
        loop(algo, report=False)  # a first whole run loads every kernel and warms the Python paths
        loop(algo)


if __name__ == "__main__":
    main()
