"""``rlga demo``: the README's main job — learn wall following through the ROS node graph.

By default the learning runs as ``rlga launch learn --mode lockstep`` (``sim`` + ``encoder`` +
``learner``, three processes over DDS on this machine), with the options of ``rlga learn`` (task,
algorithm, ``--params``, ``--set``, ``--seed``, ``--budget-minutes``) turned into one ROS parameter
file, ``<out>/ros_params.yaml``. The node logs are filtered: the launcher's lines, the learner's
progress lines (robot-minutes, phase, negatives, last check; every 2 s) and anything that looks like a
warning or an error; ``--verbose`` shows every line; when a node fails, the last hidden lines of every
node are printed. Afterwards the learner's artefacts (``policy.npz``, ``meta.json``, ``som.npz``,
``metrics.json``) get ``negatives.csv`` and ``trajectory_test.png`` (the learnt greedy policy judged in
the test map as the learner's convergence check judges it).

``rlga demo --headless`` runs the same learning in-process on the core instead (``rlga learn``).
Exit codes as ``rlga learn`` (:mod:`rlga_ros.core.exit_codes`): 0 converged, 3 not converged within
the budget, 130 interrupted, 2 bad input (a node refused its parameters), 1 when a node failed.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import shlex
import sys
import time
import typing
from pathlib import Path

import yaml

from .core import exit_codes as ec
from .core.contract import READY_PREFIX

ALERT = re.compile(r"\[(WARN|ERROR|FATAL)\]|Traceback|\berror:|\bERROR\b|\bWARNING\b")
_ROS_LOG = re.compile(r"^\[(DEBUG|INFO)\] ")


def show_line(name: str, rest: str) -> bool:
    """The default filter of the node output: launcher lines, warnings/errors, the learner's own lines
    (progress, verdict, saves) but not its ROS INFO log or the readiness line."""
    if name == "launch" or ALERT.search(rest):
        return True
    return name == "learner" and not _ROS_LOG.match(rest) and not rest.startswith(READY_PREFIX)


def _typed(obj) -> dict:
    """A (nested) core config dataclass as plain YAML values typed like its fields (float fields stay
    floats even when given as ``1``: ROS parameters are strictly typed)."""
    hints = typing.get_type_hints(type(obj))
    out = {}
    for f in dataclasses.fields(obj):
        v = getattr(obj, f.name)
        tp = hints[f.name]
        if dataclasses.is_dataclass(v):
            out[f.name] = _typed(v)
        elif typing.get_origin(tp) is tuple:
            (et, *_) = typing.get_args(tp)
            out[f.name] = [float(x) if et is float else x for x in v]
        elif tp is float:
            out[f.name] = float(v)
        else:
            out[f.name] = v
    return out


def write_ros_params(cfg, path: Path) -> Path:
    """The LearningConfig as a ROS parameter file for every node (``/**``; the sim and the encoder
    read ``train_map`` via the launcher and ``som``, the learner everything)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(
        "# written by `rlga demo`: the learning configuration as ROS parameters\n"
        + yaml.safe_dump({"/**": {"ros__parameters": _typed(cfg)}}, sort_keys=False)
    )
    return path


def execute_hint(out: Path) -> str:
    return f"rlga launch execute --policy {shlex.quote(str(out))} --map test --mode realtime"


def main(args) -> int:
    """``rlga demo``: learning through the node graph, or ``--headless`` in-process (``rlga learn``)."""
    from .commands.learn import learning_config
    from .commands.learn import main as learn

    if args.headless:
        code = learn(args, default_out="runs/demo")
        if code in (ec.OK, ec.NOT_CONVERGED):
            print(
                f"run the policy with the executor in the test map (Ctrl-C to stop):\n  "
                f"{execute_hint(Path(args.out or 'runs/demo'))}"
            )
        return code
    return run_graph(args, learning_config(args), Path(args.out or "runs/demo"))


def run_graph(args, cfg, out: Path) -> int:
    from . import launcher
    from .core.policy import SavedPolicy
    from .core.session import write_negatives_csv
    from .plotting import plot_eval_run, plot_run_curve

    t0 = time.monotonic()
    params = write_ros_params(cfg, out / "ros_params.yaml")
    largv = ["learn", "--mode", "lockstep", "--seed", str(args.seed), "--params-file", str(params), "--out", str(out)]
    if args.domain_id is not None:
        largv += ["--domain-id", str(args.domain_id)]
    lp = argparse.ArgumentParser(prog="rlga launch")
    launcher.add_arguments(lp)
    largs = lp.parse_args(largv)
    print(
        f"learning {cfg.task} with {cfg.algo} (seed {args.seed}) through the node graph (sim, encoder, "
        f"learner over DDS, lock-step) in map {cfg.train_map!r}; convergence: {cfg.convergence.steps} "
        f"proper steps in {cfg.convergence.test_map!r}, budget {cfg.convergence.budget_minutes:g} "
        f"robot-minutes",
        flush=True,
    )
    print(f"  = rlga launch {shlex.join(largv)}", flush=True)
    stream = sys.stdout if args.verbose else launcher.FilteredOutput(show_line, sys.stdout)
    code = launcher.run(largs, out=stream)
    wall = time.monotonic() - t0
    if code == ec.INTERRUPTED:
        print(f"interrupted after {wall:.1f} s wall; the learner saved what it had learnt in {out}/")
        return ec.INTERRUPTED
    if code not in (ec.OK, ec.NOT_CONVERGED):
        if isinstance(stream, launcher.FilteredOutput):
            stream.dump_hidden("a node failed; the last hidden output of each node:")
        print(f"rlga demo: the node graph failed (launcher exit {code}); see the lines above", file=sys.stderr)
        return ec.USAGE if code == ec.USAGE else ec.FAILURE

    metrics = json.loads((out / "metrics.json").read_text())
    ps = SavedPolicy.load(out)
    write_negatives_csv(ps.art.arrays["negative_flags"], cfg.robot.control_period, out / "negatives.csv")
    files = ["policy.npz", "meta.json", "som.npz", "metrics.json", "negatives.csv", "ros_params.yaml"]
    if not args.no_plot:
        world, ev = ps.convergence_check(record=True)
        plot_eval_run(out, world, ev, title=f"{cfg.algo} seed {args.seed} (node graph): greedy policy in {world.name}")
        plot_run_curve(
            out,
            metrics,
            ps.art.arrays["negative_flags"],
            cfg.robot.control_period,
            cfg.convergence.steps,
            f"{cfg.task}, {cfg.algo} seed {args.seed} (node graph)",
        )
        files += ["trajectory_test.png", "learning_curve.png"]
        judged = (
            f"; last convergence check replayed in {world.name!r}: "
            f"{ev.proper_steps}/{cfg.convergence.steps} proper steps"
        )
    else:
        judged = ""
    converged = bool(metrics["converged"])
    ros = metrics.get("ros", {})
    verdict = "converged" if converged else "did NOT converge within the budget"
    print(
        f"\n{verdict}: {metrics['learning_minutes']:.1f} robot-minutes ({metrics['learning_steps']} steps, "
        f"{ros.get('cycles', '?')} graph cycles) in {wall:.1f} s wall "
        f"({metrics['wall_seconds']:.1f} s in the learner){judged}"
    )
    print(f"artefacts in {out}/: {', '.join(files)}")
    print(f"run the policy with the executor in the test map (Ctrl-C to stop):\n  {execute_hint(out)}")
    return ec.learning(converged)
