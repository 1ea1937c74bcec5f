"""``rlga experiment NAME``: the paper's experiments (Table I, Figs. 4, 5/6, 7, 9, section III.B) at scale.

    rlga experiment table1 --seeds 1..20 --out runs/exp --jobs 2       # Table I + Fig. 4
    rlga experiment fig7 --seeds 1..3 --out runs/exp                   # negatives per 4.7 min (Fig. 7)
    rlga experiment stability --seeds 1..20 --out runs/exp             # steady vectors χ, sphere radius (III.B)
    rlga experiment trajectories --seeds 1..20 --out runs/exp          # Figs. 5/6: greedy policy in the corridor
    rlga experiment door --seeds 1..6 --out runs/exp                   # door traversal, 100/90/80 cm (Fig. 9)

Every learning run is :func:`rlga_ros.seeds.execute` (the same run as ``rlga seeds``/``rlga learn``),
followed by what the experiments need from the finished run: negatives per window, the greedy policy and
the steady vector χ of its own chain in the test map. Each run's row is written to
``OUT/runs/<strategy>-seed<N>.json`` together with the job that produced it; a later experiment with the
same job reuses the file instead of learning again (table1, fig7 and stability over the same seeds learn
once). All numbers are functions of the seeds only: the same seeds give the same JSON (wall times, kept
apart in ``OUT/<name>_timing.json`` and the rows' ``wall_seconds``, excepted).
"""
from __future__ import annotations

import json
import math
import statistics
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

from .seeds import parse_range

WINDOW_MIN = 4.7                  # paper Fig. 7
CHI_SEED = 7_777                  # simulator seed of the greedy runs that estimate χ (the same for every policy)
TRAJ_SEED = 5_555
STRATEGIES = {                    # label: (algo, parameter file in config/params) — the rows of Table I
    "ttd-manual": ("ttd", "manual"),
    "ttd-optimised": ("ttd", "optimised"),
    "rlga-manual": ("rlga", "manual"),
    "rlga-optimised": ("rlga", "optimised"),
}
DEFAULT_SEEDS = {"table1": "1..20", "fig7": "1..3", "stability": "1..20", "trajectories": "1..20", "door": "1..6"}
DEFAULT_BUDGET = {"door": 240.0}
ROW_FORMAT = 3          # bump when run_job's row gains fields: cached rows of older formats are learnt again


# ---------------------------------------------------------------- one run (in a worker process)

def greedy_chain_chi(policy: np.ndarray, world, encoder, task, actions, cfg, steps: int, seed: int = CHI_SEED):
    """χ of the greedy policy's own chain: P estimated (core.markov.TransitionModel) from one ``steps``-step
    run of ``policy`` in ``world`` from its first start pose, not stopped when control fails."""
    from .core.env import ControlEnv
    from .core.evaluation import run_policy
    from .core.markov import TransitionModel
    from .core.simulator import Simulator
    sim = Simulator(world, cfg.robot, cfg.sonar, seed=seed)
    res = run_policy(policy, ControlEnv(sim, encoder, task, actions), task, steps, world.starts[0],
                     np.random.default_rng(seed), record=True, stop_on_failure=False)
    tm = TransitionModel(encoder.n_states)
    tm.add_sequence(res.states)
    return tm.steady_vector(), res


def run_job(spec: dict) -> dict:
    """Learn one run of ``spec`` and return its row (JSON-serialisable)."""
    from .core.paths import config_dir
    from .core.session import negatives_per_window
    from .seeds import execute
    params = [str(config_dir() / "tasks" / f"{spec['task']}.yaml"), *spec["params"]]
    sets = dict(spec["sets"], **{"convergence.budget_minutes": spec["budget"]})
    row, run = execute((spec["algo"], spec["seed"], params, sets, spec["rejudge"]))
    policy = run.learner.greedy()
    row.update(label=spec["label"], task=spec["task"], spec=spec, policy=[int(a) for a in policy],
               negatives_per_window=[int(c) for c in negatives_per_window(run.session.negative_flags,
                                                                          run.session.period, WINDOW_MIN)])
    # χ of the chain the learner estimated while learning (training map), the other reading of "the
    # steady vector of a solution"; stability reports a radius for both
    row["chi_learning"] = [float(x) for x in run.learner.transitions.steady_vector()]
    if spec["chi_steps"]:
        chi, res = greedy_chain_chi(policy, run.test_world, run.encoder, run.check.task, run.actions, run.cfg,
                                    spec["chi_steps"])
        row.update(chi=[float(x) for x in chi], chi_run_proper_steps=res.proper_steps,
                   chi_run_negatives=res.negatives)
    return row


