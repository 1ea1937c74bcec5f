"""``rlga experiment NAME``: its options and the run that prints, times and saves one experiment."""

from __future__ import annotations

import json
import time
from pathlib import Path

from ..backends import from_args as _backend
from .paper import DEFAULT_BUDGET, DEFAULT_SEEDS, EXPERIMENTS


def add_arguments(sp) -> None:
    sp.add_argument("name", choices=list(EXPERIMENTS), help="which experiment of the paper (docs/RESULTS.md)")
    sp.add_argument(
        "--seeds",
        default=None,
        help="'A..B' or a comma list (default per experiment: "
        + ", ".join(f"{k} {v}" for k, v in DEFAULT_SEEDS.items())
        + ")",
    )
    sp.add_argument("--out", default="runs/experiments", help="directory of the raw JSON, tables and PNGs")
    sp.add_argument("--jobs", type=int, default=2, help="parallel runs [processes, or CPUs of a local Ray]")
    from ..backends import add_arguments as add_backend_arguments

    add_backend_arguments(sp)
    sp.add_argument("--budget-minutes", type=float, default=None, help="robot-time budget (default 120; door 240)")
    sp.add_argument(
        "--rejudge",
        type=int,
        default=2,
        help="fresh 10-minute runs per start pose of the test map that "
        "re-judge every final policy (0: none; default: %(default)s)",
    )
    sp.add_argument("--chi-steps", type=int, default=2000, help="greedy steps that estimate a policy's χ")
    sp.add_argument("--traj-steps", type=int, default=400, help="steps per direction (trajectories)")
    sp.add_argument("--strategy", default=None, help="trajectories/door: which strategy (default rlga-manual)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")


def main(args) -> int:
    from ..core.config import parse_overrides

    args.seeds = args.seeds or DEFAULT_SEEDS[args.name]
    args.budget = args.budget_minutes if args.budget_minutes is not None else DEFAULT_BUDGET.get(args.name, 120.0)
    args.sets = parse_overrides(args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(
        f"rlga experiment {args.name} --seeds {args.seeds} --budget-minutes {args.budget:g} --jobs {args.jobs} "
        f"--out {out}",
        flush=True,
    )
    timing = EXPERIMENTS[args.name](args, out, print)
    timing["total_wall_seconds"] = time.perf_counter() - t0
    timing["jobs"] = args.jobs
    timing["backend"] = _backend(args)[0]
    (out / f"{args.name}_timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    print(
        f"wall time {timing['total_wall_seconds']:.0f} s ({timing['learnt']} runs learnt, {timing['cached']} cached); "
        f"results in {out}/",
        flush=True,
    )
    return 0
