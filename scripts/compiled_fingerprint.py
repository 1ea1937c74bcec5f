#!/usr/bin/env python3
"""A fingerprint of what the compiled paths learn (docs/PERFORMANCE.md): compiled RL-GA and TTD runs
(``learning.backend: compiled``, compiled judge, noise and checks included) of seeds 1-3 for 30,000 robot
steps each; prints each run's robot steps, checks, convergence and a hash of its Q-table, then one hash
over all Q-tables and check records. A change to the kernels that keeps results bit for bit keeps it.

    .venv/bin/python scripts/compiled_fingerprint.py
    PYTHONPATH=/path/to/other/checkout .venv/bin/python scripts/compiled_fingerprint.py   # another commit
    .venv/bin/python scripts/compiled_fingerprint.py replay.buffer_steps=6000   # KEY=VALUE overrides too
"""

from __future__ import annotations

import dataclasses
import hashlib
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: single-threaded CPU figures

import numpy as np  # noqa: E402

from rlga_ros.core.config import LearningConfig, load_learning_config, parse_overrides  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402


def main() -> None:
    over = parse_overrides(sys.argv[1:])  # KEY=VALUE overrides of the default configuration, as --set takes them
    h = hashlib.sha256()
    for algo in ("rlga", "ttd"):
        for seed in (1, 2, 3):
            cfg = load_learning_config([], dict(over, algo=algo)) if over else LearningConfig(algo=algo)
            cfg = dataclasses.replace(
                cfg,
                learning=dataclasses.replace(cfg.learning, backend="compiled"),
                convergence=dataclasses.replace(
                    cfg.convergence, rollouts="compiled", budget_minutes=30_000 * cfg.robot.control_period / 60.0
                ),
            )
            run = build_run(cfg, seed)
            run.run()
            s, q = run.session, np.ascontiguousarray(run.learner.q)
            h.update(q.tobytes())
            h.update(repr([(c.robot_steps, c.proper_steps, c.converged) for c in s.checks]).encode())
            print(algo, seed, s.robot_steps, len(s.checks), s.converged, hashlib.sha256(q.tobytes()).hexdigest()[:12])
    print("all", h.hexdigest()[:16])


if __name__ == "__main__":
    main()
