"""Where converged policies fail when re-judged in fresh test-map runs (docs/LEARNING.md, robustness).

    .venv/bin/python scripts/diagnose_fresh_failures.py [--seeds 1..12] [--budget-minutes 120] [--fresh 6]

Learns each seed with RL-GA and TTD (manual parameters) as `rlga seeds` does, re-judges every converged
policy in ``--fresh`` fresh runs exactly as `rlga seeds` (same starts, same noise seeds), and for every
failing run prints where it failed (rounded to the metre), why, and how often the learner had visited
the states of the last steps before the failure.
"""

from __future__ import annotations

import argparse
import collections
import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core.config import load_learning_config  # noqa: E402
from rlga_ros.core.evaluation import ConvergenceCheck  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.seeds import parse_range  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1..12")
    ap.add_argument("--budget-minutes", type=float, default=120.0)
    ap.add_argument("--fresh", type=int, default=6)
    args = ap.parse_args()
    spots, reasons, rows = collections.Counter(), collections.Counter(), []
    for algo in ("rlga", "ttd"):
        for seed in parse_range(args.seeds):
            cfg = load_learning_config(["manual"], {"algo": algo, "convergence.budget_minutes": args.budget_minutes})
            run = build_run(cfg, seed)
            if not run.run().converged:
                continue
            policy, visits = run.learner.greedy(), run.learner.transitions.visits
            judge = ConvergenceCheck(
                run.test_world,
                run.encoder,
                run.check.task,
                run.actions,
                cfg.convergence.steps,
                0,
                99_991 + seed,
                runs=1,
                sim_kwargs={"robot": cfg.robot, "sonar": cfg.sonar},
            )
            for i in range(args.fresh):  # as rlga_ros.seeds.rejudge_policy
                judge.starts = [run.test_world.starts[i % len(run.test_world.starts)]]
                res = judge(policy, record=True)
                if not res.failed:
                    continue
                k = res.proper_steps
                x, y = (int(v) for v in np.round(res.poses[k, :2]))
                spots[(algo, x, y)] += 1
                reasons[(algo, res.failure_reason)] += 1
                rows.append((algo, seed, i, x, y, [int(visits[s]) for s in res.states[max(0, k - 5) : k + 4]]))
    for algo, seed, i, x, y, v in rows:
        print(f"{algo} seed {seed} fresh run {i}: failed near ({x}, {y}) m; visits of the states around it {v}")
    print("failure reasons:", dict(reasons))
    print("most frequent spots (algo, x, y): count")
    for (algo, x, y), n in spots.most_common(10):
        print(f"  {algo} ({x}, {y}): {n}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
