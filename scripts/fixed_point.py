"""Does value learning keep a good table? Learning started *on* a table that passes ~all fresh runs.

Why: tables over the 220 SOM states exist that pass 180/180 fresh test-map runs (scripts/table_ceiling.py),
learnt tables reach ~0.86 (test) / ~0.40 (training). One explanation is structural: over aliased states
the fixed point of TD/Q-value learning need not be a good policy, so learning would *leave* a good table
even when started on it. This measures it: Q is initialised so that its greedy policy *is* the good table
(``margin``: 0 for the table's action, ``-margin`` for the others; ``learnt``: a learnt Q-table with each
state's argmax forced onto the table by swapping two values), then the learner runs as usual in the
training map (manual parameters, compiled backend, no convergence stop: the run's check is replaced by a
snapshot of Q every ``--every`` robot-minutes). Every snapshot's greedy policy is judged on fresh runs
from every start of the test and training maps (core/assessment's seeds, compiled judge, the same seeds
for every snapshot). The control (``certified``): ordinary learning from scratch until the certificate
(or the budget), then the same learning carries on, snapshot at certification and every ``--every``
minutes after; its Q at that point is also what ``learnt`` starts from (same algorithm, same seed).

    T=/work/runs/fixpoint; P=.venv/bin/python
    $P scripts/fixed_point.py run --algo rlga --init certified --seeds 1..30 --out $T/rlga-certified.json
    $P scripts/fixed_point.py run --algo ttd  --init certified --seeds 1..30 --out $T/ttd-certified.json
    for a in rlga ttd; do for m in 0.01 0.5; do
      $P scripts/fixed_point.py run --algo $a --init margin --margin $m --seeds 1..30 --out $T/$a-m$m.json
    done
      $P scripts/fixed_point.py run --algo $a --init learnt --q-from $T/$a-certified.json --seeds 1..30 \\
          --out $T/$a-learnt.json
    done
    $P scripts/fixed_point.py run --algo ttd --init margin --margin 0.5 --behaviour-table --seeds 1..30 \
        --out $T/ttd-m0.5-acttable.json                  # TTD acting by the table: its own values
    $P scripts/fixed_point.py summary --compact $T/*.json   # the table of docs/LEARNING.md (--places: where)

Variants measured there: ``--set ttd.beta=0.05``, ``--set baseline.epsilon=0``, ``--table`` the distilled
search's table, ``--minutes 480 --every 40``; every command with its CPU time is in the docs.

The good table: ``--table`` (default docs/figures/table_ceiling/base.json, its ``best``: the table searched
from RL-GA's best saved table). Results: docs/LEARNING.md, "Does learning keep a good table?".
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections import Counter  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import rlga_ros  # noqa: E402,F401  (the package; OPENBLAS_NUM_THREADS is set above, before numpy)
from rlga_ros.core.assessment import run_seed  # noqa: E402
from rlga_ros.core.compiled import CompiledJudge  # noqa: E402
from rlga_ros.core.config import load_task_config, parse_overrides  # noqa: E402
from rlga_ros.core.evaluation import EvalResult  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402

DEFAULT_TABLE = ROOT / "docs" / "figures" / "table_ceiling" / "base.json"
JUDGE_MAPS = ("test", "training")
#: salt of the snapshot judging (core/assessment seeds; not the seeds `rlga evaluate` uses by default)
JUDGE_SALT = 16
#: learning seeds of the runs started on the table (the certified runs use the seeds themselves)
SEED_OFFSET = 1000


# ------------------------------------------------------------------------------------------------
# Q initialisation
# ------------------------------------------------------------------------------------------------
def margin_q(table, n_actions: int, margin: float) -> np.ndarray:
    """Q = 0 for the table's action, ``-margin`` for every other: argmax is the table, by ``margin``."""
    if margin <= 0:
        raise ValueError(f"margin: must be > 0 (a tie is no greedy policy), got {margin}")
    table = np.asarray(table, dtype=np.int64)
    q = np.full((len(table), n_actions), -float(margin))
    q[np.arange(len(table)), table] = 0.0
    return q