def config_fingerprint(task: str, params: str, sets: dict | None = None) -> str:
    """Digest of what a run reads besides its spec: the task preset, the parameter file and the encoder
    the preset (or ``sets``) names, so cached runs are not reused after any of them changed."""
    import hashlib

    import yaml

    from .core.config import resolve_params
    from .core.learning import resolve_som
    from .core.paths import config_dir
    preset = config_dir() / "tasks" / f"{task}.yaml"
    h = hashlib.sha256(preset.read_bytes())
    h.update(resolve_params(params).read_bytes())
    som = (sets or {}).get("som") or (yaml.safe_load(preset.read_text()) or {}).get("som", "wall_following")
    som_path = resolve_som(str(som))
    if som_path.is_file():
        h.update(som_path.read_bytes())
    return h.hexdigest()[:16]


def make_specs(labels: list[str], seeds: list[int], budget: float, rejudge: int, chi_steps: int,
               sets: dict | None = None, task: str = "wall_following") -> list[dict]:
    out = []
    for label in labels:
        algo, params = STRATEGIES[label.removeprefix("door-")]
        fingerprint = config_fingerprint(task, params, sets)
        for s in seeds:
            out.append({"label": label, "algo": algo, "params": [params], "task": task, "seed": s,
                        "budget": float(budget), "rejudge": rejudge, "chi_steps": chi_steps,
                        "sets": dict(sets or {}), "config": fingerprint, "row_format": ROW_FORMAT})
    return out


def run_specs(specs: list[dict], out: Path, jobs: int, log=print, backend: str = "local",
              address: str | None = None) -> tuple[list[dict], dict]:
    """Rows for ``specs`` (cached ones from ``out/runs``, the rest learnt on ``backend``: a process pool
    of ``jobs`` or Ray, :mod:`rlga_ros.backends`), sorted by (label, seed); and timing (wall seconds, how
    many were learnt)."""
    from .backends import make_backend
    rdir = out / "runs"
    rdir.mkdir(parents=True, exist_ok=True)
    rows, todo = [], []
    for sp in specs:
        f = rdir / f"{sp['label']}-seed{sp['seed']}.json"
        if f.exists():
            r = json.loads(f.read_text())
            if r.get("spec") == sp:
                rows.append(r)
                continue
        todo.append(sp)
    t0 = time.perf_counter()
    if todo:
        with make_backend(backend, jobs, address) as ex:
            log(f"{len(todo)} runs to learn ({len(specs) - len(todo)} cached in {rdir}/), backend {backend}, "
                f"{ex.workers} workers", flush=True)
            futs = [ex.submit(run_job, sp) for sp in todo]
            for k, fu in enumerate(as_completed(futs), 1):
                r = fu.result()
                (rdir / f"{r['label']}-seed{r['seed']}.json").write_text(json.dumps(r, indent=1) + "\n")
                rows.append(r)
                verdict = f"converged in {r['minutes']:.1f} min" if r["converged"] else "not converged"
                log(f"[{k}/{len(todo)}] {r['label']} seed {r['seed']}: {verdict}, re-judged proper "
                    f"{r['rejudged_proper']}/{r['rejudged']} ({r['wall_seconds']:.0f} s, "
                    f"{time.perf_counter() - t0:.0f} s elapsed)", flush=True)
    rows.sort(key=lambda r: (list(STRATEGIES).index(r["label"].removeprefix("door-")), r["seed"]))
    return rows, {"wall_seconds": time.perf_counter() - t0, "learnt": len(todo), "cached": len(specs) - len(todo)}


def _backend(args) -> tuple[str, str | None]:
    """(``--backend``, ``--address``) of an experiment's arguments (a script's Namespace may lack them)."""
    return getattr(args, "backend", "local"), getattr(args, "address", None)


