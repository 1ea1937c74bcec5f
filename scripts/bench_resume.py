#!/usr/bin/env python3
"""Benchmark (not a test) of crash-safe learning: N SIGKILLs at random moments of `rlga learn`, each resumed.

    .venv/bin/python scripts/bench_resume.py --kills 100 --seed 3 [--json runs/bench-resume.json]

A reference run is learnt once, never killed. Then, trial after trial, a fresh `rlga learn` is SIGKILLed at a
moment drawn uniformly from [0, wall time of the reference process] (interpreter start-up included), every
second trial (``--kill-resumes-every``) its resume is SIGKILLed too, and `rlga learn --resume DIR` finishes
the run (when the kill came before the first checkpoint there is nothing to resume and the run starts again).
Counted: kills that hit a live process, final Q-tables bit-identical to the reference's, artefacts that load,
stale temporaries left. One process at a time.

    .venv/bin/python scripts/bench_resume.py --replay-cost 9000 --seed 1

measures what a resume costs instead: learn to command 9000, checkpoint, then rebuild + re-execute + verify.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # before numpy, as rlga_ros does (CPU figures on shared cores)
import numpy as np  # noqa: E402

from rlga_ros.core import artifacts, checkpoint  # noqa: E402


def learn(args, out: Path, resume: bool) -> list[str]:
    if resume and (out / checkpoint.NAME).exists():
        return [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "learn",
            "--resume",
            str(out),
            "--checkpoint-every",
            str(args.checkpoint_every),
            "--no-plot",
        ]
    return [
        sys.executable,
        "-m",
        "rlga_ros.cli",
        "learn",
        "--seed",
        str(args.seed),
        "--budget-minutes",
        str(args.budget_minutes),
        "--checkpoint-every",
        str(args.checkpoint_every),
        "--no-plot",
        "--out",
        str(out),
    ]


def run_and_kill(cmd: list[str], delay: float) -> bool:
    """Start ``cmd``, SIGKILL it after ``delay`` wall seconds; True if it was still running (a real kill)."""
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        p.wait(timeout=delay)
        return False
    except subprocess.TimeoutExpired:
        p.kill()
        p.wait()
        return True


def replay_cost(args) -> int:
    from rlga_ros.core.config import load_learning_config, task_preset
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config(
        [task_preset("wall_following"), "manual"],
        {"algo": "rlga", "convergence.budget_minutes": args.budget_minutes},
    )
    with tempfile.TemporaryDirectory(prefix="bench-resume-") as tmp:
        run = build_run(cfg, args.seed)
        env = run.make_env()
        judge, in_checks = run.session.check, [0.0]

        def timed_check(policy):
            c0 = time.process_time()
            try:
                return judge(policy)
            finally:
                in_checks[0] += time.process_time() - c0

        run.session.check = timed_check
        t, c = time.perf_counter(), time.process_time()
        checkpoint.replay(run, env, args.replay_cost)
        learn_wall, learn_cpu = time.perf_counter() - t, time.process_time() - c
        run.session.check = judge
        ck = checkpoint.Checkpointer(run, tmp, 0, sim=env.sim, commands=args.replay_cost)
        t, c = time.perf_counter(), time.process_time()
        ck.write()
        w_wall, w_cpu = time.perf_counter() - t, time.process_time() - c
        r = checkpoint.resume(tmp)
        print(
            f"seed {args.seed}: learning to command {args.replay_cost} ({run.session.robot_steps} robot steps, "
            f"{run.session.minutes:.1f} robot-min): {learn_wall:.2f} s wall, {learn_cpu:.2f} s CPU "
            f"({in_checks[0]:.2f} s CPU in "
            f"{len(run.session.checks)} convergence checks); checkpoint write "
            f"{w_wall * 1e3:.1f} ms wall, {w_cpu * 1e3:.1f} ms CPU; resume (rebuild + re-execute + verify): "
            f"{r.replay_seconds:.2f} s wall, {r.replay_cpu_seconds:.2f} s CPU = "
            f"{args.replay_cost / max(r.replay_cpu_seconds, 1e-9):.0f} commands per CPU-second"
        )
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--kills", type=int, default=100)
    ap.add_argument("--seed", type=int, default=3, help="run seed (3 converges after 20 robot-minutes)")
    ap.add_argument("--budget-minutes", type=float, default=60.0)
    ap.add_argument("--checkpoint-every", type=int, default=500)
    ap.add_argument("--rng", type=int, default=0, help="seed of the kill moments")
    ap.add_argument(
        "--kill-resumes-every",
        type=int,
        default=2,
        metavar="K",
        help="every K-th run, SIGKILL its resume too (0 = never: one kill and one Q-table per run)",
    )
    ap.add_argument("--json", default=None)
    ap.add_argument(
        "--replay-cost",
        type=int,
        default=None,
        metavar="COMMANDS",
        help="measure the cost of resuming at this command instead of killing",
    )
    args = ap.parse_args(argv)
    if args.replay_cost is not None:
        return replay_cost(args)
    rng = random.Random(args.rng)
    t0, c0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    with tempfile.TemporaryDirectory(prefix="bench-resume-") as tmp:
        work = Path(tmp)
        ref = work / "ref"
        t = time.perf_counter()
        subprocess.run(learn(args, ref, False), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        t_ref = time.perf_counter() - t
        q_ref = artifacts.load(ref).q
        kills = trials = identical = loadable = stale = before_checkpoint = resumed_kills = 0
        killed_runs = killed_identical = 0
        while kills < args.kills:
            d = work / f"t{trials}"
            k0 = kills
            kills += run_and_kill(learn(args, d, False), rng.uniform(0.0, t_ref))
            if (
                args.kill_resumes_every
                and trials % args.kill_resumes_every == args.kill_resumes_every - 1
                and kills < args.kills
            ):
                k = run_and_kill(learn(args, d, True), rng.uniform(0.0, t_ref))
                kills += k
                resumed_kills += k
            killed = kills > k0
            killed_runs += killed
            before_checkpoint += killed and not (d / checkpoint.NAME).exists()
            subprocess.run(learn(args, d, True), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            trials += 1
            try:
                art = artifacts.load(d)
                loadable += 1
                same = bool(np.array_equal(art.q, q_ref))
                identical += same
                killed_identical += same and killed
            except artifacts.ArtifactError as e:
                print(f"trial {trials}: {e}", file=sys.stderr)
            stale += sum(1 for f in d.iterdir() if f.name.endswith(".tmp"))
            print(f"\rtrial {trials}: {kills} kills, {identical}/{trials} bit-identical", end="", flush=True)
    c1 = resource.getrusage(resource.RUSAGE_CHILDREN)
    res = {
        "kills": kills,
        "kills_of_resumed_runs": resumed_kills,
        "killed_runs": killed_runs,
        "killed_runs_identical_q": killed_identical,
        "trials": trials,
        "identical_q": identical,
        "loadable": loadable,
        "stale_temporaries": stale,
        "trials_killed_before_first_checkpoint": before_checkpoint,
        "reference_wall_s": round(t_ref, 2),
        "wall_s": round(time.perf_counter() - t0, 1),
        "cpu_s": round(c1.ru_utime + c1.ru_stime - c0.ru_utime - c0.ru_stime, 1),
        "command": " ".join(["scripts/bench_resume.py", *(argv if argv is not None else sys.argv[1:])]),
    }
    print(
        f"\n{kills} SIGKILLs ({resumed_kills} of them of resumed runs) hit {killed_runs} of {trials} runs "
        f"({trials - killed_runs} had finished before their kill moment); {before_checkpoint} were killed before "
        f"their first checkpoint and started again, the others resumed: {killed_identical}/{killed_runs} killed "
        f"runs and {identical}/{trials} of all ended with the never-killed run's Q-table bit for bit; "
        f"{loadable}/{trials} loadable, {stale} stale temporaries; {res['wall_s']} s wall, {res['cpu_s']} s CPU "
        f"(reference run {t_ref:.1f} s wall)"
    )
    if args.json:
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        Path(args.json).write_text(json.dumps(res, indent=2) + "\n")
    return 0 if identical == trials == loadable and stale == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
