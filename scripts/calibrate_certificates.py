#!/usr/bin/env python3
"""Which certificate rule makes a certified wall-following policy hold in fresh runs? (issue 8)

One learning run per seed answers it for several rules at once. The convergence checks never change
what the learner does (a private simulator, seeds of their own), and the certified rules are nested: a
``rounds=3`` certificate is the ``rounds=2`` one (same runs, same noise seeds) plus one more run per
start, and ``also_maps=training`` adds the training map's starts with seeds of their own. So the run
learns under the default rule but does not stop at its certificate: at every check it runs the longest
still-needed prefix of the rounds-3 plan, and the training map's runs when the rounds-2 prefix passed,
and notes the first check each rule passes — the learning time that rule would report — with the greedy
policy of that moment. Learning ends when every rule has passed or at the budget. Each rule's certified
policy is then re-tested in fresh 10-minute runs from every start of the test map (``rlga compare``'s
fresh seeds) and of the training map. Rows are cached in ``--out`` per seed.

    .venv/bin/python scripts/calibrate_certificates.py --seeds 1..30 --budget-minutes 480 --out runs/calibrate
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy (as rlga_ros does): one 220×220 solve
import numpy as np  # noqa: E402                      # per GA call, threads only contend on 2 shared cores

from rlga_ros.compare import fresh_retest  # noqa: E402
from rlga_ros.core.assessment import wilson  # noqa: E402
from rlga_ros.core.config import load_learning_config, task_preset  # noqa: E402
from rlga_ros.core.evaluation import ConvergenceCheck, EvalResult  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402
from rlga_ros.seeds import parse_range  # noqa: E402

# rule name -> (test-map runs needed in the rounds-3 plan, training map certified too); overrides = the
# configuration that rule is: convergence.rounds=N[, convergence.also_maps=training]
RULES = {"rounds2": (12, False), "rounds3": (18, False), "rounds2+training": (12, True)}
#: rules learning waits for (``--track``); the others are only tried at the moments these certify
TRACK = list(RULES)


class Tracker:
    """A check that records when each rule of RULES would have certified; 'converged' once all have."""

    def __init__(self, run, cfg):
        self.run = run
        train = load_map(cfg.train_map)
        self.full = ConvergenceCheck(
            run.test_world,
            run.encoder,
            run.check.task,
            run.actions,
            cfg.convergence.steps,
            cfg.convergence.test_start,
            run.check.seed,
            sim_kwargs=run.check.sim_kwargs,
            rule="certified",
            rounds=3,
            also=[(train, make_task(cfg.task, train, cfg))],
            rollouts=cfg.convergence.rollouts,
        )  # the judge's runs, as the real rule
        self.first: dict[str, dict] = {}
        self.calls = 0
        self.steps120 = int(round(120 * 60 / cfg.robot.control_period))
        self.at120: dict | None = None

    def _run(self, runner, start, seed) -> bool:
        return not runner.run(self.policy, start, seed, self.full.steps).failed

    def __call__(self, policy, record=False) -> EvalResult:
        call, self.calls = self.calls, self.calls + 1
        self.policy = policy
        todo = [r for r in RULES if r not in self.first]
        if not any(r in TRACK for r in todo):
            todo = []
        need = max((RULES[r][0] for r in todo), default=0)
        world, task = self.full.also[0]  # rounds 0 and 1 of the rounds-3 plan = a rounds-2 certificate
        train = (
            lambda: all(
                self._run(self.full.also_rollouts[0], world.starts[i], seed)  # noqa: E731
                for _k, i, seed in self.full.also_plan(call)[: 2 * len(world.starts)]
            )
        )
        only_train = bool(todo) and all(RULES[r][1] for r in todo)
        train_ok = train() if only_train else False  # verdicts do not depend on the order; this is cheaper
        passed = 0
        if train_ok or not only_train:
            for start, seed in self.full.plan(call)[:need]:
                if not self._run(self.full.rollouts, start, seed):
                    break
                passed += 1
        certifies = any(passed >= RULES[r][0] and not RULES[r][1] for r in todo if r in TRACK)
        if (
            passed >= 12
            and not only_train
            and any(RULES[r][1] for r in todo)
            and (any(RULES[r][1] for r in todo if r in TRACK) or certifies)
        ):
            train_ok = train()
        minutes, st = self.run.session.minutes, self.run.learner.stats
        stats = {"local_problems": st.local_problems, "unsolved": st.unsolved, "generations": st.generations}
        if self.run.session.robot_steps == self.steps120:  # what a 120-minute default run would end with
            self.at120 = {"policy": [int(a) for a in policy], "call": call, **stats}
        for r in todo:
            n, with_train = RULES[r]
            if passed >= n and (train_ok or not with_train):
                self.first[r] = {"call": call, "minutes": minutes, "policy": [int(a) for a in policy], **stats}
        done = all(r in self.first for r in TRACK)
        return EvalResult(2000, 2000 if done else 0, not done, 0, 0, extra={"passed": passed})


def one_seed(seed: int, budget: float, fresh_rounds: int, train_rounds: int, sets: dict) -> dict:
    cfg = load_learning_config(
        [task_preset("wall_following"), "manual"], dict(sets, **{"convergence.budget_minutes": budget})
    )
    run = build_run(cfg, seed)
    tracker = Tracker(run, cfg)
    run.session.check = tracker
    t0, c0 = time.perf_counter(), time.process_time()
    res = run.run()
    learn_cpu = time.process_time() - c0
    train = load_map(cfg.train_map)
    fresh_cache: dict[bytes, dict] = {}
    out = {
        "seed": seed,
        "budget": budget,
        "sets": sets,
        "track": list(TRACK),
        "learning_minutes": res.learning_minutes,
        "rules": {},
    }
    for r, f in tracker.first.items():
        pol = np.array(f["policy"], dtype=np.int64)
        key = pol.tobytes()
        if key not in fresh_cache:
            fresh_cache[key] = {
                "test": fresh_retest(
                    pol, run.test_world, run.encoder, run.check.task, run.actions, cfg, fresh_rounds, seed
                ),
                "training": fresh_retest(
                    pol, train, run.encoder, make_task(cfg.task, train, cfg), run.actions, cfg, train_rounds, seed
                ),
            }
        out["rules"][r] = {
            "minutes": f["minutes"],
            "call": f["call"],
            "fresh": fresh_cache[key],
            **{k: f[k] for k in ("local_problems", "unsolved", "generations", "policy")},
        }
    if tracker.at120 is not None or "rounds2" in tracker.first:
        out["at120"] = dict(tracker.at120 or {})
        if "rounds2" not in tracker.first or tracker.first["rounds2"]["minutes"] > 120:
            pol = np.array(tracker.at120["policy"], dtype=np.int64)
            out["at120"]["fresh_test"] = fresh_retest(
                pol, run.test_world, run.encoder, run.check.task, run.actions, cfg, fresh_rounds, seed
            )
    out["wall_seconds"] = time.perf_counter() - t0
    out["cpu_seconds"] = time.process_time() - c0
    out["learn_cpu_seconds"] = learn_cpu
    return out


def compare_row(row: dict, label: str) -> dict:
    """The row ``rlga compare --variant LABEL --budget-minutes 120 --fresh-rounds R --maps test`` would learn
    for this seed: the same deterministic run, stopped at the default rule's certificate or at 120 min."""
    from rlga_ros.compare import _job_key

    params = [str(task_preset("wall_following")), "manual"]
    sets = dict(row["sets"], **{"convergence.budget_minutes": 120.0})
    r2 = row["rules"].get("rounds2")
    conv = r2 is not None and r2["minutes"] <= 120
    src = r2 if conv else row["at120"]
    fresh = r2["fresh"]["test"] if conv else row["at120"]["fresh_test"]
    return {
        "job": _job_key((label, "rlga", row["seed"], params, sets, len(fresh[0]), ["test"])),
        "label": label,
        "algo": "rlga",
        "seed": row["seed"],
        "converged": conv,
        "minutes": r2["minutes"] if conv else 120.0,
        "checks": src["call"] + 1,
        "wall_seconds": None,
        "cpu_seconds": 0.0,
        "learn_cpu_seconds": None,
        "fresh": {"test": fresh},
        "local_problems": src["local_problems"],
        "unsolved": src["unsolved"],
        "generations": src["generations"],
        "sets": sets,
        "policy": src["policy"],
        "derived_from": "scripts/calibrate_certificates.py (its CPU is counted there)",
    }