# ---------------------------------------------------------------- statistics (pure functions, tested)

def censored_times(rows: list[dict], budget: float) -> list[float]:
    """Learning times with the runs that did not converge right-censored at the budget."""
    return [float(r["minutes"]) if r["converged"] else float(budget) for r in rows]


def summarise_strategy(rows: list[dict], budget: float) -> dict:
    """n, converged, not converged, mean ± σ (sample, n−1) and median of the converged runs' learning times,
    the median over all runs with non-converged ones at the budget (None when that median is censored),
    and the re-judged robustness of the converged policies (as ``rlga seeds``)."""
    conv = [float(r["minutes"]) for r in rows if r["converged"]]
    allt = sorted(censored_times(rows, budget))
    n_cens = len(rows) - len(conv)
    med_all = statistics.median(allt) if allt else None
    if med_all is not None and n_cens and med_all >= budget:
        med_all = None
    return {"n": len(rows), "converged": len(conv), "not_converged": n_cens,
            "mean_min": statistics.fmean(conv) if conv else None,
            "sd_min": statistics.stdev(conv) if len(conv) > 1 else None,
            "median_min": statistics.median(conv) if conv else None,
            "median_censored_min": med_all,
            "rejudged_proper": sum(r["rejudged_proper"] for r in rows if r["converged"]),
            "rejudged": sum(r["rejudged"] for r in rows if r["converged"]),
            "seeds": [r["seed"] for r in rows]}


def _ranks(values: list[float]) -> list[float]:
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def mann_whitney(x: list[float], y: list[float]) -> dict:
    """Two-sided Mann–Whitney U (normal approximation with tie and continuity correction). Censored values
    enter as ties at the budget: every converged run is faster than every censored one, censored runs tie."""
    n1, n2 = len(x), len(y)
    if not n1 or not n2:
        return {"U": None, "z": None, "p": None}
    vals = list(x) + list(y)
    r = _ranks(vals)
    u1 = sum(r[:n1]) - n1 * (n1 + 1) / 2
    n = n1 + n2
    counts = {}
    for v in vals:
        counts[v] = counts.get(v, 0) + 1
    tie = sum(t ** 3 - t for t in counts.values())
    var = n1 * n2 / 12 * ((n + 1) - tie / (n * (n - 1))) if n > 1 else 0.0
    mu = n1 * n2 / 2
    if var <= 0:
        return {"U": u1, "z": 0.0, "p": 1.0}
    d = u1 - mu
    z = (abs(d) - 0.5) / math.sqrt(var) if abs(d) >= 0.5 else 0.0
    return {"U": u1, "z": math.copysign(z, d), "p": min(1.0, math.erfc(z / math.sqrt(2)))}


def log_rank(a: list[tuple[float, bool]], b: list[tuple[float, bool]]) -> dict:
    """Two-sample log-rank test on (time, event) pairs (event = converged; censored at the budget).
    χ² with 1 degree of freedom, p = erfc(√(χ²/2))."""
    times = sorted({t for t, e in a + b if e})
    o_e = var = 0.0
    for t in times:
        n1 = sum(1 for s, _ in a if s >= t)
        n2 = sum(1 for s, _ in b if s >= t)
        d1 = sum(1 for s, e in a if e and s == t)
        d = d1 + sum(1 for s, e in b if e and s == t)
        n = n1 + n2
        if n < 2:
            continue
        o_e += d1 - d * n1 / n
        var += d * (n1 / n) * (n2 / n) * (n - d) / (n - 1)
    if var <= 0:
        return {"chi2": 0.0, "p": 1.0}
    chi2 = o_e ** 2 / var
    return {"chi2": chi2, "p": math.erfc(math.sqrt(chi2 / 2))}


def sphere_radius(vectors) -> tuple[float, np.ndarray]:
    """Radius of the smallest sphere centred at the mean vector that contains all ``vectors``:
    max_i ‖χ_i − χ̄‖₂ (and χ̄)."""
    v = np.asarray(vectors, dtype=np.float64)
    mean = v.mean(axis=0)
    return float(np.max(np.linalg.norm(v - mean, axis=1))), mean


