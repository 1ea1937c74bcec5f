"""The ceiling of a state table: direct policy search over state → action tables, judged on fresh noise.

Why: RL-GA's certified tables pass ~0.87 of fresh test-map runs (start 4: 0.80-0.83), and issue 8 asks
>= 0.90 from every start. Either some table over these SOM states does that (then the learner is the
limit) or none does (then the states are). This script searches the tables directly with the compiled
judge, no learning: a (1+lambda) hill climber started from the best saved RL-GA tables or a table
distilled from the reactive controller, its moves single- and multi-gene changes on the states the
parent visits (mostly those just before one of its failures), its objective the number of proper
10-minute runs over every start of the test AND the training map (the learner may use both).

Noise: every generation draws fresh seeds (``SeedSequence([SEARCH_TAG, salt, generation, phase])``,
32-bit), parent and children meet the same seeds (common random numbers), and a child that beats its
parent is confirmed on a second fresh set before it replaces it. Final judging (``judge``) uses
core/assessment's seeds (bit 63 set), so no search run repeats a judged noise stream.

    T=runs/table_ceiling
    .venv/bin/python scripts/table_ceiling.py search --from best-rlga --budget-msteps 150 --out $T/base.json
    .venv/bin/python scripts/table_ceiling.py search --from distilled --budget-msteps 60 --out $T/distilled.json
    .venv/bin/python scripts/table_ceiling.py search --from best-rlga --encoder finer \
        --budget-msteps 150 --out $T/finer.json
    .venv/bin/python scripts/table_ceiling.py judge $T/{base,distilled,finer}.json --seeds 30 \
        --reactive-seeds 30 --pymunk-seeds 10 --out $T/judged.json

Results and the oracle search (``--maps training,test,eval``): docs/LEARNING.md, "The ceiling of a state table".
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import glob  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from dataclasses import dataclass, field  # noqa: E402
from pathlib import Path  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

import rlga_ros  # noqa: E402,F401  (the package; OPENBLAS_NUM_THREADS is set above, before numpy)
from rlga_ros.core.actions import ActionSet  # noqa: E402
from rlga_ros.core.assessment import assess, expand_maps, reactive_config  # noqa: E402
from rlga_ros.core.compiled import CompiledJudge  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402

#: first word of every search seed's entropy; search seeds are 32-bit, assessment seeds have bit 63 set
SEARCH_TAG = 0x7AB1E5
SEARCH_MAPS = ("test", "training")
#: the saved RL-GA tables the search may start from (rows of `rlga compare --variant long480` and of
#: `rlga experiment table1`), relative to the checkout; --rows overrides
RLGA_ROWS = ("runs/compare-long480/long480-seed*.json", "runs/experiments/runs/rlga-manual-seed*.json")


# ------------------------------------------------------------------------------------------------
# The bench: one compiled judge per (map, start)
# ------------------------------------------------------------------------------------------------
@dataclass
class Bench:
    """Every (map, start) a candidate is run from, with the compiled judge of its map."""

    entries: list  # (map name, start index, pose, CompiledJudge)
    steps: int = 2000
    window: int = 30  # states this many steps before a failure are its mutation targets

    @classmethod
    def build(cls, maps, encoder, cfg, actions, starts=None, steps: int = 2000) -> "Bench":
        entries = []
        for m in maps:
            w = load_map(m)
            judge = CompiledJudge(w, encoder, make_task(cfg.task, w, cfg), actions, cfg.robot, cfg.sonar)
            for i in starts if starts is not None else range(len(w.starts)):
                entries.append((w.name, i, w.starts[i], judge))
        return cls(entries, steps)


@dataclass
class Outcome:
    """A candidate's runs on one seed set: failures, proper steps, and (recorded) what to mutate."""

    fails: int = 0
    proper_steps: int = 0
    steps: int = 0  # robot steps simulated (the budget's unit)
    runs: int = 0
    aborted: bool = False
    per_entry: list = field(default_factory=list)  # proper runs per bench entry
    windows: list = field(default_factory=list)  # arrays of states before each failure
    visited: np.ndarray | None = None

    def beats(self, other: "Outcome") -> bool:
        """Fewer failures, or as many and strictly more proper steps (a failing run lasted longer)."""
        if self.aborted:
            return False
        return self.fails < other.fails or (self.fails == other.fails and self.proper_steps > other.proper_steps)