def force_argmax(q, table, nudge: float = 1e-9) -> np.ndarray:
    """``q`` with each state's best value swapped onto the table's action (values kept, only their places
    change); a tie left after the swap is broken by ``nudge`` towards the table."""
    q = np.array(q, dtype=np.float64, copy=True)
    table = np.asarray(table, dtype=np.int64)
    rows = np.arange(len(table))
    best = q.argmax(axis=1)
    hi, lo = q[rows, best].copy(), q[rows, table].copy()
    q[rows, best], q[rows, table] = lo, hi
    tie = (q == q[rows, table][:, None]).sum(axis=1) > 1
    q[rows[tie], table[tie]] += nudge * np.maximum(1.0, np.abs(q[rows[tie], table[tie]]))
    return q


def agreement(q, table, mask=None, weights=None) -> float:
    """Fraction of states (``mask``: those counted; ``weights``: how much each counts) whose greedy action
    is the table's."""
    same = (np.argmax(q, axis=1) == np.asarray(table)).astype(np.float64)
    w = np.ones(len(same)) if weights is None else np.asarray(weights, dtype=np.float64)
    if mask is not None:
        w = w * np.asarray(mask, dtype=np.float64)
    return float((same * w).sum() / w.sum()) if w.sum() > 0 else float("nan")


# ------------------------------------------------------------------------------------------------
# Judging snapshots: core/assessment.assess's compiled path, runners kept across calls
# ------------------------------------------------------------------------------------------------
class Judge:
    """Fresh greedy runs from every start of ``maps`` (assessment seeds ``run_seed(map, start, k, salt)``,
    2000 steps: what :func:`core.assessment.assess` runs with ``rollouts='compiled'``), judges built once."""

    def __init__(self, cfg, encoder, actions, maps=JUDGE_MAPS, seeds: int = 2, salt: int = JUDGE_SALT):
        self.seeds, self.salt = seeds, salt
        self.plan = []
        for m in maps:
            w = load_map(m)
            j = CompiledJudge(w, encoder, make_task(cfg.task, w, cfg), actions, cfg.robot, cfg.sonar)
            self.plan += [(w, i, j) for i in range(len(w.starts))]

    def __call__(self, policy, record: bool = False) -> dict:
        """{map: [proper, runs]}, 'fails': the failure cells (1 m) per map, 'steps': steps simulated;
        ``record``: 'records', every run's (map, compiled Rollout) with poses, states and rewards."""
        out: dict = {"fails": {}, "steps": 0}
        recs = []
        for w, i, judge in self.plan:
            k_ok = out.setdefault(w.name, [0, 0])
            for k in range(self.seeds):
                r = judge.run(policy, w.starts[i], run_seed(w.name, i, k, self.salt), 2000, record)
                out["steps"] += r.steps
                k_ok[1] += 1
                if r.failed:
                    x, y, _ = r.end
                    out["fails"].setdefault(w.name, []).append([math.floor(x) + 0.5, math.floor(y) + 0.5])
                else:
                    k_ok[0] += 1
                if record:
                    recs.append((w.name, r))
        if record:
            out["records"] = recs
        return out


def reading_class(ranges: np.ndarray, p) -> np.ndarray:
    """The reinforcement class of each reading (0 ok, 1 too close, 2 too far): scripts/som_input_check.py's."""
    close = ranges[:, list(p.close_sonars)].min(axis=1) < p.d_min
    far = ranges[:, list(p.side_sonars)].min(axis=1) > p.d_max
    return np.where(close, 1, np.where(far, 2, 0))


