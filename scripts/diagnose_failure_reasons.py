"""Why does one learnt policy fail? Learns one seed (optionally with --set-like overrides), then drives its final
greedy policy 4 times from every start of the training and test maps and prints, for every failing run, which
sonars were too close (or too far) at the first negative of the failing run, and the 1 m cell.

    .venv/bin/python scripts/diagnose_failure_reasons.py SEED "key=v,key=v" BUDGET_MINUTES
"""

import collections
import os
import sys

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402
import yaml  # noqa: E402

from rlga_ros.core.config import load_learning_config, task_preset  # noqa: E402
from rlga_ros.core.env import ControlEnv  # noqa: E402
from rlga_ros.core.evaluation import run_policy  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.simulator import Simulator  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402

sets = dict(x.split("=", 1) for x in sys.argv[2].split(",")) if len(sys.argv) > 2 and sys.argv[2] else {}
sets = {k: yaml.safe_load(v) for k, v in sets.items()}
budget = float(sys.argv[3]) if len(sys.argv) > 3 else 120
sets["convergence.budget_minutes"] = budget
cfg = load_learning_config([str(task_preset("wall_following")), "manual"], sets)
run = build_run(cfg, int(sys.argv[1]))
res = run.run()
pol = run.learner.greedy()
print(
    "converged",
    res.converged,
    res.learning_minutes,
    "lp",
    run.learner.stats.local_problems,
    "unsolved",
    run.learner.stats.unsolved,
    "gens",
    run.learner.stats.generations,
)
p = cfg.wall_following
for m in ("training", "test"):
    w = load_map(m)
    task = make_task(cfg.task, w, cfg)
    reasons = collections.Counter()
    cells = collections.Counter()
    ok = 0
    n = 0
    for i, st in enumerate(w.starts):
        for k in range(4):
            seed = 777000 + 100 * i + k
            env = ControlEnv(Simulator(w, cfg.robot, cfg.sonar, seed=seed), run.encoder, task, run.actions)
            r = run_policy(pol, env, task, 2000, st, np.random.default_rng(seed), record=True)
            n += 1
            if not r.failed:
                ok += 1
                continue
            j = r.proper_steps  # first negative of the failing run
            rr = r.ranges[j + 1]
            close = rr[list(p.close_sonars)].min() < p.d_min
            far = rr[list(p.side_sonars)].min() > p.d_max
            which = [int(i) for i in p.close_sonars if rr[i] < p.d_min]
            reasons[("close" + str(which)) if close else ("far" if far else "bump")] += 1
            x, y, _ = r.poses[j + 1]
            cells[(round(x), round(y))] += 1
    print(m, f"{ok}/{n}", dict(reasons), cells.most_common(6))
