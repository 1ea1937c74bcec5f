"""The runs cache: one learning run per (strategy, seed) job, its row saved as ``OUT/runs/<label>-seed<N>.json``
beside the job that produced it and reused while the job (and the files it reads) is unchanged."""

from __future__ import annotations

import json
import time
from concurrent.futures import as_completed
from pathlib import Path

import numpy as np

WINDOW_MIN = 4.7  # paper Fig. 7
CHI_SEED = 7_777  # simulator seed of the greedy runs that estimate χ (the same for every policy)
#: the paper's algorithms have no experience replay; the product's RL-GA default has (docs/LEARNING.md,
#: "Experience replay"): its row sits beside the paper's, learnt from the same seeds
PAPER = {"replay.buffer_steps": 0}
STRATEGIES = {  # label: (algo, parameter file in config/params, settings under the command's --set) — Table I's rows
    "ttd-manual": ("ttd", "manual", PAPER),
    "ttd-optimised": ("ttd", "optimised", PAPER),
    "rlga-manual": ("rlga", "manual", PAPER),
    "rlga-optimised": ("rlga", "optimised", PAPER),
    "rlga-manual-replay": ("rlga", "manual", {}),  # rlga learn's default
}
ROW_FORMAT = 3  # bump when run_job's row gains fields: cached rows of older formats are learnt again


def greedy_chain_chi(policy: np.ndarray, world, encoder, task, actions, cfg, steps: int, seed: int = CHI_SEED):
    """χ of the greedy policy's own chain: P estimated (core.markov.TransitionModel) from one ``steps``-step
    run of ``policy`` in ``world`` from its first start pose, not stopped when control fails."""
    from ..core.env import ControlEnv
    from ..core.evaluation import run_policy
    from ..core.markov import TransitionModel
    from ..core.simulator import Simulator

    sim = Simulator(world, cfg.robot, cfg.sonar, seed=seed)
    res = run_policy(
        policy,
        ControlEnv(sim, encoder, task, actions),
        task,
        steps,
        world.starts[0],
        np.random.default_rng(seed),
        record=True,
        stop_on_failure=False,
    )
    tm = TransitionModel(encoder.n_states)
    tm.add_sequence(res.states)
    return tm.steady_vector(), res


def greedy_chain_chi_compiled(policy: np.ndarray, world, encoder, task, actions, cfg, steps: int, seed: int = CHI_SEED):
    """:func:`greedy_chain_chi` in the judge's kernels (runs learnt with ``learning.backend: compiled``): the
    same run not stopped at a failure (the kernel's failure limit above the run's length), its proper steps
    and negatives counted from the recorded reinforcements as :func:`run_policy` counts them."""
    from types import SimpleNamespace

    from ..core.compiled import CompiledJudge
    from ..core.kernel_layout import I_LIMIT
    from ..core.markov import TransitionModel

    judge = CompiledJudge(world, encoder, task, actions, cfg.robot, cfg.sonar)
    judge.ip = judge.ip.copy()
    judge.ip[I_LIMIT] = steps + 1
    ro = judge.run(policy, world.starts[0], seed, steps, record=True)
    neg = ro.rewards[1:] < 0
    proper, run_ = steps, 0
    for k, bad in enumerate(neg):
        run_ = run_ + 1 if bad else 0
        if run_ >= task.failure_negatives:
            proper = k + 1 - task.failure_negatives
            break
    tm = TransitionModel(encoder.n_states)
    tm.add_sequence(ro.states)
    return tm.steady_vector(), SimpleNamespace(proper_steps=proper, negatives=int(neg.sum()), states=ro.states)


def run_job(spec: dict) -> dict:
    """Learn one run of ``spec`` and return its row (JSON-serialisable)."""
    from ..core.config import task_preset
    from ..core.session import negatives_per_window
    from ..seeds import execute

    params = [str(task_preset(spec["task"])), *spec["params"]]
    sets = dict(spec["sets"], **{"convergence.budget_minutes": spec["budget"]})
    row, run = execute((spec["algo"], spec["seed"], params, sets, spec["rejudge"]))
    policy = run.learner.greedy()
    row.update(
        label=spec["label"],
        task=spec["task"],
        spec=spec,
        policy=[int(a) for a in policy],
        negatives_per_window=[
            int(c) for c in negatives_per_window(run.session.negative_flags, run.session.period, WINDOW_MIN)
        ],
    )
    # χ of the chain the learner estimated while learning (training map), the other reading of "the
    # steady vector of a solution"; stability reports a radius for both
    row["chi_learning"] = [float(x) for x in run.learner.steady_vector()]
    if spec["chi_steps"]:
        chain = greedy_chain_chi_compiled if run.compiled else greedy_chain_chi
        chi, res = chain(policy, run.test_world, run.encoder, run.check.task, run.actions, run.cfg, spec["chi_steps"])
        row.update(chi=[float(x) for x in chi], chi_run_proper_steps=res.proper_steps, chi_run_negatives=res.negatives)
    return row