def table_profile(table, judge: Judge, wf=None) -> dict:
    """Where the good table's own runs are in each state: visits per state, the cells (1 m), and (``wf``:
    the task's WallFollowingParams) each state's aliasing: the share of its readings whose reinforcement
    class is not the state's majority class."""
    j = judge(table, record=True)
    n = len(table)
    visits = np.zeros(n)
    cls = np.zeros((n, 3))
    cells: dict[int, Counter] = {}
    for name, r in j["records"]:
        s = np.asarray(r.states[:-1])
        np.add.at(visits, s, 1.0)
        if wf is not None:
            np.add.at(cls, (s, reading_class(np.asarray(r.ranges[:-1]), wf)), 1.0)
        for st, (x, y) in zip(s, r.poses[:-1, :2]):
            cells.setdefault(int(st), Counter())[f"{name} ({math.floor(x) + 0.5}, {math.floor(y) + 0.5})"] += 1
    tot = cls.sum(axis=1)
    minority = np.where(tot > 0, 1.0 - cls.max(axis=1) / np.maximum(tot, 1.0), 0.0)
    return {"visits": visits, "minority": minority, "cells": cells, "proper": {m: j[m] for m in JUDGE_MAPS}}


# ------------------------------------------------------------------------------------------------
# One learning run started on the table (or the control), with snapshots
# ------------------------------------------------------------------------------------------------
class Snapshots:
    """Stands in for the run's convergence check: never converges (``real``: None) or, for the control,
    asks the real check until it first passes; keeps Q every ``every_steps`` robot steps from then on."""

    def __init__(self, run, every_steps: int, real=None, stop_steps: int | None = None, cert_steps: int | None = None):
        self.run, self.every, self.real, self.stop, self.cert_steps = run, every_steps, real, stop_steps, cert_steps
        self.origin = None if real is not None else 0  # robot step the snapshots count from
        self.qs: list[tuple[int, np.ndarray, np.ndarray]] = []  # (robot steps, Q, visited states)
        self.calls = 0

    def take(self) -> None:
        lr = self.run.learner
        steps = self.run.session.robot_steps
        if not self.qs or self.qs[-1][0] != steps:
            self.qs.append((steps, lr.q.copy(), lr.transitions.visits > 0))

    def __call__(self, policy, record: bool = False) -> EvalResult:
        steps = self.run.session.robot_steps
        if self.origin is None:
            res = self.real(policy, record)
            if res.converged:
                self.origin = steps
                self.take()
            elif self.cert_steps is not None and steps >= self.cert_steps:
                self.run.session.finished = True  # the control: no certificate within its budget
        elif (steps - self.origin) % self.every == 0:
            self.take()
        if self.stop is not None and self.origin is not None and steps - self.origin >= self.stop:
            self.run.session.finished = True  # the control: enough learning after its certificate
        self.calls += 1
        return EvalResult(steps=0, proper_steps=0, failed=True, negatives=0, episodes=0)


def config(algo: str, budget_minutes: float, check_every: int, sets: dict | None = None):
    over = {
        "algo": algo,
        "learning.backend": "compiled",
        "convergence.budget_minutes": budget_minutes,
        "convergence.check_every_steps": check_every,
        **(sets or {}),
    }
    return load_task_config("wall_following", ["manual"], over)


