#!/usr/bin/env python3
"""An experiment on the order of the learning maps (docs/LEARNING.md, "Learning in several maps"):
``rlga compare``'s jobs for one variant with ``MapRotation.order`` set (``least_time``: each restart goes
to the map with the fewest robot steps so far), rows written as ``rlga compare`` writes them, then the
table against the reference rows of an existing ``rlga compare --out`` directory (same seeds, maps and
fresh rounds: the same fresh-noise seeds).

    .venv/bin/python scripts/learning_maps_order.py --ref-dir runs/maps13/compare120 --out runs/maps13/order120 \
        --sets learning.backend=compiled,train_map=training,learn_tloop,learn_long,learn_lcorr --seeds 1..30
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from rlga_ros import compare  # noqa: E402
from rlga_ros.core import learning  # noqa: E402
from rlga_ros.core.config import task_preset  # noqa: E402
from rlga_ros.core.learning_maps import MapRotation  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref-dir", required=True, help="an rlga compare --out directory with the reference rows")
    ap.add_argument("--ref", default="base", help="the reference variant's label there")
    ap.add_argument("--out", required=True)
    ap.add_argument("--label", default="least_time")
    ap.add_argument("--order", default="least_time", choices=MapRotation.ORDERS)
    ap.add_argument("--sets", required=True, help="the variant's overrides, as after NAME: in --variant")
    ap.add_argument("--seeds", default="1..30")
    ap.add_argument("--budget-minutes", type=float, default=120.0)
    ap.add_argument("--maps", default=None, help="fresh re-test maps (default: the reference rows' maps)")
    ap.add_argument("--fresh-rounds", type=int, default=3)
    args = ap.parse_args()
    ref_rows = [json.loads(Path(f).read_text()) for f in glob.glob(f"{args.ref_dir}/{args.ref}-seed*.json")]
    maps = args.maps.split(",") if args.maps else list(ref_rows[0]["fresh"])
    _, sets = compare.parse_variant(f"x:{args.sets}")
    sets["convergence.budget_minutes"] = args.budget_minutes
    build = learning.build_run

    def ordered(cfg, seed, **kw):
        run = build(cfg, seed, **kw)
        if isinstance(run.task, MapRotation):
            run.task.order = args.order
        return run

    learning.build_run = ordered
    a, b = (int(x) for x in args.seeds.split(".."))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    params = [str(task_preset("wall_following")), "manual"]
    c0, t0, rows = time.process_time(), time.perf_counter(), []
    for seed in range(a, b + 1):
        path = out / f"{args.label}-seed{seed}.json"
        if path.exists():
            row = json.loads(path.read_text())
        else:
            row = compare.one_job((args.label, "rlga", seed, params, sets, args.fresh_rounds, maps, "run"))
            path.write_text(json.dumps(row))
        rows.append(row)
        print(seed, row["converged"], row.get("map_steps"), flush=True)
    ref_rows = [r for r in ref_rows if a <= r["seed"] <= b]
    for r in ref_rows:  # the reference rows beside ours, for scripts/compare_eval_pooled.py
        (out / f"{args.ref}-seed{r['seed']}.json").write_text(json.dumps(r))
    summary = compare.summarise(ref_rows + rows, [args.ref, args.label], args.budget_minutes, maps)
    print(compare.format_table(summary, args.budget_minutes, maps))
    print(f"{time.process_time() - c0:.0f} s CPU, {time.perf_counter() - t0:.0f} s wall")


if __name__ == "__main__":
    main()
