"""``rlga compare``: two (or more) learning variants over the same seeds, with significance tests.

A change to the learner counts only when it helps on many seeds *and* its policies hold in a fresh
re-test. Each run learns headless (as ``rlga learn``) under its variant's overrides; its final greedy
policy is then driven in ``--fresh-rounds`` fresh-noise 10-minute runs from *every* start pose of the
test map (seeds disjoint from the learner's checks), converged or not. Per variant: converged within the
budget, learning time of the converged runs, and the fresh proper fraction of the converged policies
(95 % Wilson interval). Against the first variant: Fisher's exact test on the converged counts, the
log-rank test on the learning times (non-converged runs censored at the budget), and Mann–Whitney on the
per-seed fresh proper fractions. Raw rows go to ``--out``; ``summary.json`` holds the table.
"""

from __future__ import annotations

import json
import math
import statistics
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

FRESH_SEED_TAG = 0xF5E5  # keeps fresh re-test noise apart from every learner and check stream

from .core.assessment import wilson  # noqa: E402  (the one 95 % Wilson interval of the package)


def fisher_exact(a: int, b: int, c: int, d: int) -> float:
    """Two-sided Fisher exact p for the 2×2 table [[a, b], [c, d]] (sum of tables as or less likely)."""
    r1, c1, n = a + b, a + c, a + b + c + d

    def prob(x):
        return math.comb(c1, x) * math.comb(n - c1, r1 - x) / math.comb(n, r1)

    p0 = prob(a)
    lo, hi = max(0, r1 + c1 - n), min(r1, c1)
    return min(1.0, sum(prob(x) for x in range(lo, hi + 1) if prob(x) <= p0 * (1 + 1e-9)))


def fresh_retest(
    policy, world, encoder, task, actions, cfg, rounds: int, seed: int, unit: str = "run"
) -> list[list[bool]]:
    """proper[start][round]: ``rounds`` fresh-noise runs of ``cfg.convergence.steps`` from every start
    (``unit='attempt'``: single attempts of an episodic task from every start, success = the episode ends
    within ``episode_steps`` without a local problem).
    (The same runs as :func:`~rlga_ros.core.assessment.assess`, with this command's own seed rule, so that
    ``rlga compare`` rows stay reproducible and the two commands' fresh runs never share noise.)"""
    from .core.env import ControlEnv
    from .core.evaluation import Rollouts, run_attempt
    from .core.simulator import Simulator

    if unit == "attempt" and task.episode_steps is None:
        raise SystemExit("rlga compare: --fresh-unit attempt needs an episodic task (e.g. --task door_traversal)")
    runner = Rollouts(world, encoder, task, actions, cfg.robot, cfg.sonar, cfg.convergence.rollouts)
    out = []
    for i, start in enumerate(world.starts):
        row = []
        for r in range(rounds):
            s = int(np.random.SeedSequence([FRESH_SEED_TAG, seed, i, r]).generate_state(1)[0])
            if unit == "attempt":
                env = ControlEnv(Simulator(world, cfg.robot, cfg.sonar, seed=s), encoder, task, actions)
                res = run_attempt(policy, env, task, start)
            else:
                res = runner.run(policy, start, s, cfg.convergence.steps)
            row.append(not res.failed)
        out.append(row)
    return out


def _job_key(job: tuple, cfg=None) -> list:
    """What a cached row must have been learnt from: the job and a digest of its whole resolved
    configuration and encoder, so a changed default or parameter file relearns the row instead of
    reusing one learnt under the old values (a code change is not detected: use a new --out).
    ``cfg``: the job's configuration when the caller has resolved it already (:func:`job_config`)."""
    label, algo, seed, params, sets, rounds, maps, *unit = job
    key = [label, algo, seed, [str(p) for p in params], sorted(sets.items()), rounds, list(maps)]
    if unit and unit[0] != "run":
        key.append(unit[0])
    key.append(_digest(cfg if cfg is not None else job_config(job)))
    return json.loads(json.dumps(key))