def learn_from(
    algo: str,
    seed: int,
    q0: np.ndarray | None,
    *,
    minutes: float = 120.0,
    every_minutes: float = 10.0,
    certify_budget: float = 480.0,
    sets: dict | None = None,
    behaviour: np.ndarray | None = None,
):
    """Learning with Q0 = ``q0`` for ``minutes`` robot-minutes (snapshots every ``every_minutes``), or, with
    ``q0`` None, the control: learn from scratch until the certificate (at most ``certify_budget``
    minutes), then ``minutes`` more. ``behaviour``: TTD acts by this table instead of its greedy policy
    (still ε-random): the values of the table's own experience, whose greedy policy is judged (the
    reference loop; the compiled one has no such hook). Returns (run, snapshots, certified minutes or None)."""
    if behaviour is not None:
        if algo != "ttd" or q0 is None:
            raise ValueError("behaviour: only for --algo ttd started from a Q0")
        sets = {**(sets or {}), "learning.backend": "reference"}
    base = config(algo, 1.0, 200, sets)
    period = base.robot.control_period
    every = int(round(every_minutes * 60 / period))
    if q0 is None:
        cfg = config(algo, certify_budget + minutes, base.convergence.check_every_steps, sets)
        if every % cfg.convergence.check_every_steps:
            raise ValueError(f"--every: {every} steps is not a multiple of the check interval")
    else:
        cfg = config(algo, minutes, every, sets)
    run = build_run(cfg, seed)
    stop = int(round(minutes * 60 / period))
    control = q0 is None
    snaps = Snapshots(
        run,
        every,
        real=run.check if control else None,
        stop_steps=stop if control else None,
        cert_steps=int(round(certify_budget * 60 / period)) if control else None,
    )
    run.session.check = snaps  # the compiled session asks its own reference
    if q0 is not None:
        if q0.shape != run.learner.q.shape:
            raise ValueError(f"q0: shape {q0.shape}, the learner's Q is {run.learner.q.shape}")
        run.learner.q[...] = q0
        snaps.take()
    if behaviour is not None:
        lr, act = run.learner, np.asarray(behaviour, dtype=np.int64)

        def choose(s: int) -> int:
            if lr.rng.random() < lr.params.epsilon:
                return int(lr.rng.integers(lr.n_actions))
            return int(act[s])

        lr.choose = choose
    run.run()
    snaps.take()
    cert = None if snaps.origin is None or not control else snaps.origin * period / 60.0
    if q0 is None and snaps.origin is None:  # never certified: the budget's end is its only snapshot
        snaps.qs = snaps.qs[-1:]
    return run, snaps, cert


def measure(snaps: Snapshots, origin: int, period: float, table, judge: Judge, weights) -> list[dict]:
    """Per snapshot: minutes since the origin, agreement with the table, fresh proper runs per map."""
    rows = []
    for steps, q, visited in snaps.qs:
        pol = np.argmax(q, axis=1)
        j = judge(pol)
        rows.append(
            {
                "minutes": round((steps - origin) * period / 60.0, 3),
                "robot_minutes": round(steps * period / 60.0, 3),
                "agree_visited": agreement(q, table, mask=visited),
                "visited": int(visited.sum()),
                "agree_weighted": agreement(q, table, weights=weights),
                "changed": [int(s) for s in np.flatnonzero(pol != table)],
                "greedy": [int(x) for x in pol],
                **{m: j[m] for m in JUDGE_MAPS},
                "fails": j["fails"],
            }
        )
    return rows


def negatives(run, origin: int, every: int) -> dict:
    """When the learner met its first negative reinforcement after the origin, how many per snapshot
    interval, and (RL-GA) the local problems by then: did the table leave only after a failure?"""
    flags = np.frombuffer(bytes(run.session.negative_flags), dtype=np.uint8)[origin:]
    hit = np.flatnonzero(flags)
    per = [int(flags[i : i + every].sum()) for i in range(0, len(flags), every)]
    return {
        "first_negative_step": int(hit[0]) if len(hit) else None,
        "negatives_per_interval": per,
        "timeline": [list(map(int, t)) for t in run.session.timeline],
    }


def parse_seeds(spec: str) -> list[int]:
    out = []
    for part in spec.split(","):
        if ".." in part:
            a, b = part.split("..")
            out += list(range(int(a), int(b) + 1))
        elif part.strip():
            out.append(int(part))
    return out


def load_table(path) -> np.ndarray:
    return np.asarray(json.loads(Path(path).read_text())["best"], dtype=np.int64)