def summarise(rows: list[dict], budget: float) -> str:
    lines = [
        f"| rule | certified ≤ 120 min | certified ≤ {budget:g} min | time mean ± σ (min) | median | "
        "fresh proper, test map (95 % CI) | per test start | fresh proper, training map |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in RULES:
        got = [row["rules"][r] for row in rows if r in row["rules"]]
        t = [g["minutes"] for g in got]
        c120 = sum(x <= 120 for x in t)
        ms = f"{statistics.fmean(t):.1f} ± {statistics.stdev(t):.1f}" if len(t) > 1 else (f"{t[0]:.1f}" if t else "–")
        med = f"{statistics.median(t):.1f}" if t else "–"
        cells = []
        for m in ("test", "training"):
            k = sum(x for g in got for st in g["fresh"][m] for x in st)
            n = sum(len(st) for g in got for st in g["fresh"][m])
            lo, hi = wilson(k, n) if n else (0, 0)
            cells.append(f"{k}/{n} = {k / n:.2f} ({lo:.2f}–{hi:.2f})" if n else "–")
        ps = []
        if got:
            for i in range(len(got[0]["fresh"]["test"])):
                k = sum(sum(g["fresh"]["test"][i]) for g in got)
                n = sum(len(g["fresh"]["test"][i]) for g in got)
                lo, hi = wilson(k, n)
                ps.append(f"{k}/{n} ({lo:.2f}–{hi:.2f})")
        lines.append(
            f"| {r} | {c120}/{len(rows)} | {len(t)}/{len(rows)} | {ms} | {med} | {cells[0]} | "
            f"{'; '.join(ps) or '–'} | {cells[1]} |"
        )
    lines.append("")
    lines.append(tests(rows, budget))
    return "\n".join(lines)


def tests(rows: list[dict], budget: float) -> str:
    """rounds3 against rounds2: the price (Fisher on certified counts, log-rank on learning times censored at
    the budget) and the gain (Mann–Whitney on the certified policies' per-policy fresh test-map fractions)."""
    from rlga_ros.compare import fisher_exact
    from rlga_ros.experiments import log_rank, mann_whitney

    out = []
    a, b = "rounds2", "rounds3"
    ca = sum(a in r["rules"] for r in rows)
    cb = sum(b in r["rules"] for r in rows)
    ev = lambda rule: [
        (r["rules"][rule]["minutes"], True) if rule in r["rules"] else (budget, False)  # noqa: E731
        for r in rows
    ]
    frac = lambda rule: [
        sum(map(sum, r["rules"][rule]["fresh"]["test"]))  # noqa: E731
        / sum(map(len, r["rules"][rule]["fresh"]["test"]))
        for r in rows
        if rule in r["rules"]
    ]
    out.append(
        f"{b} vs {a}: certified {cb}/{len(rows)} vs {ca}/{len(rows)}, Fisher p = "
        f"{fisher_exact(cb, len(rows) - cb, ca, len(rows) - ca):.3g}; log-rank p = {log_rank(ev(b), ev(a))['p']:.3g}; "
        f"per-policy fresh fraction Mann–Whitney p = {mann_whitney(frac(b), frac(a))['p']:.3g}"
    )
    same = sum(
        1 for r in rows if a in r["rules"] and b in r["rules"] and r["rules"][a]["call"] == r["rules"][b]["call"]
    )
    out.append(f"{b} certified at the same check as {a} in {same} of {cb} seeds")
    return "\n".join(out)


def filter_rounds(rows: list[dict], rounds: int, sets: dict) -> str:
    """Which rounds-3 certificates would also have been ``rounds`` certificates at the same check (the extra
    runs of that call's plan, same seeds as the real rule), and how those policies fare in the cached fresh
    runs. The others would certify later or never (not measured): a filter, not the rule's calibration."""
    from rlga_ros.core.learning import seeds as run_seeds

    cfg = load_learning_config([task_preset("wall_following"), "manual"], sets)
    kept = []
    for row in rows:
        g = row["rules"].get("rounds3")
        if g is None:
            continue
        run = build_run(cfg, row["seed"])
        chk = ConvergenceCheck(
            run.test_world,
            run.encoder,
            run.check.task,
            run.actions,
            cfg.convergence.steps,
            cfg.convergence.test_start,
            run_seeds(row["seed"])[2],
            sim_kwargs=run.check.sim_kwargs,
            rule="certified",
            rounds=rounds,
            rollouts=cfg.convergence.rollouts,
        )
        pol = np.array(g["policy"], dtype=np.int64)
        ok = True
        for start, seed in chk.plan(g["call"])[18:]:
            if chk.rollouts.run(pol, start, seed, chk.steps).failed:
                ok = False
                break
        if ok:
            kept.append(g)
    k = sum(x for g in kept for st in g["fresh"]["test"] for x in st)
    n = sum(len(st) for g in kept for st in g["fresh"]["test"])
    per = (
        [
            (sum(sum(g["fresh"]["test"][i]) for g in kept), sum(len(g["fresh"]["test"][i]) for g in kept))
            for i in range(6)
        ]
        if kept
        else []
    )
    lo, hi = wilson(k, n) if n else (0, 0)
    return (
        f"rounds {rounds} at the rounds-3 check: {len(kept)} of {sum('rounds3' in r['rules'] for r in rows)} "
        f"certificates kept; fresh test-map runs {k}/{n} = {k / max(n, 1):.2f} ({lo:.2f}–{hi:.2f}); per start "
        + ", ".join(f"{a}/{b}" for a, b in per)
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seeds", default="1..30")
    ap.add_argument("--budget-minutes", type=float, default=480.0)
    ap.add_argument("--fresh-rounds", type=int, default=5, help="fresh runs per test-map start (default 5)")
    ap.add_argument("--train-rounds", type=int, default=2, help="fresh runs per training-map start (default 2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument(
        "--track",
        default=",".join(RULES),
        help="rules learning continues for (default: all); the others are tried only when one of "
        "these certifies, e.g. --track rounds2,rounds3",
    )
    ap.add_argument("--out", default="runs/calibrate")
    ap.add_argument(
        "--compare-out",
        help="also write each seed's 120-minute default-rule row for `rlga compare "
        "--variant LABEL --out DIR` here (LABEL via --compare-label)",
    )
    ap.add_argument("--compare-label", default="base")
    ap.add_argument("--summary-only", action="store_true", help="print the table of the rows cached in --out")
    ap.add_argument(
        "--filter-rounds",
        type=int,
        help="with --summary-only: which rounds-3 certificates pass this many rounds at the same check",
    )
    a = ap.parse_args()
    from rlga_ros.core.config import parse_overrides

    sets = parse_overrides(a.set) if a.set else {}
    TRACK[:] = [r for r in a.track.split(",") if r]
    if not set(TRACK) <= set(RULES) or not TRACK:
        ap.error(f"--track: rules are {list(RULES)}")
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    rows, t0 = [], time.perf_counter()
    if a.summary_only:
        rows = [
            json.loads((out / f"seed{s}.json").read_text())
            for s in parse_range(a.seeds)
            if (out / f"seed{s}.json").exists()
        ]
        print(summarise(rows, a.budget_minutes))
        if a.filter_rounds:
            print(filter_rounds(rows, a.filter_rounds, sets))
        print(
            f"\n{len(rows)} seeds; CPU of all rows {sum(r['cpu_seconds'] for r in rows):.0f} s, wall of all rows "
            f"{sum(r['wall_seconds'] for r in rows):.0f} s"
        )
        return 0
    for s in parse_range(a.seeds):
        f = out / f"seed{s}.json"
        key = {"budget": a.budget_minutes, "sets": sets, "track": TRACK}
        if f.exists():
            r = json.loads(f.read_text())
            if {"budget": r["budget"], "sets": r["sets"], "track": r.get("track", list(RULES))} == key and all(
                len(g["fresh"]["test"][0]) == a.fresh_rounds for g in r["rules"].values()
            ):
                rows.append(r)
                continue
        r = one_seed(s, a.budget_minutes, a.fresh_rounds, a.train_rounds, sets)
        f.write_text(json.dumps(r) + "\n")
        rows.append(r)
        if a.compare_out:
            Path(a.compare_out).mkdir(parents=True, exist_ok=True)
            c = compare_row(r, a.compare_label)
            (Path(a.compare_out) / f"{a.compare_label}-seed{s}.json").write_text(json.dumps(c) + "\n")
        got = ", ".join(f"{k} {v['minutes']:.0f}" for k, v in r["rules"].items()) or "none"
        print(
            f"seed {s}: certified (min) {got}; {r['wall_seconds']:.0f} s wall, {r['cpu_seconds']:.0f} s CPU", flush=True
        )
    print(summarise(rows, a.budget_minutes))
    print(
        f"\n{len(rows)} seeds; wall {time.perf_counter() - t0:.0f} s this call; CPU of all rows "
        f"{sum(r['cpu_seconds'] for r in rows):.0f} s, wall of all rows {sum(r['wall_seconds'] for r in rows):.0f} s"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
