#!/usr/bin/env python3
"""Which of the learner's free parameters move the certified count? One at a time, around the defaults.

Why: with the compiled learning loop a 30-seed RL-GA study costs ~20 s CPU, so each free constant of
the RL-GA (``rlga.*``) or of the TTD baseline (``baseline.*``) can be moved alone, 2–4 values around its
default, with the paper's manual β, λ, γ, m kept. Every value is an ``rlga compare`` variant (same seeds,
same rows cache, same tests against the first variant, ``default``): Fisher on the certified counts,
log-rank on the learning times censored at the budget, Mann–Whitney on the per-seed fresh proper
fractions. With ~20 variants some p < 0.05 come by chance: confirm the best on fresh seeds
(``--sweep KEY=V --seeds 31..90``) before believing them. ``--curve`` counts each variant's certified runs
within shorter budgets from the same rows (a run learns the same up to any budget; the budget only
stops it).

    .venv/bin/python scripts/parameter_sweep.py --algo rlga --seeds 1..30 --out /work/runs/sweep/rlga
    .venv/bin/python scripts/parameter_sweep.py --algo rlga --seeds 1..30 --budget-minutes 480 \\
        --sweep none --curve 60,120,240,480 --out /work/runs/sweep/curve
    .venv/bin/python scripts/parameter_sweep.py --algo rlga --seeds 31..90 --sweep rlga.replays=10 \\
        --out /work/runs/sweep/confirm
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy: one small solve per GA call, 2 shared cores

#: the values tried per free parameter (the default first is implied: it is the reference variant)
GRID = {
    "rlga": {
        "rlga.backtrack_steps": [5, 20, 40],
        "rlga.solve_margin": [10, 40, 80],
        "rlga.learnt_margin": [5, 10, 40, 80],
        "rlga.replays": [0, 2, 10, 20],
        "rlga.population_initial": [5, 20],
        "rlga.population_min": [5],
        "rlga.population_max": [10],
        "rlga.max_generations": [5, 20, 40],
        "rlga.stall_generations": [2, 5, 10],
        "rlga.tournament_size": [1, 4],
        "rlga.crossover_rate": [0.0, 0.9],
        "rlga.markov_relative": [0.1, 0.3],
        "rlga.markov_filter": [False],
        "rlga.mutable_scope": ["last_k"],
        "rlga.problem_negatives": [1, 2],
        "ttd.q_init_low": [-0.1, -5.0],
    },
    "ttd": {
        "baseline.epsilon": [0.02, 0.05, 0.2, 0.3],
        "baseline.reset_after_negatives": [5, 10, 40, 80],
        "ttd.q_init_low": [-0.1, -5.0],
    },
}
DEFAULT_LABEL = "default"


def parse_sweep(items: list[str] | None, algo: str) -> list[tuple[str, list[str]]]:
    """``KEY=v1,v2`` items → [(KEY, [v1, v2])] (values kept as text, read by ``rlga compare``); None = the
    built-in grid of ``algo``; ``['none']`` = no sweep (the default alone, e.g. for ``--curve``)."""
    if items is None:
        return [(k, [_text(v) for v in vs]) for k, vs in GRID[algo].items()]
    if items == ["none"]:
        return []
    out = []
    for it in items:
        key, sep, vals = it.partition("=")
        key = key.strip()
        values = [v.strip() for v in vals.split(",") if v.strip()]
        if not sep or "." not in key or not values:
            raise SystemExit(f"parameter_sweep: --sweep expects SECTION.KEY=v1[,v2...], got {it!r}")
        if any(k == key for k, _ in out):
            raise SystemExit(f"parameter_sweep: --sweep {key} given twice")
        out.append((key, values))
    return out


def _text(v) -> str:
    return str(v).lower() if isinstance(v, bool) else str(v)


def label_of(key: str, value: str) -> str:
    """Variant name: the key without its section and the value (``rlga.replays`` 10 → ``replays=10``)."""
    return f"{key.split('.', 1)[1]}={value}"


def build_variants(sweep, base: str, extra: list[str]) -> list[tuple[str, str, str | None, str | None]]:
    """[(label, compare variant text, key, value)]: the default first (the reference), one per value,
    then the ``--variant NAME:k=v,...`` combinations (key, value None), every one with ``base`` added."""
    join = lambda *parts: ",".join(p for p in parts if p)  # noqa: E731
    out = [(DEFAULT_LABEL, f"{DEFAULT_LABEL}:{base}" if base else DEFAULT_LABEL, None, None)]
    for key, values in sweep:
        for v in values:
            lab = label_of(key, v)
            out.append((lab, f"{lab}:{join(base, f'{key}={v}')}", key, v))
    for text in extra:
        name, _, rest = text.partition(":")
        out.append((name, f"{name}:{join(base, rest)}", None, None))
    labels = [v[0] for v in out]
    if len(set(labels)) != len(labels):
        raise SystemExit(f"parameter_sweep: variant names must differ: {labels}")
    return out


def check_variants(variants, algo: str, task: str, params: list[str]) -> None:
    """Refuse a bad key or a value the compiled loop does not implement before any run starts."""
    from rlga_ros.compare import parse_variant
    from rlga_ros.core.compiled_learning import refuse_unsupported
    from rlga_ros.core.config import ConfigError, load_learning_config, task_preset

    for lab, text, _, _ in variants:
        sets = parse_variant(text)[1]
        try:
            cfg = load_learning_config([str(task_preset(task)), *params], dict(sets, algo=algo))
            if cfg.learning.backend == "compiled":
                refuse_unsupported(cfg)
        except ConfigError as e:
            raise SystemExit(f"parameter_sweep: variant {lab}: {e}") from None


def budget_curve(rows: list[dict], budgets: list[float], budget: float) -> list[dict]:
    """Certified within each of ``budgets`` (≤ the runs' budget) from one set of rows: a run certified at
    t minutes counts for every budget ≥ t."""
    out = []
    for b in budgets:
        if b > budget + 1e-9:
            raise SystemExit(f"parameter_sweep: --curve {b:g} exceeds --budget-minutes {budget:g}")
        t = [r["minutes"] for r in rows if r["converged"] and r["minutes"] <= b + 1e-9]
        out.append(
            {
                "budget": b,
                "converged": len(t),
                "runs": len(rows),
                "mean_min": statistics.fmean(t) if t else None,
                "median_min": statistics.median(t) if t else None,
            }
        )
    return out


def versus(rows: list[dict], other: list[dict], budget: float) -> dict:
    """This sweep's default against another sweep's default (e.g. RL-GA against TTD) on the same seeds:
    certified counts (Fisher) and learning times censored at ``budget`` (log-rank, Mann–Whitney)."""
    from rlga_ros.compare import fisher_exact
    from rlga_ros.experiments.stats import log_rank, mann_whitney

    if sorted(r["seed"] for r in rows) != sorted(r["seed"] for r in other):
        raise SystemExit("parameter_sweep: --versus needs the same seeds in both")
    ev = lambda xs: [(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in xs]  # noqa: E731
    ka, kb = sum(r["converged"] for r in rows), sum(r["converged"] for r in other)
    return {
        "converged": [ka, kb],
        "runs": len(rows),
        "fisher_p": fisher_exact(ka, len(rows) - ka, kb, len(other) - kb),
        "logrank_p": log_rank(ev(rows), ev(other))["p"],
        "mwu_p": mann_whitney([t for t, _ in ev(rows)], [t for t, _ in ev(other)])["p"],
    }


def fisher_power(p0: float, p1: float, n: int, trials: int = 2000, alpha: float = 0.05, seed: int = 0) -> float:
    """Monte Carlo power of Fisher's test, n runs a variant: how often a true rate p1 against p0 gives p < alpha
    (what a sweep of this size can see at all)."""
    import numpy as np

    from rlga_ros.compare import fisher_exact

    rng = np.random.default_rng(seed)
    a, b = rng.binomial(n, p1, trials), rng.binomial(n, p0, trials)
    return float(np.mean([fisher_exact(int(x), n - int(x), int(y), n - int(y)) < alpha for x, y in zip(a, b)]))


def _num(x, fmt=".3g") -> str:
    return "–" if x is None else format(x, fmt)


def sweep_table(summary: dict, variants, maps: list[str]) -> str:
    """Markdown: parameter, value, certified/N, time mean ± σ, fresh proper, p (Fisher, log-rank, MWU)."""
    m = maps[0]
    lines = [
        f"| parameter | value | certified | time mean ± σ (min) | fresh proper, {m} "
        "| p Fisher | p log-rank | p fresh MWU |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for lab, _, key, value in variants:
        s = summary[lab]
        t = (
            "–"
            if s["mean_min"] is None
            else f"{s['mean_min']:.1f}" + (f" ± {s['sd_min']:.1f}" if s["sd_min"] is not None else "")
        )
        f = s["fresh"][m]
        fr = f"{f['proper']}/{f['runs']}" if f["runs"] else "–"
        par, val = (key, value) if key else ((lab, "(combination)") if lab != DEFAULT_LABEL else ("(default)", ""))
        p = [s.get("fisher_p"), s.get("logrank_p"), (s.get("fresh_mwu_p") or {}).get(m)]
        lines.append(
            f"| {par} | {val} | {s['converged']}/{s['runs']} | {t} | {fr} | " + " | ".join(_num(x) for x in p) + " |"
        )
    return "\n".join(lines)


def curve_table(curve: list[dict]) -> str:
    lines = ["| budget (robot-min) | certified | mean (min) | median (min) |", "|---|---|---|---|"]
    for c in curve:
        lines.append(
            f"| {c['budget']:g} | {c['converged']}/{c['runs']} | {_num(c['mean_min'], '.1f')} | "
            f"{_num(c['median_min'], '.1f')} |"
        )
    return "\n".join(lines)


def _read_rows(out: Path, labels: list[str], seeds) -> list[dict]:
    rows = []
    for lab in labels:
        for s in sorted(seeds):
            f = out / f"{lab}-seed{s}.json"
            if not f.exists():
                raise SystemExit(f"parameter_sweep: {f} missing (run without --summary-only)")
            rows.append(json.loads(f.read_text()))
    return rows


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--algo", default="rlga", choices=("rlga", "ttd"))
    ap.add_argument("--seeds", default="1..30")
    ap.add_argument("--budget-minutes", type=float, default=120.0)
    ap.add_argument(
        "--sweep",
        action="append",
        metavar="SECTION.KEY=v1,v2",
        help="values of one parameter (repeat); default: the built-in grid of --algo; 'none': the default alone",
    )
    ap.add_argument(
        "--variant", action="append", default=[], metavar="NAME:k=v,...", help="a combination (added after the sweep)"
    )
    ap.add_argument(
        "--base",
        default="learning.backend=compiled",
        help="overrides of every variant, the default too (default: %(default)s)",
    )
    ap.add_argument("--curve", default="", help="budgets for each variant's certified count, e.g. 60,120,240,480")
    ap.add_argument(
        "--versus", default="", help="another sweep's --out: test this default against its default (same seeds)"
    )
    ap.add_argument(
        "--power",
        default="",
        help="seeds per variant, e.g. 30,60: print Fisher's power against the default's certified rate",
    )
    ap.add_argument("--params", action="append", help="parameter file or preset (default: manual)")
    ap.add_argument("--task", default="wall_following")
    ap.add_argument("--fresh-rounds", type=int, default=3)
    ap.add_argument("--maps", default="test")
    ap.add_argument("--jobs", type=int, default=1)
    ap.add_argument("--out", default="runs/sweep")
    ap.add_argument("--summary-only", action="store_true", help="reprint from --out's rows (no learning)")
    return ap.parse_args(argv)


def main(argv=None) -> int:
    args = parse_args(argv)
    sweep = parse_sweep(args.sweep, args.algo)
    variants = build_variants(sweep, args.base, args.variant)
    params = args.params or ["manual"]
    maps = args.maps.split(",")
    curve_b = [float(x) for x in args.curve.split(",") if x.strip()]
    if any(b > args.budget_minutes + 1e-9 for b in curve_b):
        raise SystemExit(f"parameter_sweep: --curve budgets must be <= --budget-minutes {args.budget_minutes:g}")
    check_variants(variants, args.algo, args.task, params)
    out = Path(args.out)
    from rlga_ros import compare
    from rlga_ros.seeds import parse_range

    cargs = argparse.Namespace(
        variant=[v[1] for v in variants],
        seeds=args.seeds,
        algo=args.algo,
        task=args.task,
        params=params,
        budget_minutes=args.budget_minutes,
        fresh_rounds=args.fresh_rounds,
        fresh_unit="run",
        maps=args.maps,
        jobs=args.jobs,
        backend="local",
        address=None,
        out=str(out),
    )
    if not args.summary_only:
        compare.main(cargs)
    seeds = set(parse_range(args.seeds))
    rows = _read_rows(out, [v[0] for v in variants], seeds)
    summary = compare.summarise(rows, [v[0] for v in variants], args.budget_minutes, maps)
    result = {
        "algo": args.algo,
        "seeds": args.seeds,
        "budget_minutes": args.budget_minutes,
        "base": args.base,
        "variants": [list(v) for v in variants],
        "summary": summary,
        "cpu_seconds": sum(r["cpu_seconds"] for r in rows),
    }
    print("\n" + sweep_table(summary, variants, maps))
    if curve_b:
        result["curve"] = {
            lab: budget_curve([r for r in rows if r["label"] == lab], curve_b, args.budget_minutes)
            for lab, *_ in variants
        }
        for lab, c in result["curve"].items():
            print(f"\n{lab}:\n" + curve_table(c))
    if args.versus:
        mine, theirs = (_read_rows(Path(d), [DEFAULT_LABEL], seeds) for d in (out, args.versus))
        result["versus"] = dict(versus(mine, theirs, args.budget_minutes), other=args.versus)
        v = result["versus"]
        print(
            f"\ndefault against {args.versus}'s default: certified {v['converged'][0]}/{v['runs']} vs "
            f"{v['converged'][1]}/{v['runs']}; p Fisher {v['fisher_p']:.3g}, log-rank {v['logrank_p']:.3g}, "
            f"Mann–Whitney (censored times) {v['mwu_p']:.3g}"
        )
    if args.power:
        d = summary[DEFAULT_LABEL]
        p0 = d["converged"] / d["runs"]
        ns = [int(x) for x in args.power.split(",")]
        rates = [0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.95]
        print(f"\npower of Fisher's test (p < 0.05, 2000 draws) against the default's rate {p0:.3f}:")
        print("| seeds a variant | " + " | ".join(f"true rate {r:g}" for r in rates) + " |")
        print("|---|" + "---|" * len(rates))
        for n in ns:
            print(f"| {n} | " + " | ".join(f"{fisher_power(p0, r, n):.2f}" for r in rates) + " |")
    print(f"\nlearning + re-test CPU of these rows: {result['cpu_seconds']:.0f} s")
    (out / "sweep.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
