"""``rlga search``: Optuna (TPE) search over the TTD parameters β, λ, γ, m of TTD(λ,m) or RL-GA.

The paper tuned β, λ, γ, m with a GA; here Optuna's TPE sampler proposes them in the paper's ranges
(β ∈ [0.1, 0.9], λ ∈ [0, 1], γ ∈ [0.7, 0.99], m ∈ [5, 60] integer). A trial's objective is the mean
learning time (robot minutes) over ``--seeds``, a run that did not converge within the budget counting
as the budget — so "never converges" is the worst value and the search minimises both slowness and
failure. Each (trial, seed) is one :func:`rlga_ros.seeds.one_run` (the run of ``rlga seeds``/``rlga learn``).

Runs go to a local process pool (``--backend local``, ``--jobs`` processes) or to Ray
(``--backend ray``: ``ray.init(address=ADDR)`` for an existing cluster, whose workers must have rlga_ros
installed, or a private local instance with ``--jobs`` CPUs). Up to ``--parallel`` trials are in flight
at once (default: enough to keep every worker busy); TPE's ``constant_liar`` keeps concurrent trials
apart. Results: ``trials.json`` (every trial, its parameters, value and per-seed rows), ``best.yaml`` (a
parameter file for ``rlga seeds --params``/``rlga learn --params``) and ``summary.json``.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from concurrent.futures import FIRST_COMPLETED, Future, wait
from pathlib import Path
from typing import Callable

import yaml

from .backends import LocalBackend, RayBackend, make_backend  # noqa: F401  (LocalBackend, RayBackend: the API)
from .backends import add_arguments as add_backend_arguments
from .core.errors import UsageError
from .seeds import one_run

#: name → (low, high, integer?) — the ranges of the paper's grid
SPACE = {
    "beta": (0.1, 0.9, False),
    "lam": (0.0, 1.0, False),
    "gamma": (0.7, 0.99, False),
    "m": (5, 60, True),
}


def suggest(trial) -> dict:
    out = {}
    for name, (lo, hi, integer) in SPACE.items():
        out[name] = trial.suggest_int(name, lo, hi) if integer else trial.suggest_float(name, lo, hi)
    return out


def objective(rows: list[dict], budget_minutes: float) -> float:
    """Mean learning time over the runs; a run that did not converge counts as the budget."""
    return sum(r["minutes"] if r["converged"] else budget_minutes for r in rows) / len(rows)


def make_study(seed: int, startup: int, storage: str | None = None, name: str | None = None):
    import optuna

    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        sampler = optuna.samplers.TPESampler(seed=seed, n_startup_trials=startup, constant_liar=True)
    return optuna.create_study(
        direction="minimize", sampler=sampler, storage=storage, study_name=name, load_if_exists=storage is not None
    )


def run_search(
    algo: str,
    trials: int,
    seeds: list[int],
    budget_minutes: float,
    backend,
    params: list[str],
    sets: dict | None = None,
    parallel: int | None = None,
    sampler_seed: int = 0,
    startup: int = 10,
    study=None,
    log: Callable[[str], None] = print,
) -> dict:
    """Ask/tell loop: keeps ``parallel`` trials in flight, each one job per seed on ``backend``."""
    study = study or make_study(sampler_seed, startup)
    parallel = parallel or max(1, math.ceil(backend.workers / len(seeds)))
    base_sets = dict(sets or {}, algo=algo, **{"convergence.budget_minutes": budget_minutes})
    pending: dict[Future, tuple[int, int]] = {}
    live: dict[int, dict] = {}  # trial number → {"trial", "params", "rows", "t0"}
    done: list[dict] = []
    asked = 0
    t_start = time.perf_counter()

    def ask() -> None:
        nonlocal asked
        trial = study.ask()
        p = suggest(trial)
        job_sets = dict(base_sets, **{f"ttd.{k}": v for k, v in p.items()})
        live[trial.number] = {"trial": trial, "params": p, "rows": [], "t0": time.perf_counter()}
        for s in seeds:
            pending[backend.submit(one_run, (algo, s, params, job_sets, 0))] = (trial.number, s)
        asked += 1

    while asked < min(parallel, trials):
        ask()
    while pending:
        finished, _ = wait(list(pending), return_when=FIRST_COMPLETED)
        for fut in finished:
            number, _seed = pending.pop(fut)
            t = live[number]
            t["rows"].append(fut.result())
            if len(t["rows"]) < len(seeds):
                continue
            value = objective(t["rows"], budget_minutes)
            study.tell(t["trial"], value)
            rows = sorted(t["rows"], key=lambda r: r["seed"])
            conv = sum(r["converged"] for r in rows)
            done.append(
                {
                    "number": number,
                    "params": t["params"],
                    "value": value,
                    "converged": conv,
                    "runs": len(rows),
                    "wall_seconds": time.perf_counter() - t["t0"],
                    "rows": [{k: r[k] for k in ("seed", "converged", "minutes", "best_check")} for r in rows],
                }
            )
            del live[number]
            ps = ", ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in t["params"].items())
            log(
                f"[trial {number + 1}/{trials}] {ps}: {value:.1f} min (converged {conv}/{len(rows)}); "
                f"best so far {study.best_value:.1f} min"
            )
            if asked < trials:
                ask()
    best = study.best_trial
    return {
        "algo": algo,
        "seeds": seeds,
        "budget_minutes": budget_minutes,
        "trials": sorted(done, key=lambda d: d["number"]),
        "best": {"number": best.number, "value": best.value, "params": best.params},
        "wall_seconds": time.perf_counter() - t_start,
    }


def validate(
    algo: str,
    best_params: dict,
    seeds: list[int],
    budget_minutes: float,
    backend,
    params: list[str],
    sets: dict | None = None,
) -> dict:
    """The best parameters and the base ones (``params`` alone, e.g. the paper's manual set) on held-out
    ``seeds``, same rule as the search: a 4-seed optimum that does not hold here was seed luck."""
    base_sets = dict(sets or {}, algo=algo, **{"convergence.budget_minutes": budget_minutes})
    variants = {"best": dict(base_sets, **{f"ttd.{k}": v for k, v in best_params.items()}), "base": base_sets}
    futs = {(name, s): backend.submit(one_run, (algo, s, params, v, 0)) for name, v in variants.items() for s in seeds}
    out = {"seeds": seeds}
    for name in variants:
        rows = sorted((futs[(name, s)].result() for s in seeds), key=lambda r: r["seed"])
        out[name] = {
            "objective": objective(rows, budget_minutes),
            "converged": sum(r["converged"] for r in rows),
            "runs": len(rows),
            "rows": [{k: r[k] for k in ("seed", "converged", "minutes")} for r in rows],
        }
    out["best_holds"] = out["best"]["objective"] < out["base"]["objective"]
    return out


def best_yaml(result: dict) -> str:
    p = result["best"]["params"]
    head = (
        f"# rlga search --algo {result['algo']}: best of {len(result['trials'])} trials, mean learning time "
        f"{result['best']['value']:.1f} robot-min over seeds {result['seeds']} (non-converged = "
        f"{result['budget_minutes']:g})\n"
    )
    return head + yaml.safe_dump(
        {"ttd": {"beta": float(p["beta"]), "lam": float(p["lam"]), "gamma": float(p["gamma"]), "m": int(p["m"])}},
        sort_keys=False,
    )


def add_arguments(sp) -> None:
    sp.add_argument("--algo", default="ttd", choices=("ttd", "rlga"), help="learner whose parameters are searched")
    sp.add_argument("--trials", type=int, default=20, help="Optuna trials")
    sp.add_argument("--seeds", default="1..4", help="'A..B' or a comma list; objective = mean over them")
    sp.add_argument(
        "--budget-minutes",
        type=float,
        default=120.0,
        help="robot-time budget per run (and the value of a run that does not converge)",
    )
    add_backend_arguments(sp)
    sp.add_argument("--jobs", type=int, default=2, help="local processes / CPUs of the local Ray instance")
    sp.add_argument(
        "--parallel", type=int, default=None, help="trials in flight at once (default: ceil(workers / seeds))"
    )
    sp.add_argument("--startup", type=int, default=10, help="random trials before TPE takes over")
    sp.add_argument("--sampler-seed", type=int, default=0, help="seed of the TPE sampler")
    sp.add_argument("--storage", default=None, help="Optuna storage URL (e.g. sqlite:///runs/search.db) to resume")
    sp.add_argument("--params", action="append", default=None, help="base parameter files (default: manual)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    sp.add_argument(
        "--validate-seeds",
        default=None,
        metavar="A..B",
        help="held-out seeds: afterwards run the best and the base parameters on them and report both",
    )
    sp.add_argument("--out", default="runs/search", help="trials, summary.json")


def main(args) -> int:
    from .core.config import parse_overrides, task_preset
    from .seeds import parse_range

    seeds = parse_range(args.seeds)
    if args.trials < 1 or not seeds:
        raise UsageError("need --trials >= 1 and at least one seed")
    params = [str(task_preset("wall_following")), *(args.params or ["manual"])]
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    backend = make_backend(args.backend, args.jobs, args.address)
    print(
        f"rlga search --algo {args.algo} --trials {args.trials} --seeds {args.seeds} --budget-minutes "
        f"{args.budget_minutes:g} --backend {args.backend}: {backend.workers} workers",
        flush=True,
    )
    study = make_study(args.sampler_seed, args.startup, args.storage, f"rlga-{args.algo}" if args.storage else None)
    held_out = parse_range(args.validate_seeds) if args.validate_seeds else []
    if set(held_out) & set(seeds):
        raise UsageError(
            f"--validate-seeds {args.validate_seeds}: overlaps --seeds {args.seeds} (held-out means unseen)"
        )
    try:
        res = run_search(
            args.algo,
            args.trials,
            seeds,
            args.budget_minutes,
            backend,
            params,
            parse_overrides(args.set),
            args.parallel,
            args.sampler_seed,
            args.startup,
            study,
            log=lambda s: print(s, flush=True),
        )
        if held_out:
            print(
                f"validating the best and the base parameters on held-out seeds {args.validate_seeds} ...", flush=True
            )
            res["validation"] = validate(
                args.algo,
                res["best"]["params"],
                held_out,
                args.budget_minutes,
                backend,
                params,
                parse_overrides(args.set),
            )
    finally:
        backend.close()
    res["backend"] = args.backend
    (out / "trials.json").write_text(json.dumps(res, indent=2) + "\n")
    (out / "best.yaml").write_text(best_yaml(res))
    b = res["best"]
    (out / "summary.json").write_text(
        json.dumps(
            {
                k: res[k]
                for k in ("algo", "seeds", "budget_minutes", "best", "wall_seconds", "backend", "validation")
                if k in res
            },
            indent=2,
        )
        + "\n"
    )
    ps = ", ".join(f"{k} = {v:.4g}" for k, v in b["params"].items())
    print(
        f"\nbest (trial {b['number'] + 1}): {ps}: mean learning time {b['value']:.1f} robot-min "
        f"(non-converged = {args.budget_minutes:g})\nwall time {res['wall_seconds']:.0f} s; {out}/best.yaml, "
        f"{out}/trials.json"
    )
    v = res.get("validation")
    if v:
        print(
            f"held-out seeds {args.validate_seeds}: best {v['best']['objective']:.1f} min "
            f"(converged {v['best']['converged']}/{v['best']['runs']}), base {v['base']['objective']:.1f} min "
            f"(converged {v['base']['converged']}/{v['base']['runs']}): the optimum "
            f"{'holds' if v['best_holds'] else 'does NOT hold'} on unseen seeds"
        )
    return 0