def aggregate_table1(rows: list[dict], budget: float) -> dict:
    labels = [k for k in STRATEGIES if any(r["label"] == k for r in rows)]
    by = {k: [r for r in rows if r["label"] == k] for k in labels}
    out = {"budget_minutes": budget, "strategies": {k: summarise_strategy(by[k], budget) for k in labels},
           "tests": []}
    for i, a in enumerate(labels):
        for b in labels[i + 1:]:
            mw = mann_whitney(censored_times(by[a], budget), censored_times(by[b], budget))
            lr = log_rank([(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in by[a]],
                          [(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in by[b]])
            out["tests"].append({"a": a, "b": b, "mann_whitney": mw, "log_rank": lr})
    return out


def _f(x, fmt="{:.1f}"):
    return "–" if x is None else fmt.format(x)


def table1_markdown(agg: dict) -> str:
    b = agg["budget_minutes"]
    lines = [f"| strategy | n | converged ≤ {b:g} min | mean ± σ (min, converged) | median (converged) | "
             f"median (all, censored at {b:g}) | not converged | converged policies proper in fresh runs |",
             "|---|---|---|---|---|---|---|---|"]
    for k, s in agg["strategies"].items():
        ms = f"{s['mean_min']:.1f} ± {s['sd_min']:.1f}" if s["sd_min"] is not None else _f(s["mean_min"])
        med_all = _f(s["median_censored_min"]) if s["median_censored_min"] is not None else f"> {b:g}"
        lines.append(f"| {k} | {s['n']} | {s['converged']}/{s['n']} | {ms} | {_f(s['median_min'])} | {med_all} | "
                     f"{s['not_converged']} | {s['rejudged_proper']}/{s['rejudged']} |")
    if "reactive" in agg:
        r = agg["reactive"]
        lines.append(f"| reactive wall follower (hand-coded, nothing learnt) | {r['n']} | passes the check in "
                     f"{r['certified']}/{r['n']} | – | – | – | – | {r['fresh_proper']}/{r['fresh_runs']} |")
    lines += ["", "| a | b | Mann–Whitney U | z | p (two-sided) | log-rank χ² | p |", "|---|---|---|---|---|---|---|"]
    for t in agg["tests"]:
        mw, lr = t["mann_whitney"], t["log_rank"]
        lines.append(f"| {t['a']} | {t['b']} | {_f(mw['U'])} | {_f(mw['z'], '{:.2f}')} | {_f(mw['p'], '{:.3f}')} | "
                     f"{lr['chi2']:.2f} | {lr['p']:.3f} |")
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------- figures

def _plt():
    from .plotting import _plt as p
    return p()


def plot_fig4(rows: list[dict], budget: float, path: Path) -> Path:
    """Fig. 4: histogram of learning times per strategy (10-min bins; non-converged runs in a '>budget' bar),
    plus a box plot of the converged times."""
    plt = _plt()
    labels = [k for k in STRATEGIES if any(r["label"] == k for r in rows)]
    fig, axes = plt.subplots(1, len(labels) + 1, figsize=(3.2 * (len(labels) + 1), 3.0), sharey=False)
    bins = np.arange(0, budget + 10, 10)
    for ax, k in zip(axes, labels):
        rs = [r for r in rows if r["label"] == k]
        conv = [r["minutes"] for r in rs if r["converged"]]
        ax.hist(conv, bins=bins, color="tab:blue")
        ax.bar(budget + 10, len(rs) - len(conv), width=9, color="tab:red", label="not converged")
        ax.set_title(f"{k} ({len(conv)}/{len(rs)})", fontsize=9)
        ax.set_xlabel("learning time [min]", fontsize=8)
        ax.set_xlim(0, budget + 16)
        ax.tick_params(labelsize=7)
    axes[0].set_ylabel("runs", fontsize=8)
    axes[0].legend(fontsize=7)
    data = [[r["minutes"] for r in rows if r["label"] == k and r["converged"]] or [np.nan] for k in labels]
    axes[-1].boxplot(data, tick_labels=[k.replace("-", "\n") for k in labels])
    axes[-1].set_title("converged runs", fontsize=9)
    axes[-1].tick_params(labelsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def plot_chi(rows: list[dict], radii: dict, path: Path) -> Path:
    plt = _plt()
    labels = [k for k in radii]
    fig, axes = plt.subplots(len(labels), 1, figsize=(8, 1.8 * len(labels)), sharex=True)
    axes = np.atleast_1d(axes)
    for ax, k in zip(axes, labels):
        chis = np.array([r["chi"] for r in rows if r["label"] == k and r["converged"]])
        if len(chis):
            for c in chis:
                ax.plot(c, lw=0.5, color="gray", alpha=0.6)
            ax.plot(chis.mean(axis=0), lw=1.2, color="tab:blue")
        ax.set_title(f"{k}: {len(chis)} converged policies, radius {_f(radii[k], '{:.3f}')}", fontsize=8)
        ax.tick_params(labelsize=7)
    axes[-1].set_xlabel("state", fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


# ---------------------------------------------------------------- experiments

def reactive_row(seeds: list[int], sets: dict, rejudge: int) -> tuple[dict, dict]:
    """The hand-coded reactive wall follower (core/reactive.py) judged like a learnt policy: for every seed,
    one call of that seed's convergence check (the same judge, the same noise a learner of that seed
    meets at its first check), and ``rejudge`` fresh runs per test start. Nothing is learnt, so it has no
    learning time; it says what this simulator allows on the same sonars and actions."""
    from .core.assessment import assess
    from .core.config import load_learning_config
    from .core.evaluation import ConvergenceCheck
    from .core.learning import seeds as run_seeds
    from .core.maps import load_map
    from .core.paths import config_dir
    from .core.reactive import ReactiveParams, ReactiveWallFollower
    from .core.som import StateEncoder
    from .core.actions import ActionSet
    from .core.learning import resolve_som
    from .core.tasks import make_task
    cfg = load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], sets)
    world = load_map(cfg.convergence.test_map)
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    encoder = StateEncoder.load(resolve_som(cfg.som))
    policy = ReactiveWallFollower(actions, ReactiveParams())
    t0, c0 = time.perf_counter(), time.process_time()
    passed = 0
    for s in seeds:
        check = ConvergenceCheck.from_config(world, encoder, make_task(cfg.task, world, cfg), actions, cfg,
                                             run_seeds(s)[2])
        passed += check(policy).converged
    fresh = assess(policy, [world], encoder=encoder, cfg=cfg, actions=actions, seeds=max(rejudge, 1),
                   steps=cfg.convergence.steps).total() if rejudge else None
    return {"n": len(seeds), "certified": passed, "rule": cfg.convergence.rule,
            "fresh_proper": fresh.k if fresh else 0, "fresh_runs": fresh.n if fresh else 0}, \
        {"reactive_wall_seconds": time.perf_counter() - t0, "reactive_cpu_seconds": time.process_time() - c0}


def exp_table1(args, out: Path, log) -> dict:
    specs = make_specs(list(STRATEGIES), parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    agg = aggregate_table1(rows, args.budget)
    agg["reactive"], reactive_timing = reactive_row(parse_range(args.seeds), args.sets, args.rejudge)
    timing.update(reactive_timing)
    md = table1_markdown(agg)
    (out / "table1.json").write_text(json.dumps(agg, indent=2) + "\n")
    (out / "table1.md").write_text(md)
    plot_fig4(rows, args.budget, out / "fig4_learning_times.png")
    log("\n" + md)
    return timing


def exp_fig7(args, out: Path, log) -> dict:
    labels = ["ttd-manual", "rlga-manual"]
    specs = make_specs(labels, parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    series = {f"{r['label']} seed {r['seed']}": np.array(r["negatives_per_window"]) for r in rows}
    n = max(len(v) for v in series.values())
    lines = ["window_end_min," + ",".join(series)]
    for i in range(n):
        lines.append(f"{(i + 1) * WINDOW_MIN:.1f}," + ",".join(str(v[i]) if i < len(v) else "" for v in series.values()))
    (out / "fig7_negatives.csv").write_text("\n".join(lines) + "\n")
    summary = {}
    for k in labels:
        rs = [r for r in rows if r["label"] == k]
        first = [r["negatives_per_window"][0] for r in rs if r["negatives_per_window"]]
        last = [r["negatives_per_window"][-1] for r in rs if r["negatives_per_window"]]
        summary[k] = {"seeds": [r["seed"] for r in rs], "first_window_mean": statistics.fmean(first) if first else None,
                      "last_window_mean": statistics.fmean(last) if last else None,
                      "total_negatives": [int(sum(r["negatives_per_window"])) for r in rs]}
    (out / "fig7.json").write_text(json.dumps(summary, indent=2) + "\n")
    from .plotting import plot_negatives
    plot_negatives(series, out / "fig7_negatives.png", WINDOW_MIN)
    log(json.dumps(summary, indent=2))
    return timing


def exp_stability(args, out: Path, log) -> dict:
    specs = make_specs(list(STRATEGIES), parse_range(args.seeds), args.budget, args.rejudge, args.chi_steps, args.sets)
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    res = {"definition": "radius = max_i ||chi_i - mean(chi)||_2 over the converged runs' greedy policies; chi_i = "
                         f"steady vector of P estimated from one {args.chi_steps}-step greedy run in the test map "
                         "(radius_learning_chain: chi_i = steady vector of the chain the learner estimated while "
                         "learning in the training map)",
           "chi_steps": args.chi_steps, "strategies": {}}
    radii = {}
    groups = {k: k for k in STRATEGIES}
    groups.update({"ttd (both parameter sets)": ("ttd-manual", "ttd-optimised"),
                   "rlga (both parameter sets)": ("rlga-manual", "rlga-optimised")})
    for name, members in groups.items():
        members = (members,) if isinstance(members, str) else members
        conv = [r for r in rows if r["label"] in members and r["converged"]]
        allr = [r for r in rows if r["label"] in members]
        rad, _ = sphere_radius([r["chi"] for r in conv]) if conv else (None, None)
        rad_all, _ = sphere_radius([r["chi"] for r in allr]) if allr else (None, None)
        rad_learn, _ = sphere_radius([r["chi_learning"] for r in conv]) if conv else (None, None)
        mean_d = (float(np.mean(np.linalg.norm(np.array([r["chi"] for r in conv]) -
                                               np.mean([r["chi"] for r in conv], axis=0), axis=1)))
                  if conv else None)
        res["strategies"][name] = {"converged": len(conv), "radius": rad, "mean_distance": mean_d,
                                   "runs": len(allr), "radius_all_runs": rad_all, "radius_learning_chain": rad_learn,
                                   "proper_in_chi_run": sum(r["chi_run_proper_steps"] >= args.chi_steps for r in conv)}
        if name in STRATEGIES:
            radii[name] = rad
    lines = ["| strategy | converged runs | radius (converged) | mean distance to χ̄ | radius (all runs) | "
             f"proper through the {args.chi_steps}-step χ run | radius, learning chains (converged) |",
             "|---|---|---|---|---|---|---|"]
    for k, s in res["strategies"].items():
        lines.append(f"| {k} | {s['converged']}/{s['runs']} | {_f(s['radius'], '{:.3f}')} | "
                     f"{_f(s['mean_distance'], '{:.3f}')} | {_f(s['radius_all_runs'], '{:.3f}')} | "
                     f"{s['proper_in_chi_run']}/{s['converged']} | {_f(s['radius_learning_chain'], '{:.3f}')} |")
    md = "\n".join(lines) + "\n"
    (out / "stability.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "stability.md").write_text(md)
    plot_chi(rows, radii, out / "stability_chi.png")
    log("\n" + md)
    return timing


def _policy_run(policy, world, task_name, cfg, start, steps, seed, stop=False):
    from .core.actions import ActionSet
    from .core.env import ControlEnv
    from .core.evaluation import run_policy
    from .core.learning import resolve_som
    from .core.simulator import Simulator
    from .core.som import StateEncoder
    from .core.tasks import make_task
    enc = StateEncoder.load(resolve_som(cfg.som))
    task = make_task(task_name, world, cfg)
    sim = Simulator(world, cfg.robot, cfg.sonar, seed=seed)
    env = ControlEnv(sim, enc, task, ActionSet(linear_speed=cfg.robot.linear_speed))
    return run_policy(np.asarray(policy), env, task, steps, start, np.random.default_rng(seed), record=True,
                      stop_on_failure=stop)


def _cfg(spec):
    from .core.config import load_learning_config
    from .core.paths import config_dir
    return load_learning_config([config_dir() / "tasks" / f"{spec['task']}.yaml", *spec["params"]],
                                dict(spec["sets"], algo=spec["algo"]))


def exp_trajectories(args, out: Path, log) -> dict:
    from .core.maps import load_map
    from .plotting import plot_trajectory
    label = args.strategy or "rlga-manual"
    timing = {"wall_seconds": 0.0, "learnt": 0, "cached": 0}
    row = None
    for s in parse_range(args.seeds):           # the first converged seed (learning only as far as needed)
        rows, t = run_specs(make_specs([label], [s], args.budget, args.rejudge, args.chi_steps, args.sets), out,
                            args.jobs, log, *_backend(args))
        for k in timing:
            timing[k] += t[k]
        if rows[0]["converged"]:
            row = rows[0]
            break
    if row is None:
        log(f"no {label} run converged for seeds {args.seeds}")
        return timing
    cfg = _cfg(row["spec"])
    world = load_map(cfg.convergence.test_map)
    info = {"label": label, "seed": row["seed"], "minutes": row["minutes"], "runs": []}
    for name, idx in (("east", 0), ("west", 5)):       # the south corridor, wall on the right, both directions
        res = _policy_run(row["policy"], world, cfg.task, cfg, world.starts[idx], args.traj_steps, TRAJ_SEED + idx)
        png = out / f"trajectory_{name}.png"
        plot_trajectory(world, res.poses, png, res.ranges,
                        title=f"{label} seed {row['seed']}, start {idx} ({name}): {res.proper_steps}/{res.steps} "
                              f"proper steps, {res.negatives} negatives",
                        failed_at=res.proper_steps if res.failed else None)
        info["runs"].append({"start": idx, "direction": name, "steps": res.steps, "proper_steps": res.proper_steps,
                             "negatives": res.negatives, "png": png.name})
    (out / "trajectories.json").write_text(json.dumps(info, indent=2) + "\n")
    log(json.dumps(info, indent=2))
    return timing


def door_attempts(policy, cfg, world, seed: int) -> list[dict]:
    """One attempt per start pose of ``world``: success = the robot passes the door (the episode ends)
    within ``episode_steps`` without 3 consecutive negatives."""
    from .core.tasks import make_task
    steps = make_task(cfg.task, world, cfg).episode_steps or 600
    out = []
    for i, st in enumerate(world.starts):
        res = _policy_run(policy, world, cfg.task, cfg, st, steps, seed + i, stop=True)
        xy = res.poses[:, :2]
        jumps = np.flatnonzero(np.hypot(*np.diff(xy, axis=0).T) > 0.5)
        ok = len(jumps) > 0 and (not res.failed or res.proper_steps > jumps[0])
        end = int(jumps[0]) + 1 if len(jumps) else len(res.poses)
        out.append({"start": i, "passed": bool(ok), "steps": end - 1, "poses": res.poses[:end],
                    "ranges": res.ranges[:end], "reason": "" if ok else (res.failure_reason or "timeout")})
    return out


def exp_door(args, out: Path, log) -> dict:
    from .core.maps import load_map
    label = "door-" + (args.strategy or "rlga-manual")
    specs = make_specs([label], parse_range(args.seeds), args.budget, args.rejudge, 0, args.sets, task="door_traversal")
    rows, timing = run_specs(specs, out, args.jobs, log, *_backend(args))
    s = summarise_strategy(rows, args.budget)
    res = {"label": label, "budget_minutes": args.budget, "summary": s, "doors": {}}
    conv = [r for r in rows if r["converged"]]
    res["evaluated"] = "converged policies" if conv else "final greedy policies of all runs (none converged)"
    res["best_check_proper_steps"] = {r["seed"]: r["best_check"] for r in rows}
    conv = conv or rows
    plt = _plt()
    for door in ("door_100", "door_90", "door_80"):
        world = load_map(door)
        per = []
        for r in conv:
            att = door_attempts(r["policy"], _cfg(r["spec"]), world, 3_333 + r["seed"])
            per.append({"seed": r["seed"], "passed": sum(a["passed"] for a in att), "attempts": len(att),
                        "failures": [a["reason"] for a in att if not a["passed"]]})
            if r is conv[0]:                                  # Fig. 9: the first converged policy's attempts
                fig, ax = plt.subplots(figsize=(4, 5))
                for x1, y1, x2, y2 in world.segments:
                    ax.plot([x1, x2], [y1, y2], color="black", lw=2)
                for a in att:
                    ax.plot(a["poses"][:, 0], a["poses"][:, 1], lw=1, color="tab:blue" if a["passed"] else "tab:red")
                    ax.plot(a["poses"][0, 0], a["poses"][0, 1], "go", ms=3)
                ax.set_aspect("equal")
                ax.set_title(f"{door}: seed {r['seed']}, {sum(a['passed'] for a in att)}/{len(att)} passed", fontsize=8)
                fig.savefig(out / f"door_{door}.png", dpi=90, bbox_inches="tight")
                plt.close(fig)
        res["doors"][door] = {"policies": len(per), "passed": sum(p["passed"] for p in per),
                              "attempts": sum(p["attempts"] for p in per), "per_policy": per}
    (out / "door.json").write_text(json.dumps(res, indent=2) + "\n")
    log(json.dumps({k: v for k, v in res.items() if k != "doors"}, indent=2))
    for d, v in res["doors"].items():
        log(f"{d}: {v['passed']}/{v['attempts']} attempts passed by {v['policies']} {res['evaluated']}")
    return timing


EXPERIMENTS = {"table1": exp_table1, "fig7": exp_fig7, "stability": exp_stability, "trajectories": exp_trajectories,
               "door": exp_door}


def add_arguments(sp) -> None:
    sp.add_argument("name", choices=list(EXPERIMENTS), help="which experiment of the paper (docs/RESULTS.md)")
    sp.add_argument("--seeds", default=None, help="'A..B' or a comma list (default per experiment: "
                    + ", ".join(f"{k} {v}" for k, v in DEFAULT_SEEDS.items()) + ")")
    sp.add_argument("--out", default="runs/experiments", help="directory of the raw JSON, tables and PNGs")
    sp.add_argument("--jobs", type=int, default=2, help="parallel runs [processes, or CPUs of a local Ray]")
    from .backends import add_arguments as add_backend_arguments
    add_backend_arguments(sp)
    sp.add_argument("--budget-minutes", type=float, default=None, help="robot-time budget (default 120; door 240)")
    sp.add_argument("--rejudge", type=int, default=2, help="fresh 10-minute runs per start pose of the test map that "
                    "re-judge every final policy (0: none; default: %(default)s)")
    sp.add_argument("--chi-steps", type=int, default=2000, help="greedy steps that estimate a policy's χ")
    sp.add_argument("--traj-steps", type=int, default=400, help="steps per direction (trajectories)")
    sp.add_argument("--strategy", default=None, help="trajectories/door: which strategy (default rlga-manual)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")


def main(args) -> int:
    from .cli import _parse_sets
    args.seeds = args.seeds or DEFAULT_SEEDS[args.name]
    args.budget = args.budget_minutes if args.budget_minutes is not None else DEFAULT_BUDGET.get(args.name, 120.0)
    args.sets = _parse_sets(args.set)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    print(f"rlga experiment {args.name} --seeds {args.seeds} --budget-minutes {args.budget:g} --jobs {args.jobs} "
          f"--out {out}", flush=True)
    timing = EXPERIMENTS[args.name](args, out, print)
    timing["total_wall_seconds"] = time.perf_counter() - t0
    timing["jobs"] = args.jobs
    timing["backend"] = _backend(args)[0]
    (out / f"{args.name}_timing.json").write_text(json.dumps(timing, indent=2) + "\n")
    print(f"wall time {timing['total_wall_seconds']:.0f} s ({timing['learnt']} runs learnt, {timing['cached']} cached); "
          f"results in {out}/", flush=True)
    return 0