def seed_set(salt: int, generation: int, phase: int, n_entries: int, rounds: int) -> np.ndarray:
    """(rounds, n_entries) fresh 32-bit noise seeds of one generation's comparison."""
    ss = np.random.SeedSequence([SEARCH_TAG, salt, generation, phase])
    return ss.generate_state(rounds * n_entries).reshape(rounds, n_entries).astype(np.int64)


def evaluate(table, bench: Bench, seeds: np.ndarray, max_fails: int | None = None, record: bool = False) -> Outcome:
    """Run ``table`` from every bench entry once per row of ``seeds``; stop when failures exceed
    ``max_fails`` (such a candidate cannot win). ``record``: keep visited states and failure windows."""
    out = Outcome(per_entry=[0] * len(bench.entries))
    seen = []
    for row in seeds:
        for e, (_, _, pose, judge) in enumerate(bench.entries):
            r = judge.run(table, pose, int(row[e]), bench.steps, record=record)
            out.steps += r.steps
            out.runs += 1
            out.proper_steps += r.proper_steps
            if record:
                seen.append(r.states)
            if r.failed:
                out.fails += 1
                if record:
                    lo = max(0, r.proper_steps - bench.window)
                    out.windows.append(np.unique(r.states[lo : r.steps + 1]))
                if max_fails is not None and out.fails > max_fails:
                    out.aborted = True
                    return out
            else:
                out.per_entry[e] += 1
    if record:
        out.visited = np.unique(np.concatenate(seen))
    return out


def mutate(table: np.ndarray, parent: Outcome, rng: np.random.Generator, n_actions: int, p_target: float = 0.8):
    """A child: 1-4 genes changed to another action, on states just before one of the parent's
    failures (probability ``p_target``, all genes from the same failure: a coherent fix) or anywhere
    the parent went. Returns (child, changed states)."""
    k = int(rng.choice([1, 2, 3, 4], p=[0.5, 0.25, 0.15, 0.1]))
    if parent.windows and rng.random() < p_target:
        pool = parent.windows[int(rng.integers(len(parent.windows)))]
    else:
        pool = parent.visited if parent.visited is not None and len(parent.visited) else np.arange(len(table))
    genes = rng.choice(pool, size=min(k, len(pool)), replace=False)
    child = table.copy()
    for s in genes:
        child[s] = (child[s] + 1 + int(rng.integers(n_actions - 1))) % n_actions
    return child, [int(s) for s in genes]


@dataclass
class SearchResult:
    best: np.ndarray
    start: np.ndarray
    generations: int
    steps: int
    accepted: int
    history: list  # per generation: [gen, msteps used, parent id, parent proper runs, runs, accepted]
    parents: list  # per parent id: [generations it stood, proper runs, runs] on fresh seeds as a parent
    selection: list  # [parent id, proper runs, runs] of the final selection among parents
    cpu_seconds: float
    wall_seconds: float