def config_fingerprint(task: str, params: str, sets: dict | None = None) -> str:
    """Digest of what a run reads besides its spec: the task preset, the parameter file, the encoder the
    preset (or ``sets``) names and the whole resolved configuration, so cached runs are not reused after
    any of them changed — a new default too (``convergence.rollouts`` became ``compiled``: rows learnt
    with the pymunk judge must not stand in for it)."""
    import dataclasses
    import hashlib

    import yaml

    from ..core import config as config_module
    from ..core.config import resolve_params, task_preset
    from ..core.learning import resolve_som

    preset = task_preset(task)
    h = hashlib.sha256(preset.read_bytes())
    h.update(resolve_params(params).read_bytes())
    resolved = config_module.load_task_config(task, [params], dict(sets or {}))
    h.update(json.dumps(dataclasses.asdict(resolved), sort_keys=True, default=str).encode())
    som = (sets or {}).get("som") or (yaml.safe_load(preset.read_text()) or {}).get("som", "wall_following")
    som_path = resolve_som(str(som))
    if som_path.is_file():
        h.update(som_path.read_bytes())
    return h.hexdigest()[:16]


def make_specs(
    labels: list[str],
    seeds: list[int],
    budget: float,
    rejudge: int,
    chi_steps: int,
    sets: dict | None = None,
    task: str = "wall_following",
) -> list[dict]:
    out = []
    for label in labels:
        algo, params, own = STRATEGIES[label.removeprefix("door-")]
        run_sets = {**own, **(sets or {})}
        fingerprint = config_fingerprint(task, params, run_sets)
        for s in seeds:
            out.append(
                {
                    "label": label,
                    "algo": algo,
                    "params": [params],
                    "task": task,
                    "seed": s,
                    "budget": float(budget),
                    "rejudge": rejudge,
                    "chi_steps": chi_steps,
                    "sets": run_sets,
                    "config": fingerprint,
                    "row_format": ROW_FORMAT,
                }
            )
    return out


def run_specs(
    specs: list[dict], out: Path, jobs: int, log=print, backend: str = "local", address: str | None = None
) -> tuple[list[dict], dict]:
    """Rows for ``specs`` (cached ones from ``out/runs``, the rest learnt on ``backend``: a process pool
    of ``jobs`` or Ray, :mod:`rlga_ros.backends`), sorted by (label, seed); and timing (wall seconds, how
    many were learnt)."""
    from ..backends import make_backend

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
            log(
                f"{len(todo)} runs to learn ({len(specs) - len(todo)} cached in {rdir}/), backend {backend}, "
                f"{ex.workers} workers",
                flush=True,
            )
            futs = [ex.submit(run_job, sp) for sp in todo]
            for k, fu in enumerate(as_completed(futs), 1):
                r = fu.result()
                (rdir / f"{r['label']}-seed{r['seed']}.json").write_text(json.dumps(r, indent=1) + "\n")
                rows.append(r)
                verdict = f"converged in {r['minutes']:.1f} min" if r["converged"] else "not converged"
                log(
                    f"[{k}/{len(todo)}] {r['label']} seed {r['seed']}: {verdict}, re-judged proper "
                    f"{r['rejudged_proper']}/{r['rejudged']} ({r['wall_seconds']:.0f} s, "
                    f"{time.perf_counter() - t0:.0f} s elapsed)",
                    flush=True,
                )
    rows.sort(key=lambda r: (list(STRATEGIES).index(r["label"].removeprefix("door-")), r["seed"]))
    return rows, {"wall_seconds": time.perf_counter() - t0, "learnt": len(todo), "cached": len(specs) - len(todo)}
