"""``rlga seeds``: the same learning run over a range of seeds, in parallel, with a summary table.

Each run is a headless :func:`~rlga_ros.core.learning.build_run` (identical to ``rlga learn``), judged by
the paper's convergence rule; its final greedy policy is then re-judged in ``--rejudge`` fresh 2000-step
runs of the test map (other start poses, other sensor noise), which tells how robust a "converged"
policy is. Raw per-run JSON goes to ``--out``; the table is printed and saved as ``summary.json``.
"""

from __future__ import annotations

import json
import statistics
import time
from concurrent.futures import as_completed
from pathlib import Path

from .backends import from_args


def parse_range(text: str) -> list[int]:
    """'1..12' or '1,4,7' → list of seeds (UsageError for anything else, or more than 100,000 seeds)."""
    from .core.errors import UsageError

    try:
        if ".." in text:
            a, b = text.split("..", 1)
            a, b = int(a), int(b)
            if not 0 <= a <= b < 2**63 or b - a >= 100_000:
                raise ValueError
            return list(range(a, b + 1))
        out = [int(x) for x in text.split(",") if x]
        if not out or len(out) > 100_000 or not all(0 <= x < 2**63 for x in out):
            raise ValueError
        return out
    except ValueError:
        raise UsageError(
            f"seeds {text[:80]!r}: expected 'A..B' or a comma list of seeds in [0, 2^63), at most 100,000"
        ) from None


def rejudge_policy(run, policy, n: int, seed: int) -> tuple[int, int]:
    """(proper, runs) of ``n`` fresh 2000-step runs from *every* start pose of the test map (fresh noise from
    :func:`~rlga_ros.core.assessment.assess` with ``salt = seed``, never a stream learning or its checks use)."""
    if n <= 0:
        return 0, 0
    from .core.assessment import assess

    res = assess(
        policy,
        [run.test_world],
        encoder=run.encoder,
        cfg=run.cfg,
        actions=run.actions,
        seeds=n,
        steps=run.cfg.convergence.steps,
        salt=seed,
    )
    tot = res.total()
    return tot.k, tot.n


def one_run(job: tuple) -> dict:
    """A row of ``rlga seeds``: :func:`execute`'s plus its learning curve (for ``learning_curves.png``)."""
    from .plotting import curve_of

    row, run = execute(job)
    res = run.session.result().to_dict()
    row["curve"] = curve_of(
        res,
        run.session.negative_flags,
        run.session.period,
        run.cfg.convergence.steps,
        label=f"{row['algo']} {row['seed']}",
    )
    return row


def execute(job: tuple) -> tuple[dict, object]:
    """One run of ``job`` = (algo, seed, params, sets, rejudge): (its row, the finished LearningRun)
    (``rlga experiment`` computes more from the run than the row holds)."""
    algo, seed, params, sets, rejudge = job
    from .core.config import load_learning_config
    from .core.learning import build_run

    cfg = load_learning_config(params, dict(sets, algo=algo))
    run = build_run(cfg, seed)
    res = run.run()
    robust, judged = rejudge_policy(run, run.learner.greedy(), rejudge, seed)
    st = run.learner.stats
    return {
        "algo": algo,
        "seed": seed,
        "converged": res.converged,
        "minutes": res.learning_minutes,
        "wall_seconds": res.wall_seconds,
        "best_check": max((c.proper_steps for c in res.checks), default=0),
        "rejudged_proper": robust,
        "rejudged": judged,
        "local_problems": st.local_problems,
        "generations": st.generations,
        "negatives": st.negatives,
        "config": sets,
    }, run


def summarise(rows: list[dict]) -> dict:
    """Per algo: runs, converged, mean ± σ and median learning time of the converged runs, re-judging."""
    out = {}
    for algo in sorted({r["algo"] for r in rows}):
        rs = [r for r in rows if r["algo"] == algo]
        conv = [r["minutes"] for r in rs if r["converged"]]
        out[algo] = {
            "runs": len(rs),
            "converged": len(conv),
            "mean_min": statistics.fmean(conv) if conv else None,
            "sd_min": statistics.stdev(conv) if len(conv) > 1 else None,
            "median_min": statistics.median(conv) if conv else None,
            "rejudged_proper": sum(r["rejudged_proper"] for r in rs if r["converged"]),
            "rejudged": sum(r["rejudged"] for r in rs if r["converged"]),
        }
    return out