def search(
    table0,
    bench: Bench,
    *,
    budget_steps: int,
    lam: int = 8,
    rounds: int = 3,
    select_rounds: int = 8,
    select_last: int = 20,
    seed: int = 0,
    salt: int = 1,
    n_actions: int = 5,
    log=None,
) -> SearchResult:
    """(1+lambda) with common random numbers, confirmed acceptance, a budget of robot steps; then a
    selection: the start, the last ``select_last`` parents and every 10th earlier one, all on one fresh
    seed set of ``select_rounds`` runs per start (its steps counted in the budget's report, not in
    ``budget_steps``); the best of them is ``best``."""
    rng = np.random.default_rng(seed)
    parent = np.asarray(table0, dtype=np.int64).copy()
    t0, c0 = time.perf_counter(), time.process_time()
    used = gen = accepted = pid = 0
    history, parents, tables = [], [[0, 0, 0]], [parent.copy()]
    n_e = len(bench.entries)
    while used < budget_steps:
        seeds = seed_set(salt, gen, 0, n_e, rounds)
        par = evaluate(parent, bench, seeds, record=True)
        used += par.steps
        parents[pid][0] += 1
        parents[pid][1] += par.runs - par.fails
        parents[pid][2] += par.runs
        took = False
        if par.fails:
            best = None
            for _ in range(lam):
                child, _genes = mutate(parent, par, rng, n_actions)
                o = evaluate(child, bench, seeds, max_fails=par.fails)
                used += o.steps
                if o.beats(par) and (best is None or o.beats(best[1])):
                    best = (child, o)
            if best is not None:  # confirm on a second fresh seed set
                seeds2 = seed_set(salt, gen, 1, n_e, rounds)
                pc = evaluate(parent, bench, seeds2)
                cc = evaluate(best[0], bench, seeds2, max_fails=pc.fails)
                used += pc.steps + cc.steps
                if not cc.aborted and cc.fails <= pc.fails:
                    parent, took = best[0], True
                    accepted += 1
                    pid += 1
                    parents.append([0, 0, 0])
                    tables.append(parent.copy())
        history.append([gen, round(used / 1e6, 3), pid - int(took), par.runs - par.fails, par.runs, took])
        if log is not None and (gen % 20 == 0 or took):
            log(
                f"gen {gen:5d}  {used / 1e6:8.2f} Msteps  parent {pid - int(took)}: {par.runs - par.fails}/{par.runs}"
                f"{'  -> accepted child ' + str(pid) if took else ''}"
            )
        gen += 1
    ids = sorted({0, *range(0, len(tables), 10), *range(max(0, len(tables) - select_last), len(tables))})
    seeds = seed_set(salt, 0, 4, n_e, select_rounds)
    selection = []
    for i in ids:
        o = evaluate(tables[i], bench, seeds)
        used += o.steps
        selection.append([i, o.runs - o.fails, o.runs])
    best_id = max(selection, key=lambda r: (r[1], r[0]))[0]
    if log is not None:
        log("selection (parent id, proper, runs): " + ", ".join(f"{i}:{k}/{n}" for i, k, n in selection))
    return SearchResult(
        tables[best_id],
        np.asarray(table0),
        gen,
        used,
        accepted,
        history,
        parents,
        selection,
        time.process_time() - c0,
        time.perf_counter() - t0,
    )


# ------------------------------------------------------------------------------------------------
# Starting tables and encoders
# ------------------------------------------------------------------------------------------------
def rlga_rows(patterns=RLGA_ROWS) -> list[tuple[str, np.ndarray]]:
    out = []
    for pattern in patterns:
        for f in sorted(glob.glob(pattern if Path(pattern).is_absolute() else str(ROOT / pattern))):
            d = json.loads(Path(f).read_text())
            if d.get("algo") == "rlga" and "policy" in d:
                out.append(
                    (
                        f"{d.get('label', '?')} seed {d['seed']}{' (converged)' if d.get('converged') else ''}",
                        np.asarray(d["policy"], dtype=np.int64),
                    )
                )
    return out


def screen(cands, bench: Bench, rounds: int, salt: int) -> list[tuple[str, np.ndarray, int, int]]:
    """Every candidate on one fresh seed set (the same for all): (name, table, proper runs, runs), best first."""
    seeds = seed_set(salt, 0, 2, len(bench.entries), rounds)
    rows = []
    for name, t in cands:
        o = evaluate(t, bench, seeds)
        rows.append((name, t, o.runs - o.fails, o.runs))
    return sorted(rows, key=lambda r: -r[2])