def job_config(job: tuple):
    """The resolved LearningConfig of a job (its parameter files, then its overrides and algorithm)."""
    from .core.config import load_learning_config

    _label, algo, _seed, params, sets, *_ = job
    return load_learning_config(params, dict(sets, algo=algo))


def _config_digest(algo: str, params, sets: dict) -> str:
    return _digest(job_config(("", algo, 0, params, sets)))


def _digest(cfg) -> str:
    import dataclasses
    import hashlib

    from .core import artifacts
    from .core.learning import resolve_som

    doc = dataclasses.asdict(cfg)
    if not cfg.replay.used_by(cfg.algo).buffer_steps:
        doc.pop("replay")  # experience replay off: rows cached before the option still match
    h = hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode())
    som = resolve_som(cfg.som)
    if som.is_file():
        h.update(artifacts.sha256(som).encode())
    return h.hexdigest()[:16]


def one_job(job: tuple) -> dict:
    """(label, algo, seed, params, sets, rounds, maps[, unit]) → one row."""
    label, algo, seed, params, sets, rounds, maps, *unit = job
    unit = unit[0] if unit else "run"
    from .core.learning import build_run
    from .core.maps import load_map
    from .core.tasks import make_task

    cfg = job_config(job)
    run = build_run(cfg, seed)
    t0, c0 = time.perf_counter(), time.process_time()
    res = run.run()
    learn_cpu = time.process_time() - c0
    policy = run.learner.greedy()
    fresh = {}
    for m in maps:
        world = run.test_world if m == cfg.convergence.test_map else load_map(m)
        fresh[m] = fresh_retest(
            policy, world, run.encoder, make_task(cfg.task, world, cfg), run.actions, cfg, rounds, seed, unit
        )
    st = run.learner.stats
    return {
        "job": _job_key(job, cfg),
        "label": label,
        "algo": algo,
        "seed": seed,
        "converged": res.converged,
        "minutes": res.learning_minutes,
        "checks": len(res.checks),
        "wall_seconds": time.perf_counter() - t0,
        "cpu_seconds": time.process_time() - c0,
        "learn_cpu_seconds": learn_cpu,
        "fresh": fresh,
        "local_problems": st.local_problems,
        "unsolved": st.unsolved,
        "generations": st.generations,
        "sets": sets,
        "policy": [int(a) for a in policy],
        **({"map_steps": run.map_steps()} if len(run.worlds) > 1 else {}),
    }


def _fresh_fraction(row: dict, m: str) -> float:
    runs = [x for start in row["fresh"][m] for x in start]
    return sum(runs) / len(runs) if runs else 0.0


