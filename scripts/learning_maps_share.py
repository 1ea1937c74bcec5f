#!/usr/bin/env python3
"""Where the robot time goes with several learning maps (docs/LEARNING.md, "Learning in several maps").

Learns the manual RL-GA (or ``--algo ttd``) on the compiled loop with ``train_map`` = ``--maps`` for each seed
and prints, per seed, the restarts and the robot steps spent in each map (``LearningRun.map_steps``); then
the totals. The runs are those of ``rlga compare --variant multi:learning.backend=compiled,train_map=...``
(same config, same seeds), without the fresh re-test.

    .venv/bin/python scripts/learning_maps_share.py --seeds 1..30 --budget-minutes 120
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from rlga_ros.core.config import load_learning_config  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.paths import config_dir  # noqa: E402


def parse_seeds(text: str) -> list[int]:
    if ".." in text:
        a, b = text.split("..")
        return list(range(int(a), int(b) + 1))
    return [int(x) for x in text.split(",")]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--maps", default="training,learn_tloop,learn_long,learn_lcorr")
    ap.add_argument("--seeds", default="1..30")
    ap.add_argument("--budget-minutes", type=float, default=120.0)
    ap.add_argument("--algo", default="rlga", choices=("rlga", "ttd"))
    args = ap.parse_args()
    over = {
        "train_map": args.maps,
        "algo": args.algo,
        "learning.backend": "compiled",
        "convergence.budget_minutes": args.budget_minutes,
    }
    cfg = load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], over)
    names = args.maps.split(",")
    total = dict.fromkeys(names, 0)
    restarts, c0, t0 = [], time.process_time(), time.perf_counter()
    print("seed converged restarts " + " ".join(names))
    for seed in parse_seeds(args.seeds):
        run = build_run(cfg, seed)
        res = run.run()
        steps = run.map_steps()
        restarts.append(run.task.restarts)
        for k, v in steps.items():
            total[k] += v
        print(seed, res.converged, run.task.restarts, " ".join(str(steps[n]) for n in names), flush=True)
    all_steps = sum(total.values())
    print("share of robot time: " + ", ".join(f"{n} {total[n] / all_steps:.3f}" for n in names))
    print(
        f"restarts per run: median {sorted(restarts)[len(restarts) // 2]}, min {min(restarts)}, max {max(restarts)}; "
        f"{time.process_time() - c0:.0f} s CPU, {time.perf_counter() - t0:.0f} s wall"
    )


if __name__ == "__main__":
    main()