def cmd_run(a) -> int:
    table = load_table(a.table)
    sets = parse_overrides(a.set)
    c0, t0 = time.process_time(), time.perf_counter()
    probe = build_run(config(a.algo, 1.0, 200), 1)
    judge = Judge(probe.cfg, probe.encoder, probe.actions, seeds=a.judge_seeds)
    prof = table_profile(table, judge, probe.cfg.wall_following)
    n_actions = probe.learner.n_actions
    q_from = json.loads(Path(a.q_from).read_text()) if a.q_from else None
    period = probe.cfg.robot.control_period
    out = {
        "command": "scripts/fixed_point.py " + " ".join(sys.argv[1:]),
        "algo": a.algo,
        "init": a.init,
        "margin": a.margin,
        "sets": sets,
        "behaviour_table": a.behaviour_table,
        "table": str(a.table),
        "table_proper": prof["proper"],
        "table_visits": prof["visits"].tolist(),
        "table_minority": prof["minority"].tolist(),
        "judge_seeds": a.judge_seeds,
        "period": period,
        "judge_salt": JUDGE_SALT,
        "seeds": [],
    }
    for seed in parse_seeds(a.seeds):
        s0 = time.process_time()
        if a.init == "certified":
            q0, learn_seed = None, seed
        elif a.init == "margin":
            q0, learn_seed = margin_q(table, n_actions, a.margin), seed + SEED_OFFSET
        else:
            src = {r["seed"]: r for r in q_from["seeds"]}[seed]
            q0, learn_seed = force_argmax(np.asarray(src["q_origin"]), table), seed + SEED_OFFSET
        run, snaps, cert = learn_from(
            a.algo,
            learn_seed,
            q0,
            minutes=a.minutes,
            every_minutes=a.every,
            certify_budget=a.budget,
            sets=sets,
            behaviour=table if a.behaviour_table else None,
        )
        origin = snaps.origin or 0
        rows = measure(snaps, origin, period, table, judge, prof["visits"])
        rec = {
            "seed": seed,
            "learn_seed": learn_seed,
            "certified_minutes": cert,
            "snapshots": rows,
            "q_origin": snaps.qs[0][1].tolist() if a.init == "certified" else None,
            **negatives(run, snaps.origin or 0, int(round(a.every * 60 / period))),
            "cpu_seconds": time.process_time() - s0,
        }
        out["seeds"].append(rec)
        last = rows[-1]
        print(
            f"{a.algo} {a.init} seed {seed}: cert {cert}  t={last['minutes']}  agree {rows[0]['agree_weighted']:.3f}"
            f"->{last['agree_weighted']:.3f}  test {rows[0]['test']}->{last['test']}  training "
            f"{rows[0]['training']}->{last['training']}  ({rec['cpu_seconds']:.0f} s CPU)",
            flush=True,
        )
    out["cpu_seconds"], out["wall_seconds"] = time.process_time() - c0, time.perf_counter() - t0
    Path(a.out).parent.mkdir(parents=True, exist_ok=True)
    Path(a.out).write_text(json.dumps(out) + "\n")
    print(f"{a.out}: {out['cpu_seconds']:.0f} s CPU, {out['wall_seconds']:.0f} s wall")
    return 0


