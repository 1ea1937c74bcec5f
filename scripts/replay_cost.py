#!/usr/bin/env python3
"""What experience replay costs in the compiled learning loop (docs/PERFORMANCE.md, "Experience replay in
the compiled loop"): robot steps per CPU second of compiled RL-GA and TTD runs with replay off and on
(``replay.buffer_steps=6000,replay.lam=0.8``), the two interleaved (off, on, on, off, ...) so that a drift
of the host's speed hits both alike.

Figures per run: the kernels alone (the training steps and the replay bursts: what replay adds to;
the per-generation Python and the checks run outside them), the learning loop alone (no convergence checks:
``check_every_steps`` beyond the budget, so every run takes exactly ``--steps`` robot steps) and the loop
with its checks (the default interval; a run that converges stops early). The last two also move with
what is learnt (more local problems, more generations; a better policy's checks run longer), so replay
changes them through learning as well as by its own cost. Kernels are loaded (or compiled) before any
timing.

    .venv/bin/python scripts/replay_cost.py --steps 24000 --repeats 3 --seeds 4,5
"""

from __future__ import annotations

import argparse
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: single-threaded CPU figures

from rlga_ros.core.config import load_task_config  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402

ON = {"replay.buffer_steps": 6000, "replay.lam": 0.8}


def timed(algo: str, seed: int, steps: int, replay: bool, checks: bool) -> dict:
    over = {"algo": algo, "learning.backend": "compiled", "convergence.budget_minutes": steps * 0.3 / 60.0}
    if not checks:
        over["convergence.check_every_steps"] = 10**7
    if replay:
        over.update(ON)
    run = build_run(load_task_config("wall_following", ["manual"], over), seed)
    sess, kernel = run.session, [0.0]
    call = sess._call

    def timed_call():  # the kernels alone: the training steps and the replay bursts, no per-generation Python
        c = time.process_time()
        try:
            return call()
        finally:
            kernel[0] += time.process_time() - c

    sess._call = timed_call

    class Kernels:  # the driver's kernels, the replay burst timed like the loop (it runs between two calls)
        def __getattr__(self, name):
            return getattr(kernels, name)

        def replay_burst(self, *args):
            c = time.process_time()
            try:
                return kernels.replay_burst(*args)
            finally:
                kernel[0] += time.process_time() - c

    kernels, sess._k = sess._k, Kernels()
    c0, w0 = time.process_time(), time.perf_counter()
    run.run()
    cpu, wall = time.process_time() - c0, time.perf_counter() - w0
    n = sess.robot_steps
    extra = run.learner.stats.extra
    return {
        "steps": n,
        "cpu": cpu,
        "kernel_cpu": kernel[0],
        "wall": wall,
        "steps_per_cpu_s": n / cpu,
        "replayed_steps": extra.get("replayed_steps", 0),
        "generations": run.learner.stats.generations,
        "checks": len(sess.checks),
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=24000, help="robot steps of each run (the budget)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seeds", default="4,5")
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    for algo in ("rlga", "ttd"):  # load or compile the kernels of both paths, off and on
        for replay in (False, True):
            timed(algo, 1, 400, replay, True)
    rows = []
    for rep in range(a.repeats):
        for algo in ("rlga", "ttd"):
            for checks in (False, True):
                order = (False, True) if rep % 2 == 0 else (True, False)
                for seed in seeds:
                    for replay in order:
                        r = timed(algo, seed, a.steps, replay, checks)
                        r.update(algo=algo, seed=seed, replay=replay, checks=checks, repeat=rep)
                        rows.append(r)
                        print(json.dumps(r), flush=True)
    print("summary: robot steps per CPU second (sum of steps / sum of CPU), replay off -> on")
    for algo in ("rlga", "ttd"):
        for checks in (False, True):
            line = []
            for replay in (False, True):
                sel = [r for r in rows if r["algo"] == algo and r["checks"] == checks and r["replay"] == replay]
                steps, cpu = sum(r["steps"] for r in sel), sum(r["cpu"] for r in sel)
                kcpu, wall = sum(r["kernel_cpu"] for r in sel), sum(r["wall"] for r in sel)
                replayed, gens = sum(r["replayed_steps"] for r in sel), sum(r["generations"] for r in sel)
                line.append(
                    f"{steps / cpu:,.0f}/s, kernels alone {steps / kcpu:,.0f}/s ({cpu:.2f} s CPU, {wall:.2f} s wall; "
                    f"{replayed / steps:.2f} replayed/step, {1000 * gens / steps:.1f} generations/1000 steps)"
                )
            what = "with checks" if checks else "learning only"
            print(f"  {algo:4s} {what}:\n    off {line[0]}\n    on  {line[1]}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