def format_table(summary: dict, budget_minutes: float) -> str:
    """The markdown table of :func:`summarise` (non-dict entries such as the wall time are skipped)."""
    lines = [
        f"| algo | converged within {budget_minutes:g} min | mean ± σ (min) | median | converged policies "
        f"proper in fresh runs |",
        "|---|---|---|---|---|",
    ]
    for algo, s in summary.items():
        if not isinstance(s, dict):
            continue
        ms = (
            f"{s['mean_min']:.1f} ± {s['sd_min']:.1f}"
            if s["sd_min"] is not None
            else (f"{s['mean_min']:.1f}" if s["mean_min"] is not None else "–")
        )
        med = f"{s['median_min']:.1f}" if s["median_min"] is not None else "–"
        lines.append(
            f"| {algo} | {s['converged']}/{s['runs']} | {ms} | {med} | {s['rejudged_proper']}/{s['rejudged']} |"
        )
    return "\n".join(lines)


def main(args) -> int:
    seeds = parse_range(args.seeds)
    algos = args.algo.split(",")
    sets = {}
    from .core.config import parse_overrides

    sets.update(parse_overrides(args.set))
    sets["convergence.budget_minutes"] = args.budget_minutes
    from .core.config import task_preset

    params = [str(task_preset("wall_following")), *(args.params or ["manual"])]
    jobs = [(a, s, params, sets, args.rejudge) for a in algos for s in seeds]
    backend, address = from_args(args)
    print(
        f"rlga seeds --algo {args.algo} --seeds {args.seeds} --budget-minutes {args.budget_minutes} "
        f"--jobs {args.jobs} --backend {backend}: {len(jobs)} runs",
        flush=True,
    )
    run_jobs(
        one_run,
        jobs,
        args.jobs,
        Path(args.out),
        args.budget_minutes,
        figure=plot_seeds,
        backend=backend,
        address=address,
    )
    return 0


def plot_seeds(rows: list[dict], out: Path) -> Path | None:
    """``out/learning_curves.png``: every run's learning curve in one figure (one colour per run)."""
    try:
        from .plotting import plot_learning_curve

        runs = [r["curve"] for r in sorted(rows, key=lambda r: (r["algo"], r["seed"])) if "curve" in r]
        algos = sorted({r["algo"] for r in rows})
        path = plot_learning_curve(
            runs, out / "learning_curves.png", title=f"{', '.join(algos)}: {len(runs)} runs (filled circle = converged)"
        )
    except RuntimeError as e:  # no matplotlib: the table and the JSON are the result
        print(f"no learning-curve figure: {e}")
        return None
    print(f"learning curves of all runs: {path}")
    return path


def run_jobs(
    fn,
    jobs: list,
    n_jobs: int,
    out: Path,
    budget_minutes: float,
    figure=None,
    backend: str = "local",
    address: str | None = None,
) -> dict:
    """Run ``fn`` over ``jobs`` on a backend (:mod:`rlga_ros.backends`: a process pool or Ray); one JSON
    per row in ``out``, a progress line per run as it ends, then ``summary.json`` and the table (rows in
    job order, wherever and in whatever order they ran). Shared by ``rlga seeds`` and ``rlga baseline-dqn``."""
    from .backends import make_backend

    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    done: dict[int, dict] = {}
    with make_backend(backend, n_jobs, address) as be:
        futs = {be.submit(fn, job): i for i, job in enumerate(jobs)}
        for k, fu in enumerate(as_completed(futs), 1):
            r = done[futs[fu]] = fu.result()
            (out / f"{r['algo']}-seed{r['seed']}.json").write_text(json.dumps(r, indent=2) + "\n")
            verdict = f"converged in {r['minutes']:.1f} min" if r["converged"] else "not converged"
            print(
                f"[{k}/{len(jobs)}] {r['algo']} seed {r['seed']}: {verdict}, best check {r['best_check']}, "
                f"re-judged proper {r['rejudged_proper']}/{r['rejudged']} ({r['wall_seconds']:.0f} s)",
                flush=True,
            )
    rows = [done[i] for i in sorted(done)]
    summary = summarise(rows)
    summary["backend"] = backend
    summary["wall_seconds"] = time.perf_counter() - t0
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print("\n" + format_table(summary, budget_minutes))
    print(f"\nwall time {summary['wall_seconds']:.0f} s; raw runs in {out}/")
    if figure is not None:
        figure(rows, out)
    return summary