def wilson(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    if n == 0:
        return (float("nan"), float("nan"))
    p = k / n
    d = 1 + z * z / n
    c = (p + z * z / (2 * n)) / d
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / d
    return (c - h, c + h)


def frac(rs, m) -> str:
    k, n = sum(r[m][0] for r in rs), sum(r[m][1] for r in rs)
    return f"{k / n:.2f}" if n else "–"


def compact(files, at=(0, 10, 30, 60, 120)) -> None:
    """One row per file: runs still on the table, agreement, churn, fresh proper fractions over time."""
    hdr = " / ".join(f"{t:g}" for t in at)
    print(
        f"| run (30 seeds) | runs | on the table after 10 / 120 min | agreement at 120 | changed per 10 min "
        f"(mean, 10–120) | test proper at {hdr} min | training proper at {hdr} min |"
    )
    print("|---|---|---|---|---|---|---|")
    for f in files:
        d = json.loads(Path(f).read_text())
        if "init" not in d:  # not a run of this script (e.g. a table_ceiling judge JSON beside them)
            continue
        seeds = [s for s in d["seeds"] if s["snapshots"]]
        if d["init"] == "certified":
            seeds = [s for s in seeds if s["certified_minutes"] is not None]
        label = f"{d['algo']} {d['init']}" + (f" {d['margin']}" if d["init"] == "margin" else "")
        label += "".join(f", {k}={v}" for k, v in (d.get("sets") or {}).items())
        label += ", acting by the table" if d.get("behaviour_table") else ""
        if Path(d["table"]).name != DEFAULT_TABLE.name:
            label += f", table {Path(d['table']).stem}"
        by = {t: [r for s in seeds for r in s["snapshots"] if r["minutes"] == t] for t in at}
        if not all(by.values()):
            print(f"| {label} | {len(seeds)} | (snapshots at other times: see the full table) |||||")
            continue
        w = np.asarray(d["table_visits"])
        churn = [
            float((w * (np.asarray(b["greedy"]) != np.asarray(a["greedy"]))).sum() / w.sum())
            for s in seeds
            for a, b in zip(s["snapshots"], s["snapshots"][1:])
            if "greedy" in a and "greedy" in b
        ]
        kept = " / ".join(str(sum(r["agree_weighted"] == 1.0 for r in by[t])) for t in (10, 120))
        ch = f"{np.mean(churn):.2f}" if churn else "–"
        agree = np.mean([r["agree_weighted"] for r in by[120]])
        print(f"| {label} | {len(seeds)} | {kept} | {agree:.2f} | {ch} | ", end="")
        print(" / ".join(frac(by[t], "test") for t in at), "|", " / ".join(frac(by[t], "training") for t in at), "|")


def per_seed(d, t: float) -> list[float]:
    """Each run's fresh proper fraction (test and training pooled) at ``t`` minutes after its origin."""
    out = []
    for s in d["seeds"]:
        r = next((r for r in s["snapshots"] if r["minutes"] == t), None)
        if r is not None and (d["init"] != "certified" or s["certified_minutes"] is not None):
            out.append(sum(r[m][0] for m in JUDGE_MAPS) / sum(r[m][1] for m in JUDGE_MAPS))
    return out


def versus(files, t: float) -> None:
    """Mann–Whitney on the per-run fresh proper fractions at ``t``, every file against the first."""
    from rlga_ros.experiments.stats import mann_whitney

    ds = [json.loads(Path(f).read_text()) for f in files]
    x = per_seed(ds[0], t)
    print(f"per-run fresh proper fraction at {t:g} min (mean), against {Path(files[0]).stem}:")
    print(f"  {Path(files[0]).stem}: {np.mean(x):.3f} ({len(x)} runs)")
    for f, d in zip(files[1:], ds[1:]):
        y = per_seed(d, t)
        print(f"  {Path(f).stem}: {np.mean(y):.3f} ({len(y)} runs), Mann–Whitney p = {mann_whitney(x, y)['p']:.2g}")


def cmd_summary(a) -> int:
    if a.compact:
        compact(a.files)
        return 0
    if a.versus is not None:
        versus(a.files, a.versus)
        return 0
    for f in a.files:
        d = json.loads(Path(f).read_text())
        if "init" not in d:  # not a run of this script
            continue
        label = f"{d['algo']} {d['init']}" + (f" {d['margin']}" if d["init"] == "margin" else "")
        seeds = [s for s in d["seeds"] if s["snapshots"]]
        if d["init"] == "certified":
            seeds = [s for s in seeds if s["certified_minutes"] is not None]
        cost = f"{d['cpu_seconds']:.0f} s CPU, {d['wall_seconds']:.0f} s wall"
        print(f"\n## {label} {d.get('sets') or ''}: {Path(f).name}, {len(seeds)} runs, {cost}")
        if d["init"] == "certified":
            cm = [s["certified_minutes"] for s in seeds]
            print(f"certified {len(seeds)}/{len(d['seeds'])}, at {np.mean(cm):.1f} ± {np.std(cm, ddof=1):.1f} min")
        w = np.asarray(d["table_visits"])
        has_greedy = all("greedy" in r for s in seeds for r in s["snapshots"])
        print(
            "| min | runs | runs still on the table | agreement (table's visits) | agreement (visited states) |"
            " same as its start | changed in the last 10 min | test proper | training proper |"
        )
        print("|---|---|---|---|---|---|---|---|---|")
        times = sorted({r["minutes"] for s in seeds for r in s["snapshots"]})
        for t in times:
            rs = [r for s in seeds for r in s["snapshots"] if r["minutes"] == t]
            cells = []
            for m in JUDGE_MAPS:
                k, n = sum(r[m][0] for r in rs), sum(r[m][1] for r in rs)
                lo, hi = wilson(k, n)
                cells.append(f"{k}/{n} = {k / n:.2f} ({lo:.2f}–{hi:.2f})")
            aw = np.mean([r["agree_weighted"] for r in rs])
            vis = [r["agree_visited"] for r in rs if not math.isnan(r["agree_visited"])]
            av = f"{np.mean(vis):.3f}" if vis else "–"  # nothing visited yet at the origin
            kept = sum(r["agree_weighted"] == 1.0 for r in rs)
            same = churn = "–"
            if has_greedy:
                same_l, churn_l = [], []
                for sd in seeds:
                    sn = sd["snapshots"]
                    i = next((k for k, r in enumerate(sn) if r["minutes"] == t), None)
                    if i is None:
                        continue
                    g = np.asarray(sn[i]["greedy"])
                    same_l.append(float((w * (g == np.asarray(sn[0]["greedy"]))).sum() / w.sum()))
                    if i > 0:
                        churn_l.append(float((w * (g != np.asarray(sn[i - 1]["greedy"]))).sum() / w.sum()))
                same = f"{np.mean(same_l):.3f}"
                churn = f"{np.mean(churn_l):.3f}" if churn_l else "–"
            print(f"| {t:g} | {len(rs)} | {kept} | {aw:.3f} | {av} | {same} | {churn} | {cells[0]} | {cells[1]} |")
        if a.places:
            places(d, seeds, profile_of(d))
    return 0


_PROFILES: dict = {}


def profile_of(d) -> dict:
    """The good table's profile (its own judged runs, recomputed: cheap, deterministic)."""
    if d["table"] not in _PROFILES:
        probe = build_run(config("ttd", 1.0, 200), 1)
        judge = Judge(probe.cfg, probe.encoder, probe.actions, seeds=d["judge_seeds"])
        prof = table_profile(load_table(d["table"]), judge, probe.cfg.wall_following)
        prof["wander_minority"] = wander_aliasing(probe.encoder, probe.cfg)
        _PROFILES[d["table"]] = prof
    return _PROFILES[d["table"]]


def wander_aliasing(encoder, cfg, steps: int = 20000, seed: int = 5) -> np.ndarray:
    """Per state, the share of the training map's wanderer readings (scripts/som_input_check.py's, today's
    sonar model) whose reinforcement class is not the state's majority class; -1 where none fell."""
    from rlga_ros.core.sonar_dataset import wander_readings

    r = wander_readings(load_map("training"), steps, seed, sim_kwargs={"sonar": cfg.sonar})
    s = encoder.encode_batch(r)
    cls = np.zeros((encoder.n_states, 3))
    np.add.at(cls, (s, reading_class(r, cfg.wall_following)), 1.0)
    tot = cls.sum(axis=1)
    return np.where(tot > 0, 1.0 - cls.max(axis=1) / np.maximum(tot, 1.0), -1.0)


def places(d, seeds, prof) -> None:
    """Which states leave the table first, where the table is in them, how aliased they are, and where
    the final policies fail."""
    visits, minority, cells = prof["visits"], prof["wander_minority"], prof["cells"]
    first: Counter = Counter()
    drifted = 0
    for s in seeds:
        snaps = s["snapshots"]
        base = set(snaps[0]["changed"])
        for r in snaps[1:]:
            new = set(r["changed"]) - base
            if new:
                first.update(new)
                drifted += 1
                break
    used = (visits > 0) & (minority >= 0)
    print(f"runs whose greedy policy left the table: {drifted}/{len(seeds)}")
    if all("first_negative_step" in sd for sd in seeds):
        period = d.get("period", 0.3)  # the control period (s); files from before it was stored: 0.3
        before = after = never = 0
        for sd in seeds:
            sn = sd["snapshots"]
            left = next((r["minutes"] for r in sn[1:] if set(r["changed"]) - set(sn[0]["changed"])), None)
            fn = sd["first_negative_step"]
            if left is None:
                never += 1
            elif fn is not None and fn * period / 60.0 < left:
                after += 1
            else:
                before += 1
        neg = [sd["first_negative_step"] * period / 60 for sd in seeds if sd["first_negative_step"] is not None]
        print(
            f"  left the table after its first negative reinforcement: {after}, before it: {before}, never: {never}; "
            f"first negative at {np.median(neg) if neg else float('nan'):.1f} min (median of {len(neg)} runs)"
        )
    if first:
        st = np.array([x for x in first if minority[x] >= 0])
        w = np.array([first[x] for x in st], dtype=float)
        print(
            "first states to leave: aliasing (share of the wanderer's readings against the state's class) "
            f"{np.average(minority[st], weights=w):.3f}"
            f" vs {np.average(minority[used], weights=visits[used]):.3f} over the table's steps; visits per state "
            f"{np.average(visits[st], weights=w):.0f} vs {visits[used].mean():.0f}"
        )
        cc: Counter = Counter()
        for x, k in first.items():
            c = cells.get(int(x), Counter())
            tot = sum(c.values())
            for cell, n in c.items():
                cc[cell] += k * n / max(1, tot)
        print(
            "  their cells (runs, weighted by the table's time there):",
            ", ".join(f"{c} {v:.1f}" for c, v in cc.most_common(8)),
        )
    last = [s["snapshots"][-1] for s in seeds]
    for m in JUDGE_MAPS:
        fc = Counter(tuple(c) for r in last for c in r["fails"].get(m, []))
        tot = sum(fc.values())
        print(f"failure cells at the end, {m} ({tot}):", ", ".join(f"{c}:{k}" for c, k in fc.most_common(6)))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("run", help="learning started on the table (or the control), snapshots judged")
    sp.add_argument("--algo", choices=("rlga", "ttd"), required=True)
    sp.add_argument("--init", choices=("margin", "learnt", "certified"), required=True)
    sp.add_argument("--margin", type=float, default=0.01, help="--init margin: Q gap below the table's action")
    sp.add_argument("--q-from", default="", help="--init learnt: a --init certified JSON (its q_origin per seed)")
    sp.add_argument("--table", default=str(DEFAULT_TABLE), help="a table_ceiling JSON; its 'best' is the table")
    sp.add_argument("--seeds", default="1..30")
    sp.add_argument("--minutes", type=float, default=120.0, help="robot-minutes of learning from the origin")
    sp.add_argument("--every", type=float, default=10.0, help="robot-minutes between snapshots")
    sp.add_argument("--budget", type=float, default=480.0, help="--init certified: robot-minutes to certify in")
    sp.add_argument(
        "--behaviour-table",
        action="store_true",
        help="--algo ttd: act by the table (ε-random), learn its values, judge their greedy policy",
    )
    sp.add_argument("--set", action="append", default=[], help="a config override key=value (repeatable)")
    sp.add_argument("--judge-seeds", type=int, default=2, help="fresh runs per start and snapshot")
    sp.add_argument("--out", required=True)
    sp = sub.add_parser("summary", help="tables per file: agreement and fresh proper fraction over time")
    sp.add_argument("files", nargs="+")
    sp.add_argument("--places", action="store_true", help="also the most changed states and failure cells")
    sp.add_argument("--compact", action="store_true", help="one row per file (docs/LEARNING.md's table)")
    sp.add_argument("--versus", type=float, default=None, help="MINUTES: Mann–Whitney of each file against the first")
    a = ap.parse_args(argv)
    if a.cmd == "run" and a.init == "learnt" and not a.q_from:
        ap.error("--init learnt needs --q-from (a --init certified JSON)")
    return {"run": cmd_run, "summary": cmd_summary}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