def summarise(rows: list[dict], labels: list[str], budget: float, maps: list[str]) -> dict:
    from .experiments.stats import log_rank, mann_whitney

    out = {}
    ref = [r for r in rows if r["label"] == labels[0]]
    for lab in labels:
        rs = sorted((r for r in rows if r["label"] == lab), key=lambda r: r["seed"])
        conv = [r for r in rs if r["converged"]]
        t = [r["minutes"] for r in conv]
        s = {
            "runs": len(rs),
            "converged": len(conv),
            "mean_min": statistics.fmean(t) if t else None,
            "sd_min": statistics.stdev(t) if len(t) > 1 else None,
            "median_min": statistics.median(t) if t else None,
            "cpu_seconds": sum(r["cpu_seconds"] for r in rs),
            "fresh": {},
        }
        for m in maps:
            k = sum(x for r in conv for st in r["fresh"][m] for x in st)
            n = sum(len(st) for r in conv for st in r["fresh"][m])
            per_start = [[sum(r["fresh"][m][i]) for r in conv] for i in range(len(rs[0]["fresh"][m]))] if rs else []
            s["fresh"][m] = {
                "proper": k,
                "runs": n,
                "fraction": k / n if n else None,
                "wilson": wilson(k, n),
                "per_start": [sum(v) for v in per_start],
                "per_start_runs": (len(conv) * len(rs[0]["fresh"][m][0])) if rs else 0,
            }
        if lab != labels[0]:
            s["vs"] = labels[0]
            s["fisher_p"] = fisher_exact(
                len(conv), len(rs) - len(conv), sum(r["converged"] for r in ref), sum(not r["converged"] for r in ref)
            )
            ev = lambda xs: [(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in xs]
            s["logrank_p"] = log_rank(ev(rs), ev(ref))["p"]
            s["fresh_mwu_p"] = {
                m: mann_whitney([_fresh_fraction(r, m) for r in rs], [_fresh_fraction(r, m) for r in ref])["p"]
                for m in maps
            }
        out[lab] = s
    return out


def format_table(summary: dict, budget: float, maps: list[str]) -> str:
    head = (
        f"| variant | converged ≤ {budget:g} min | time mean ± σ | median | "
        + " | ".join(f"fresh proper, {m} (95 % CI)" for m in maps)
        + " | p (Fisher / log-rank / fresh MWU) |"
    )
    lines = [head, "|" + "---|" * (5 + len(maps))]
    for lab, s in summary.items():
        ms = (
            f"{s['mean_min']:.1f} ± {s['sd_min']:.1f}"
            if s["sd_min"] is not None
            else (f"{s['mean_min']:.1f}" if s["mean_min"] is not None else "–")
        )
        med = f"{s['median_min']:.1f}" if s["median_min"] is not None else "–"
        fr = []
        for m in maps:
            f = s["fresh"][m]
            fr.append(f"{f['proper']}/{f['runs']} ({f['wilson'][0]:.2f}–{f['wilson'][1]:.2f})" if f["runs"] else "–")
        p = "–"
        if "fisher_p" in s:
            p = f"{s['fisher_p']:.3g} / {s['logrank_p']:.3g} / " + ", ".join(
                f"{s['fresh_mwu_p'][m]:.3g}" if s["fresh_mwu_p"][m] is not None else "–" for m in maps
            )
        lines.append(f"| {lab} | {s['converged']}/{s['runs']} | {ms} | {med} | " + " | ".join(fr) + f" | {p} |")
    return "\n".join(lines)


def parse_variant(text: str) -> tuple[str, dict]:
    """'name:key=v,key=v' (or 'name' alone = no overrides) → (name, overrides). A piece without '=' continues
    the value before it, so a list value keeps its commas: 'multi:train_map=training,learn_tloop,ttd.m=30'."""
    from .core.config import parse_overrides

    name, _, rest = text.partition(":")
    items: list[str] = []
    for x in rest.split(","):
        if not x:
            continue
        if "=" not in x and items:
            items[-1] += "," + x
        else:
            items.append(x)
    return name, parse_overrides(items) if rest else {}


def check_retest(params: list[str], maps_arg: str | None, unit: str) -> list[str]:
    """The fresh re-test's maps (default: the task's own test map), refused before any learning if one
    does not exist or does not suit the task (a door task needs a door map; attempts need an episodic task):
    found after learning, the error would throw the learnt run away."""
    from .core.config import load_learning_config
    from .core.maps import MapError, load_map
    from .core.tasks import make_task

    cfg = load_learning_config(params, {})
    maps = maps_arg.split(",") if maps_arg else [cfg.convergence.test_map]
    for m in maps:
        try:
            world = load_map(m)
            task = make_task(cfg.task, world, cfg)
        except (MapError, ValueError) as e:
            raise SystemExit(f"rlga compare: --maps {m}: {e}") from None
        if unit == "attempt" and task.episode_steps is None:
            raise SystemExit(
                f"rlga compare: --fresh-unit attempt needs an episodic task (e.g. --task door_traversal), "
                f"not {cfg.task}"
            )
    return maps


def main(args) -> int:
    from .core.config import task_preset
    from .seeds import parse_range

    seeds = parse_range(args.seeds)
    variants = [parse_variant(v) for v in args.variant]
    labels = [v[0] for v in variants]
    if len(set(labels)) != len(labels):
        raise SystemExit("rlga compare: variant names must differ")
    params = [str(task_preset(args.task)), *(args.params or ["manual"])]
    maps = check_retest(params, args.maps, args.fresh_unit)
    jobs = []
    for s in seeds:  # seed-major: every variant advances together (partial results compare)
        for lab, sets in variants:
            sets = dict(sets)
            sets.setdefault("convergence.budget_minutes", args.budget_minutes)
            jobs.append((lab, args.algo, s, params, sets, args.fresh_rounds, maps, args.fresh_unit))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0, rows, todo = time.perf_counter(), [], []
    configs: dict[str, object] = {}  # a variant's configuration is the same for all its seeds: resolved once
    for job in jobs:  # a row learnt before with the very same job is reused
        f = out / f"{job[0]}-seed{job[2]}.json"
        if f.exists():
            r = json.loads(f.read_text())
            if job[0] not in configs:
                configs[job[0]] = job_config(job)
            if r.get("job") == _job_key(job, configs[job[0]]):
                rows.append(r)
                continue
        todo.append(job)
    print(
        f"rlga compare: {len(variants)} variants × {len(seeds)} seeds = {len(jobs)} runs "
        f"({len(jobs) - len(todo)} cached in {out}/), {args.jobs} jobs, backend {args.backend}",
        flush=True,
    )
    from .backends import make_backend

    with make_backend(args.backend, args.jobs, args.address) as ex:
        for k, fu in enumerate(as_completed([ex.submit(one_job, job) for job in todo]), 1):
            r = fu.result()
            rows.append(r)
            (out / f"{r['label']}-seed{r['seed']}.json").write_text(json.dumps(r) + "\n")
            fr = " ".join(f"{m} {_fresh_fraction(r, m):.2f}" for m in maps)
            verdict = f"converged {r['minutes']:.1f} min" if r["converged"] else "not converged"
            print(
                f"[{k}/{len(todo)}] {r['label']} seed {r['seed']}: {verdict}; fresh proper {fr} "
                f"({r['cpu_seconds']:.0f} s CPU)",
                flush=True,
            )
    budget = float(variants[0][1].get("convergence.budget_minutes", args.budget_minutes))
    summary = summarise(rows, labels, budget, maps)
    wall = time.perf_counter() - t0
    summary["_timing"] = {"wall_seconds": wall, "cpu_seconds": sum(r["cpu_seconds"] for r in rows)}
    (out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print("\n" + format_table({k: v for k, v in summary.items() if not k.startswith("_")}, budget, maps))
    print(f"\nwall {wall:.0f} s, CPU {summary['_timing']['cpu_seconds']:.0f} s; raw rows in {out}/")
    return 0


def add_arguments(sp) -> None:
    sp.add_argument(
        "--variant",
        action="append",
        required=True,
        metavar="NAME[:key=v,...]",
        help="a variant: a name and its config overrides (repeat; the first is the reference)",
    )
    sp.add_argument("--seeds", default="1..30", help="seeds, 'A..B' or 'a,b,c' (default: %(default)s)")
    sp.add_argument("--algo", default="rlga", choices=("rlga", "ttd"), help="learner (default: %(default)s)")
    sp.add_argument("--task", default="wall_following", help="task preset (default: %(default)s)")
    sp.add_argument("--params", action="append", help="parameter file or preset (default: manual)")
    sp.add_argument(
        "--budget-minutes",
        type=float,
        default=120.0,
        help="robot-minutes before a run counts as not converged (default: %(default)s)",
    )
    sp.add_argument(
        "--fresh-rounds",
        type=int,
        default=3,
        help="fresh 10-minute runs per start pose in the re-test (default: %(default)s)",
    )
    sp.add_argument(
        "--fresh-unit",
        default="run",
        choices=("run", "attempt"),
        help="what the re-test counts: 10-minute runs, or single attempts of an episodic task "
        "(door traversal), --fresh-rounds per start (default: %(default)s)",
    )
    sp.add_argument(
        "--maps", default=None, help="maps of the fresh re-test, comma separated (default: the task's test map)"
    )
    sp.add_argument("--jobs", type=int, default=2, help="parallel processes (default: %(default)s)")
    from .backends import add_arguments as add_backend_arguments

    add_backend_arguments(sp)
    sp.add_argument(
        "--out", default="runs/compare", help="directory for raw rows and summary.json (default: %(default)s)"
    )