def distilled_table(encoder, cfg, actions, maps=SEARCH_MAPS, seeds: int = 3) -> np.ndarray:
    """The reactive controller's mean wanted speed per SOM state (scripts/state_policy_ceiling.py's
    'mean' table), collected on ``maps`` with noise of its own (pymunk: the controller is a callable)."""
    sys.path.insert(0, str(ROOT / "scripts"))
    from state_policy_ceiling import COLLECT_SALT, Agent, distil

    from rlga_ros.core.reactive import ReactiveParams

    rec = Agent(actions, ReactiveParams(), encoder.n_states, "none")
    assess(rec, list(maps), encoder=encoder, cfg=cfg, actions=actions, seeds=seeds, salt=COLLECT_SALT + 100)
    return distil(rec, np.asarray(actions.angular_speeds, dtype=np.float64), "mean")


FINER = {
    # name: EncoderConfig changes against the shipped wall-following preset
    "finer": dict(first_shape=(8, 8), n_states=600),
}


def encoder_path(name: str) -> Path:
    """Where a finer encoder is kept (trained on first use; the training is deterministic)."""
    return ROOT / "runs" / "table_ceiling" / f"{name}.npz"


def finer_encoder(name: str, path: Path | None = None) -> StateEncoder:
    """Train (or load) a finer encoder: the shipped preset's inputs, bigger maps; core/som.py's training
    on the same wanderer readings as `rlga train-som` (30,000 steps, seed 0)."""
    path = path or encoder_path(name)
    if path.exists():
        return StateEncoder.load(path)
    from rlga_ros.core.som import train_encoder
    from rlga_ros.core.sonar_dataset import ENCODER_PRESETS, TRAINING_MAPS, task_readings

    data = task_readings("wall_following", load_map(TRAINING_MAPS["wall_following"]), 30000, 0)
    enc = train_encoder(data, dataclasses.replace(ENCODER_PRESETS["wall_following"], **FINER[name]))
    path.parent.mkdir(parents=True, exist_ok=True)
    enc.save(path)
    return enc


def lift(table, bench_old: Bench, new_encoder: StateEncoder, salt: int, rounds: int = 3) -> tuple[np.ndarray, dict]:
    """``table`` (over the old encoder's states) carried onto ``new_encoder``: drive with it, encode
    every reading with both encoders, give each new state the action its readings' old states take most
    often (unvisited: the table's most frequent action)."""
    seeds = seed_set(salt, 0, 3, len(bench_old.entries), rounds)
    n_new = new_encoder.n_states
    n_act = int(np.max(table)) + 1
    counts = np.zeros((n_new, max(n_act, 5)), dtype=np.int64)
    readings = 0
    for row in seeds:
        for e, (_, _, pose, judge) in enumerate(bench_old.entries):
            r = judge.run(table, pose, int(row[e]), bench_old.steps, record=True)
            new = new_encoder.encode_batch(np.asarray(r.ranges, dtype=np.float64))
            np.add.at(counts, (new, table[r.states]), 1)
            readings += len(new)
    out = counts.argmax(axis=1)
    seen = counts.sum(axis=1) > 0
    out[~seen] = int(np.bincount(table, minlength=5).argmax())
    agree = float(counts.max(axis=1).sum() / max(1, counts.sum()))
    return out.astype(np.int64), {"readings": readings, "new_states_visited": int(seen.sum()), "agreement": agree}


# ------------------------------------------------------------------------------------------------
# Commands
# ------------------------------------------------------------------------------------------------
def setup(encoder_name: str):
    cfg = reactive_config()  # the wall-following preset, manual parameters, today's sonar model
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    base = StateEncoder.load(resolve_som(cfg.som))
    enc = base if encoder_name == "base" else finer_encoder(encoder_name)
    return cfg, actions, base, enc


