"""Where do the final policies of an `rlga compare` run fail? Per-place failure counts (issue 8: show why
a target is missed with measurements, not by loosening the judge).

Every row of ``DIR`` (an ``rlga compare --out`` directory; rows keep their final greedy policy) is
re-assessed with :func:`rlga_ros.core.assessment.assess` in ``--maps`` (``--seeds`` fresh runs per start,
the assessment's own noise seeds), and the places where the failed runs stopped are summed over all
policies, per 1 m cell, with the reason of the failure (too close ahead / too close right / too far).

    .venv/bin/python scripts/failure_places.py runs/compare-long480 --maps test,training --seeds 2
    .venv/bin/python scripts/failure_places.py runs/compare --label replay --only-converged --seeds 10 \
        --maps test,eval_corners,eval_corridors,eval_curved,eval_office
"""

from __future__ import annotations

import argparse
import collections
import glob
import json
import os
import time

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core.assessment import assess  # noqa: E402
from rlga_ros.core.config import load_learning_config, task_preset  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("dir")
    ap.add_argument("--maps", default="test")
    ap.add_argument("--seeds", type=int, default=2)
    ap.add_argument("--only-converged", action="store_true")
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--label", default="", help="only the rows of this variant (rlga compare's label)")
    args = ap.parse_args()
    t0, c0 = time.perf_counter(), time.process_time()
    rows = [json.loads(open(f).read()) for f in sorted(glob.glob(f"{args.dir}/*-seed*.json"))]
    rows = [r for r in rows if "policy" in r and (r["converged"] or not args.only_converged)]
    rows = [r for r in rows if not args.label or r.get("label") == args.label]
    maps = args.maps.split(",")
    places = {m: collections.Counter() for m in maps}
    reasons = {m: collections.Counter() for m in maps}
    totals = {m: [0, 0] for m in maps}
    starts = {m: collections.defaultdict(lambda: [0, 0]) for m in maps}  # per start, summed over policies
    for r in rows:
        sets = r.get("sets", r.get("config", {}))
        params = (r.get("spec") or {}).get("params", ["manual"])
        cfg = load_learning_config([task_preset("wall_following"), *params], dict(sets, algo=r["algo"]))
        enc = StateEncoder.load(resolve_som(cfg.som))
        a = assess(np.array(r["policy"]), maps, encoder=enc, cfg=cfg, seeds=args.seeds, salt=r["seed"])
        for m in maps:
            p = a.per_map()[m]
            totals[m][0] += p.k
            totals[m][1] += p.n
            for i, sp in a.per_start(m).items():
                starts[m][i][0] += sp.k
                starts[m][i][1] += sp.n
            for cell, c in a.failure_places(m):
                places[m][cell] += c
            for run in a.runs:
                if run.map == m and not run.proper:
                    reasons[m][run.failure_reason or "?"] += 1
    print(f"{len(rows)} policies from {args.dir}, {args.seeds} fresh runs per start")
    for m in maps:
        k, n = totals[m]
        print(f"\n{m}: proper {k}/{n}; failures {n - k}, by reason {dict(reasons[m])}")
        print("  per start: " + ", ".join(f"{i}: {a}/{b}" for i, (a, b) in sorted(starts[m].items())))
        for (x, y), c in places[m].most_common(args.top):
            print(f"  ({x:g}, {y:g}): {c} ({100 * c / max(n - k, 1):.0f} %)")
    print(f"\n{time.perf_counter() - t0:.0f} s wall, {time.process_time() - c0:.0f} s CPU")


if __name__ == "__main__":
    main()