def cmd_search(a) -> int:
    out = Path(a.out)
    cfg, actions, base, enc = setup(a.encoder)
    maps = expand_maps(a.maps)
    bench_base = Bench.build(maps, base, cfg, actions)
    bench = bench_base if a.encoder == "base" else Bench.build(maps, enc, cfg, actions)
    c0, t0 = time.process_time(), time.perf_counter()
    info: dict = {
        "command": "scripts/table_ceiling.py " + " ".join(sys.argv[1:]),
        "encoder": a.encoder,
        "n_states": enc.n_states,
        "budget_steps": int(a.budget_msteps * 1e6),
        "lambda": a.lam,
        "rounds": a.rounds,
        "salt": a.salt,
        "maps": maps,
    }
    if a.start == "best-rlga":
        cands = rlga_rows(a.rows.split(",") if a.rows else RLGA_ROWS)
        if not cands:
            print(f"--rows: no saved RL-GA row matches {a.rows or ','.join(RLGA_ROWS)}", file=sys.stderr)
            return 2
        rows = screen(cands, bench_base, a.rounds, a.salt)
        info["screen"] = [[n, k, m] for n, _, k, m in rows]
        for n, _, k, m in rows[:6]:
            print(f"screen: {n:40s} {k}/{m}")
        name, table0 = rows[0][0], rows[0][1]
    elif a.start == "distilled":
        name, table0 = "reactive distilled (mean speed, test+training)", distilled_table(base, cfg, actions)
    else:
        d = json.loads(Path(a.start).read_text())
        name, table0 = f"best of {a.start}", np.asarray(d["best"], dtype=np.int64)
    info["start"] = name
    info["start_table_base"] = [int(x) for x in table0]
    if a.encoder != "base":
        table0, info["lift"] = lift(table0, bench_base, enc, a.salt)
        print(f"lifted onto {a.encoder} ({enc.n_states} states): {info['lift']}")
    print(f"search from {name}: budget {a.budget_msteps} M robot steps, lambda {a.lam}, {a.rounds} runs per start")
    res = search(
        table0,
        bench,
        budget_steps=int(a.budget_msteps * 1e6),
        lam=a.lam,
        rounds=a.rounds,
        seed=a.seed,
        salt=a.salt,
        log=lambda s: print(s, flush=True),
    )
    info.update(
        start_table=[int(x) for x in res.start],
        best=[int(x) for x in res.best],
        generations=res.generations,
        steps=res.steps,
        accepted=res.accepted,
        history=res.history,
        parents=res.parents,
        selection=res.selection,
        genes_changed=int((res.best != res.start).sum()),
        cpu_seconds=time.process_time() - c0,
        wall_seconds=time.perf_counter() - t0,
    )
    sel = max(res.selection, key=lambda r: (r[1], r[0]))
    print(
        f"{res.generations} generations, {res.steps / 1e6:.1f} M steps, {res.accepted} accepted, "
        f"{info['genes_changed']} genes changed; selected parent {sel[0]}: {sel[1]}/{sel[2]} on selection seeds "
        f"(start: {res.selection[0][1]}/{res.selection[0][2]}); "
        f"{info['cpu_seconds']:.0f} s CPU, {info['wall_seconds']:.0f} s wall"
    )
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(info) + "\n")
    return 0


def cmd_judge(a) -> int:
    """Judge the searches' start and best tables, the best RL-GA table and the reactive controller on
    assessment seeds: per start of test and training (``--seeds`` each), every eval map."""
    cfg, actions, base, _ = setup("base")
    maps = expand_maps(a.maps)
    c0, t0 = time.process_time(), time.perf_counter()
    result: dict = {"command": "scripts/table_ceiling.py " + " ".join(sys.argv[1:]), "seeds": a.seeds, "rows": []}
    cands = []
    for f in a.searches:
        d = json.loads(Path(f).read_text())
        enc = base if d["encoder"] == "base" else finer_encoder(d["encoder"])
        tag = Path(f).stem
        cands.append((f"{tag}: start ({d['start']}, {d['encoder']})", np.asarray(d["start_table"]), enc))
        on = "+".join(d.get("maps", SEARCH_MAPS))
        cands.append(
            (f"{tag}: searched on {on} ({d['encoder']}, {d['steps'] / 1e6:.0f} M steps)", np.asarray(d["best"]), enc)
        )
    for label, table, enc in cands:
        j = assess(
            table,
            maps,
            encoder=enc,
            cfg=cfg,
            actions=actions,
            seeds=a.seeds,
            salt=a.salt,
            label=label,
            rollouts="compiled",
        )
        print(j.table(), flush=True)
        result["rows"].append({"label": label, **j.to_dict(), "runs": None})
        if a.pymunk_seeds and "searched" in label:  # the reference simulator: not an artefact of the kernels
            j = assess(
                table,
                SEARCH_MAPS,
                encoder=enc,
                cfg=cfg,
                actions=actions,
                seeds=a.pymunk_seeds,
                salt=a.salt,
                label=label + " [pymunk]",
                rollouts="pymunk",
            )
            print(j.table(), flush=True)
            result["rows"].append({"label": label + " [pymunk]", **j.to_dict(), "runs": None})
    if a.reactive_seeds:
        from rlga_ros.core.assessment import assess_reactive

        j = assess_reactive(maps, cfg=cfg, seeds=a.reactive_seeds, salt=a.salt)
        print(j.table(), flush=True)
        result["rows"].append({"label": "reactive wall follower", **j.to_dict(), "runs": None})
    result["cpu_seconds"], result["wall_seconds"] = time.process_time() - c0, time.perf_counter() - t0
    print(f"judging: {result['cpu_seconds']:.0f} s CPU, {result['wall_seconds']:.0f} s wall")
    Path(a.out).write_text(json.dumps(result, indent=1) + "\n")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    sp = sub.add_parser("search", help="one (1+lambda) search, written to --out")
    sp.add_argument(
        "--from",
        dest="start",
        default="best-rlga",
        help="best-rlga (the saved RL-GA table that screens best), distilled, or a search JSON (its best)",
    )
    sp.add_argument(
        "--rows", default="", help="comma list of globs of RL-GA row JSONs (default: " + ",".join(RLGA_ROWS) + ")"
    )
    sp.add_argument("--encoder", default="base", choices=("base", *FINER), help="states the table is over")
    sp.add_argument(
        "--maps",
        default=",".join(SEARCH_MAPS),
        help="maps whose every start the objective counts (eval maps only as a labelled oracle)",
    )
    sp.add_argument("--budget-msteps", type=float, default=120.0, help="robot steps the search may simulate [M]")
    sp.add_argument("--lam", type=int, default=8, help="children per generation")
    sp.add_argument("--rounds", type=int, default=3, help="fresh runs per start and comparison")
    sp.add_argument("--seed", type=int, default=0, help="seed of the mutations")
    sp.add_argument("--salt", type=int, default=1, help="independent set of search noise seeds")
    sp.add_argument("--out", required=True)
    sp = sub.add_parser("judge", help="fresh-seed judging of search results beside the reactive controller")
    sp.add_argument("searches", nargs="+", help="search JSON files")
    sp.add_argument("--maps", default="test,training,eval")
    sp.add_argument("--seeds", type=int, default=30, help="fresh runs per start (assessment seeds)")
    sp.add_argument(
        "--reactive-seeds", type=int, default=10, help="the same for the reactive controller (pymunk); 0 = skip"
    )
    sp.add_argument(
        "--pymunk-seeds",
        type=int,
        default=0,
        help="also judge each searched table on the pymunk reference, test + training, this many per start",
    )
    sp.add_argument("--salt", type=int, default=0, help="assessment salt (0 = rlga evaluate's seeds)")
    sp.add_argument("--out", required=True)
    a = ap.parse_args(argv)
    return {"search": cmd_search, "judge": cmd_judge}[a.cmd](a)


if __name__ == "__main__":
    sys.exit(main())
