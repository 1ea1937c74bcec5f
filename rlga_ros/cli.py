"""``rlga``: headless learning, evaluation, encoder training and benchmarks on the pure core.

    rlga demo                                   # the README's main job: learn through the node graph
    rlga demo --headless                        # the same learning in-process on the core
    rlga learn --algo rlga --params manual --seed 1 --out runs/rlga-1
    rlga evaluate runs/rlga-1 --map test --plot runs/rlga-1/test.png
    rlga evaluate runs/rlga-1 --maps test,eval --starts all --seeds 10 --json runs/rlga-1/assess.json
    rlga baseline-reactive --maps training,test,eval --seeds 10   # the hand-coded wall follower, same judge
    rlga train-som --out config/som/wall_following.npz
    rlga bench
    rlga bench-graph --json runs/bench-graph.json                  # the node graph over DDS
    rlga launch learn --mode lockstep --seed 1 --out runs/ros-1   # the node graph (sim, encoder, learner)
    rlga launch learn --seed 1 --out runs/ros-1 --record bags/ros-1  # ... recorded into a rosbag2 bag
    rlga bench-record                                                # a 12,900-cycle recording: lost messages
    rlga bag info bags/ros-1
    rlga bag play bags/ros-1 --rate 0                                # replay into a live graph
    rlga learn-offline --bag bags/ros-1 --out runs/offline-1         # TTD(λ,m) from the bag
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from .core import exit_codes as ec
from .core.config import ConfigError
from .core.errors import EXIT_BAD_INPUT, RlgaError, UsageError


DEMO_SEED = 22


def _parse_sets(items: list[str]) -> dict:
    out = {}
    for it in items or []:
        key, sep, val = it.partition("=")
        if not sep:
            raise ConfigError(f"--set expects key=value, got {it!r}")
        from .core.safe_load import load_yaml_text
        value = load_yaml_text(val, f"--set {key.strip()}", error=ConfigError, max_bytes=1 << 16)
        if isinstance(value, str):           # 1e-3: a number on the command line, text in YAML 1.1
            try:
                value = float(value) if value.strip().lower() not in ("nan", "inf", "-inf", "+inf") else value
            except ValueError:
                pass
        out[key.strip()] = value
    return out


def _learning_config(args):
    """The LearningConfig of ``rlga learn``/``rlga demo``: task preset, --params files, --set, --budget-minutes."""
    from .core.config import load_learning_config
    from .core.paths import config_dir
    overrides = _parse_sets(args.set)
    overrides.setdefault("algo", args.algo)
    if args.budget_minutes is not None:
        overrides["convergence.budget_minutes"] = args.budget_minutes
    preset = config_dir() / "tasks" / f"{args.task}.yaml"      # the task's maps, before the user's files
    return load_learning_config([preset, *args.params], overrides)


def _learn(args, default_out: str | None = None) -> int:
    from .core import artifacts, checkpoint
    from .core.learning import build_run
    from .progress import ProgressLine, describe

    every = getattr(args, "checkpoint_every", 0) or 0
    overwrite = bool(getattr(args, "overwrite", False))
    if getattr(args, "resume", None):
        out = Path(args.resume)
        doc = checkpoint.read(out)
        if doc.get("finished"):
            print(f"{out}: this run already finished ({'converged' if doc.get('converged') else 'did NOT converge'} "
                  f"after {doc.get('robot_minutes', 0):.1f} robot-minutes); nothing to resume")
            return ec.learning(bool(doc.get("converged")))
        print(f"resuming {out}: re-executing {doc['commands']} commands ({doc.get('robot_steps')} robot steps) "
              f"headless and checking them against the checkpoint ...", flush=True)
        r = checkpoint.resume(out)
        run, env, cfg = r.run, r.env, r.run.cfg
        args.seed = run.seed
        rate = doc["commands"] / max(r.replay_seconds, 1e-9)
        print(f"resumed at {run.session.minutes:.1f} robot-minutes: identical to the checkpoint bit for bit "
              f"(re-executed in {r.replay_seconds:.1f} s wall, {r.replay_cpu_seconds:.1f} s CPU, "
              f"{rate:.0f} commands/s)", flush=True)
        ckpt = checkpoint.Checkpointer(run, out, every, sim=env.sim, commands=doc["commands"])
        ckpt.last_obs = r.last_obs
    else:
        cfg = _learning_config(args)
        out = Path(args.out or default_out or f"runs/{cfg.task}-{cfg.algo}-seed{args.seed}")
        run = _build_run(build_run, cfg, args.seed)
        artifacts.check_replace(out, run.meta(), overwrite, starting=True)   # refuse now, not after learning
        env = run.make_env()
        ckpt = checkpoint.Checkpointer(run, out, every, sim=env.sim)
        if every:
            try:
                out.mkdir(parents=True, exist_ok=True)
                ckpt.write()
            except OSError as e:
                print(f"rlga: error: could not save the artefacts to {out}: {e}", file=sys.stderr)
                return ec.FAILURE
    bar = ProgressLine(cfg.convergence.budget_minutes, "robot-min", every_s=0.0 if args.verbose else 2.0)
    print(f"learning {cfg.task} with {cfg.algo} (seed {args.seed}) in map {run.world.name!r}; "
          f"convergence: {cfg.convergence.steps} proper steps in {run.test_world.name!r}", flush=True)

    def progress(session):
        bar.update(session.minutes, describe(session))

    try:
        res = run.session.run(env, progress, on_observe=ckpt.observed if every else None)
    except KeyboardInterrupt:
        bar.close("interrupted: saving what was learnt so far")
        if not _save(run, out, overwrite=overwrite):
            return ec.FAILURE
        print(f"saved {out}" + (f"; `rlga learn --resume {out}` continues from command {ckpt.commands // every * every}"
                                if every else ""))
        return ec.INTERRUPTED
    bar.update(res.learning_minutes, describe(run.session), force=True)
    verdict = "converged" if res.converged else "did NOT converge"
    bar.close(f"{verdict} after {res.learning_minutes:.1f} robot-minutes ({res.learning_steps} steps) "
              f"in {res.wall_seconds:.1f} s wall")
    extra = {"metrics.json": (json.dumps(res.to_dict(), indent=2) + "\n").encode(),
             "negatives.csv": _negatives_csv(run.session.negative_flags, run.session.period).encode()}
    if not _save(run, out, extra, overwrite):
        return ec.FAILURE
    if not args.no_plot:
        ev = run.check.replay_last(run.learner.greedy())      # the check that ended learning, recorded
        _plot_eval(out, run.test_world, ev, title=f"{cfg.algo} seed {args.seed}: greedy policy in {run.test_world.name}")
        from .plotting import plot_run_curve
        plot_run_curve(out, res.to_dict(), run.session.negative_flags, run.session.period, cfg.convergence.steps,
                   f"{cfg.task}, {cfg.algo} seed {args.seed}")
    if every:
        ckpt.write(finished=True)
    print(f"artefacts in {out}/ (policy.npz, meta.json, som.npz, metrics.json, negatives.csv"
          f"{'' if args.no_plot else ', trajectory_test.png, learning_curve.png'})")
    return ec.learning(res.converged)


def _save(run, out: Path, extra: dict | None = None, overwrite: bool = False) -> bool:
    """Save the artefacts (one atomic unit with ``extra`` files); a failure (unwritable ``--out``, disk full,
    a better policy there) is reported, never silent."""
    from .core.artifacts import ArtifactError
    try:
        run.save(out, extra_files=extra, overwrite=overwrite)
        return True
    except (OSError, ArtifactError) as e:
        print(f"rlga: error: could not save the artefacts to {out}: {e}", file=sys.stderr)
        return False


def _build_run(build_run, cfg, seed):
    """``build_run`` with its input errors (a map without a door for door traversal, a test start beyond
    the map's starts, ...) as ConfigError: they come from the parameters, not from a bug."""
    try:
        return build_run(cfg, seed)
    except RlgaError:
        raise
    except ValueError as e:
        raise ConfigError(f"cannot build the learning run: {e}") from None


NEGATIVES_WINDOW_MIN = 4.7      # paper Fig. 7


def _write_negatives_csv(flags, period: float, path: Path, window_minutes: float = NEGATIVES_WINDOW_MIN) -> None:
    """Negative reinforcements per window of robot time from the per-step flags (a session's
    ``negative_flags`` or an artefact's ``negative_flags`` array)."""
    from .core.artifacts import atomic_write_bytes
    atomic_write_bytes(path, _negatives_csv(flags, period, window_minutes).encode())


def _negatives_csv(flags, period: float, window_minutes: float = NEGATIVES_WINDOW_MIN) -> str:
    from .core.session import negatives_per_window
    counts = negatives_per_window(flags, period, window_minutes)
    lines = ["window_end_min,negatives"] + [f"{(i + 1) * window_minutes:.1f},{c}" for i, c in enumerate(counts)]
    return "\n".join(lines) + "\n"


def _plot_eval(out: Path, world, res, title: str) -> Path:
    """``out/trajectory_test.png``: the recorded greedy run ``res`` (an EvalResult) in ``world``."""
    import os
    import secrets

    from .plotting import plot_trajectory
    tmp = out / f".trajectory_test.png.{secrets.token_hex(4)}.tmp.png"    # atomic: temporary + rename
    try:
        plot_trajectory(world, res.poses, tmp, res.ranges, title=f"{title} ({res.proper_steps} proper steps)",
                        failed_at=res.proper_steps if res.failed else None)
        os.replace(tmp, out / "trajectory_test.png")
    finally:
        tmp.unlink(missing_ok=True)
    return out / "trajectory_test.png"


@dataclass
class PolicySetup:
    """What running a saved policy needs, rebuilt from its artefact directory (meta.json + som.npz)."""

    art: object
    cfg: object
    encoder: object
    actions: object

    @classmethod
    def load(cls, directory) -> "PolicySetup":
        from .core import artifacts
        from .core.actions import ActionSet
        from .core.config import learning_config_from_mapping
        from .core.som import StateEncoder
        art = artifacts.load(directory)
        artifacts.require_meta(art, "config", "actions", "seed")
        cfg = learning_config_from_mapping(art.meta["config"], f"{directory}/meta.json: ")
        acts = ActionSet(tuple(art.meta["actions"]["angular_speeds"]), art.meta["actions"]["linear_speed"])
        return cls(art, cfg, StateEncoder.load(art.som_path), acts)

    def task(self, world):
        from .core.tasks import make_task
        return make_task(self.cfg.task, world, self.cfg)

    def convergence_check(self, record: bool = True):
        """(test world, EvalResult): the learner's last convergence check of the saved greedy policy,
        replayed with its seeds (for a converged run: the 2000 proper steps that ended learning)."""
        from .core.evaluation import ConvergenceCheck
        from .core.learning import seeds
        from .core.maps import load_map
        world = load_map(self.cfg.convergence.test_map)
        check = ConvergenceCheck.from_config(world, self.encoder, self.task(world), self.actions, self.cfg,
                                             seeds(int(self.art.meta["seed"]))[2])
        check.calls = len(self.art.meta.get("result", {}).get("checks", []))
        return world, check.replay_last(self.art.policy, record=record)


def _assessment_args(sp, maps_default: str | None, seeds_default: int | None = 10) -> None:
    """The options of a many-run assessment (``rlga evaluate --maps``, ``rlga baseline-reactive``)."""
    sp.add_argument("--maps", default=maps_default,
                    help="comma list of maps; 'eval' = every evaluation-only map (config/maps/eval_*.yaml)"
                         + (f" (default: {maps_default})" if maps_default else "; switches to the assessment"))
    sp.add_argument("--starts", default="all", help="'all' or a comma list of start indices (default: all)")
    sp.add_argument("--seeds", type=int, default=seeds_default, help="fresh noise seeds per start (default: 10)")
    sp.add_argument("--salt", type=int, default=0, help="another independent set of fresh seeds")
    sp.add_argument("--json", default=None, help="save every run and the per-map/per-start figures here")


def _report_assessment(args, run) -> int:
    """Run an assessment with a progress line, print its table, save --json; exit 0."""
    from .core.artifacts import atomic_write_bytes
    from .core.assessment import expand_maps, parse_starts

    maps, starts = expand_maps(args.maps), parse_starts(args.starts)
    seeds = 10 if args.seeds is None else args.seeds

    tty = sys.stderr.isatty()

    def progress(done, total, rec):
        if tty and (done == total or done % 10 == 0):
            print(f"\r  {done}/{total} runs ({rec.map} start {rec.start})", end="", file=sys.stderr, flush=True)

    res = run(maps, starts=starts, seeds=seeds, steps=args.steps, salt=args.salt, progress=progress)
    if tty:
        print(file=sys.stderr)
    print(res.table())
    if args.json:
        atomic_write_bytes(Path(args.json), (json.dumps(res.to_dict(), indent=1) + "\n").encode())
        print(f"json: {args.json}")
    return 0


def cmd_baseline_reactive(args) -> int:
    import dataclasses

    from .core.assessment import assess_reactive
    from .core.reactive import ReactiveParams
    fields = {f.name for f in dataclasses.fields(ReactiveParams)}
    over = _parse_sets(args.set)
    for k, v in over.items():
        if k not in fields:
            raise ConfigError(f"--set {k}: not a reactive controller parameter (known: {', '.join(sorted(fields))})")
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"--set {k}: expected a number, got {v!r}")
    params = dataclasses.replace(ReactiveParams(), **{k: float(v) for k, v in over.items()})
    label = "reactive wall follower" + (f" ({', '.join(f'{k}={v}' for k, v in over.items())})" if over else "")
    return _report_assessment(args, lambda maps, **kw: assess_reactive(maps, params, label=label, **kw))


def cmd_evaluate(args) -> int:
    import numpy as np

    from .core.env import ControlEnv
    from .core.evaluation import run_policy
    from .core.maps import load_map
    from .core.simulator import Simulator

    if args.maps is not None or args.seeds is not None or args.json:
        from .core.assessment import assess_artifact
        single = [o for o, v in (("--start", args.start is not None), ("--plot", args.plot), ("--full", args.full)) if v]
        if single:
            raise ConfigError(f"{', '.join(single)}: for a single run; the assessment (--maps/--seeds/--json) "
                              f"takes --starts all|0,2,…")
        if args.maps is None:      # --seeds/--json alone: the assessment in --map (default: the test map)
            args.maps = args.map or PolicySetup.load(args.artifact).cfg.convergence.test_map
        return _report_assessment(args, lambda maps, **kw: assess_artifact(args.artifact, maps, **kw))
    ps = PolicySetup.load(args.artifact)
    world = load_map(args.map or ps.cfg.convergence.test_map)
    try:
        task = ps.task(world)
    except RlgaError:
        raise
    except ValueError as e:          # e.g. door traversal in a map without a door
        raise UsageError(f"--map {world.source}: {e}") from None
    sim = Simulator(world, ps.cfg.robot, ps.cfg.sonar, seed=args.seed)
    if args.start is not None and args.start >= len(world.starts):
        raise UsageError(f"--start {args.start}: map {world.name!r} has {len(world.starts)} start poses "
                         f"(0..{len(world.starts) - 1})")
    start = world.starts[args.start] if args.start is not None else world.starts[0]
    res = run_policy(ps.art.policy, ControlEnv(sim, ps.encoder, task, ps.actions), task, args.steps, start,
                     np.random.default_rng(args.seed), record=bool(args.plot), stop_on_failure=not args.full)
    verdict = "PROPER" if not res.failed else f"FAILED ({res.failure_reason})"
    print(f"{world.name}: {res.proper_steps}/{args.steps} proper steps, {res.negatives} negative "
          f"reinforcements, {res.episodes} episodes: {verdict}")
    if args.plot:
        from .plotting import plot_trajectory
        plot_trajectory(world, res.poses, args.plot, res.ranges, title=f"{args.artifact} in {world.name}",
                        failed_at=res.proper_steps if res.failed else None)
        print(f"plot: {args.plot}")
    return 0 if not res.failed else 1


def cmd_demo(args) -> int:
    from .demo import execute_hint, run_graph
    if args.headless:
        code = _learn(args, default_out="runs/demo")
        if code in (ec.OK, ec.NOT_CONVERGED):
            print(f"run the policy with the executor in the test map (Ctrl-C to stop):\n  "
                  f"{execute_hint(Path(args.out or 'runs/demo'))}")
        return code
    return run_graph(args, _learning_config(args), Path(args.out or "runs/demo"))


def cmd_train_som(args) -> int:
    import dataclasses

    from .core.maps import load_map
    from .core.som import train_encoder
    from .core.sonar_dataset import ENCODER_PRESETS, TRAINING_MAPS, task_readings
    t0 = time.perf_counter()
    world = load_map(args.map or TRAINING_MAPS[args.task])
    out = args.out or f"config/som/{args.task}.npz"
    data = task_readings(args.task, world, args.steps, args.seed)
    enc = train_encoder(data, dataclasses.replace(ENCODER_PRESETS[args.task], n_states=args.states, seed=args.seed))
    enc.save(out)
    md = enc.metadata
    print(f"trained {enc.n_states}-state {args.task} encoder on {len(data)} readings from {world.name!r} "
          f"({md.get('states_used')} states used) in {time.perf_counter() - t0:.1f} s -> {out}")
    return 0


def cmd_bag(args) -> int:
    from .bags import bag_info, format_info
    if args.bag_cmd == "info":
        info = bag_info(args.bag)
        print(json.dumps(info, indent=2) if args.json else format_info(info))
        return 0
    if args.bag_cmd == "play":
        from .nodes.player import play
        return play(args)
    if args.bag_cmd == "repair":
        from .bags import repair
        res = repair(args.bag)
        if not res["repaired"]:
            print(f"{res['path']}: nothing to repair ({res['reason']})")
        else:
            print(f"{res['path']}: rebuilt from {res['source']} ({res['storage']}): {res['messages']} messages kept, "
                  f"{res['unreadable_tail_bytes']} bytes of an unfinished tail dropped; original kept as {res['damaged']}")
        return ec.OK
    if args.bag_cmd == "render":
        from .bagview import render
        render(args.bag, args.out, map_name=args.map, fps=args.fps, every=args.every, dpi=args.dpi)
        return ec.OK
    return ec.FAILURE


def cmd_bench(args) -> int:
    from .bench import main as bench_main
    return bench_main(args)


class HelpFormatter(argparse.RawDescriptionHelpFormatter, argparse.ArgumentDefaultsHelpFormatter):
    """Descriptions as written, and every option's default after its help (unless the help names it
    already, or there is none: None, an empty list, a False flag)."""

    def _get_help_string(self, action):
        h = action.help or ""
        if "default" in h or action.default in (None, "", [], False, argparse.SUPPRESS):
            return h
        return super()._get_help_string(action)


def _show_defaults(p: argparse.ArgumentParser) -> None:
    """Every subcommand's help shows defaults (the subparsers are built in several modules)."""
    for a in p._actions:
        if isinstance(a, argparse._SubParsersAction):
            for sp in a.choices.values():
                sp.formatter_class = HelpFormatter
                _show_defaults(sp)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="rlga", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="cmd", required=True)

    def learn_args(sp, default_algo="rlga"):
        sp.add_argument("--task", default="wall_following", choices=["wall_following", "door_traversal"],
                        help="behaviour to learn (task preset in config/tasks)")
        sp.add_argument("--algo", default=default_algo, choices=["rlga", "ttd"],
                        help="rlga: TTD(λ,m) + GA + dynamic states; ttd: TTD(λ,m) with ε-greedy exploration")
        sp.add_argument("--params", action="append", default=None,
                        help="parameter file or name in config/params (repeatable; default: manual)")
        sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override one parameter, e.g. --set ttd.beta=0.3")
        sp.add_argument("--seed", type=int, default=1, help="run seed (learner, sonar noise and checks derive from it)")
        sp.add_argument("--budget-minutes", type=float, default=None,
                        help="learning budget [robot minutes] (default: the parameter set's, 120)")
        sp.add_argument("--out", default=None, help="artefact directory (default runs/<task>-<algo>-seed<seed>)")
        sp.add_argument("--no-plot", action="store_true", help="write no trajectory_test.png / learning_curve.png")
        sp.add_argument("--verbose", action="store_true", help="a progress line per 200 steps (not every 2 s)")

    sp = sub.add_parser("learn", help="learn a behaviour headless (lock-step core, no ROS)")
    learn_args(sp)
    sp.add_argument("--resume", default=None, metavar="DIR",
                    help="continue the run whose checkpoint is in DIR (configuration and seed from it)")
    sp.add_argument("--checkpoint-every", type=int, default=1000, metavar="N",
                    help="write DIR/checkpoint.json every N answered commands (0 = never; default 1000)")
    sp.add_argument("--overwrite", action="store_true",
                    help="replace a converged or better policy in --out (refused otherwise)")
    sp = sub.add_parser("demo", help="the main job: learn wall following through the node graph (sim, encoder, "
                                     "learner over DDS), save the policy and a plot")
    learn_args(sp)
    sp.add_argument("--headless", action="store_true", help="skip the node graph, run the core in-process")
    sp.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of the graph (default: env or derived)")
    # the demo's seed is one that earns the certificate within its budget (58 robot-minutes); most seeds
    # need longer than 180 minutes under the certified judge (docs/LEARNING.md)
    sp.set_defaults(seed=DEMO_SEED)

    sp = sub.add_parser("evaluate", help="run a saved greedy policy in a map")
    sp.add_argument("artifact", help="artefact directory written by a learner (policy.npz, meta.json, som.npz)")
    sp.add_argument("--map", default=None, help="map name or file (default: the run's test map)")
    sp.add_argument("--steps", type=int, default=2000, help="length of the greedy run [steps] (0.3 s each)")
    sp.add_argument("--start", type=int, default=None, help="index of the map's start pose (default: the first)")
    sp.add_argument("--seed", type=int, default=0, help="seed of the sonar noise")
    sp.add_argument("--plot", default=None, help="write the trajectory figure to this PNG")
    sp.add_argument("--full", action="store_true", help="keep going after control fails")
    _assessment_args(sp, None, seeds_default=None)

    sp = sub.add_parser("baseline-reactive", help="judge the hand-coded reactive wall follower (same sonars, "
                                                  "actions and judge as a learnt policy) over maps x starts x seeds")
    _assessment_args(sp, "training,test,eval")
    sp.add_argument("--steps", type=int, default=2000, help="control steps per run (2000 = 10 robot-minutes)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a controller parameter (core/reactive.py ReactiveParams), e.g. --set side=-1")

    sp = sub.add_parser("train-som", help="train the two-layer Kohonen state encoder of a task")
    sp.add_argument("--task", default="wall_following", choices=("wall_following", "door_traversal"),
                    help="whose wanderer collects the readings and whose sonar layout the encoder uses")
    sp.add_argument("--map", default=None, help="default: the task's training map (training, door_100)")
    sp.add_argument("--steps", type=int, default=30000, help="wanderer steps that collect readings [steps]")
    sp.add_argument("--states", type=int, default=220, help="number of states of the encoder")
    sp.add_argument("--seed", type=int, default=0, help="seed of the wanderer and the SOM training")
    sp.add_argument("--out", default=None, help="default: config/som/<task>.npz")

    sp = sub.add_parser("launch", help="start a ROS node graph (learn | execute | execute-external)")
    from .launcher import add_arguments as launch_arguments
    launch_arguments(sp)

    sp = sub.add_parser("bench-graph", help="the node graph over real DDS: lock-step cycles/s, real-time period "
                                            "jitter, sonar->cmd_vel latency")
    from .bench_graph import add_arguments as bench_graph_arguments
    bench_graph_arguments(sp)

    sp = sub.add_parser("bench-record", help="a 60 robot-minute recorded lock-step run: messages published vs "
                                             "recorded (lost)")
    from .bench_record import add_arguments as bench_record_arguments
    bench_record_arguments(sp)

    sp = sub.add_parser("seeds", help="one learning setup over many seeds, in parallel, with a summary table")
    sp.add_argument("--algo", default="rlga,ttd", help="comma list of rlga, ttd")
    sp.add_argument("--seeds", default="1..12", help="'A..B' or a comma list")
    sp.add_argument("--params", action="append", default=None,
                    help="parameter file or name in config/params (repeatable; default: manual)")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    sp.add_argument("--budget-minutes", type=float, default=120.0, help="learning budget per run [robot minutes]")
    sp.add_argument("--rejudge", type=int, default=2, help="fresh 10-minute runs per start pose of the test map that "
                    "re-judge every final policy (0: none; default: %(default)s)")
    sp.add_argument("--jobs", type=int, default=2, help="parallel runs [processes, or CPUs of a local Ray]")
    from .backends import add_arguments as backend_arguments
    backend_arguments(sp)
    sp.add_argument("--out", default="runs/seeds", help="per-run JSON, summary.json, learning_curves.png")

    sp = sub.add_parser("experiment", help="the paper's experiments over seeds: table1, fig7, stability, "
                                           "trajectories, door (raw JSON, tables, PNGs)")
    from .experiments import add_arguments as experiment_arguments
    experiment_arguments(sp)

    sp = sub.add_parser("baseline-dqn", help="Stable-Baselines3 DQN baseline judged by the same convergence rule "
                                             "(needs the experiments extra)")
    from .sb3_baseline import add_arguments as dqn_arguments
    dqn_arguments(sp)

    sp = sub.add_parser("search", help="Optuna (TPE) search over beta, lambda, gamma, m; local pool or Ray "
                                       "(needs the experiments extra)")
    from .search import add_arguments as search_arguments
    search_arguments(sp)

    sp = sub.add_parser("bag", help="rosbag2 bags of the graph: info (like ros2 bag info), play (into a live graph), "
                                    "render (an animation), repair (after a crash)")
    bsub = sp.add_subparsers(dest="bag_cmd", required=True)
    bp = bsub.add_parser("info", help="topics, types, counts, duration, storage of a bag")
    bp.add_argument("bag", help="rosbag2 bag directory")
    bp.add_argument("--json", action="store_true", help="print the info as JSON")
    bp = bsub.add_parser("repair", help="rebuild a bag whose recorder was killed (index, summary, metadata.yaml) "
                                        "from what it wrote; the original is kept as BAG.damaged")
    bp.add_argument("bag", help="rosbag2 bag directory (mcap or sqlite3) left behind by a killed recorder")
    bp = bsub.add_parser("play", help="publish a bag's messages (recorded types and QoS) and /clock into a live graph")
    from .nodes.player import add_arguments as play_arguments
    play_arguments(bp)
    bp = bsub.add_parser("render", help="animate a bag (walls, robot, 16 sonar cones, trajectory) into a GIF or MP4",
                         formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    bp.add_argument("bag", help="rosbag2 bag directory")
    bp.add_argument("--out", required=True, help="output file: .gif (Pillow) or .mp4 (needs ffmpeg on PATH)")
    bp.add_argument("--map", default=None, help="map name or file, for bags without /map_markers")
    bp.add_argument("--fps", type=float, default=10.0, help="frames per second of the animation [1/s]")
    bp.add_argument("--every", type=int, default=1, help="draw every N-th odometry cycle [cycles]")
    bp.add_argument("--dpi", type=int, default=80, help="resolution [dots per inch] (6.4 x 5.2 in figure)")

    sp = sub.add_parser("learn-offline", help="learn a Q-table by TTD(λ,m) from recorded bags (no robot, no ROS)")
    from .offline import add_arguments as offline_arguments
    offline_arguments(sp)

    sp = sub.add_parser("compare", help="learning variants over the same seeds: convergence, learning time, "
                                        "fresh re-test, significance tests")
    from .compare import add_arguments as compare_arguments
    compare_arguments(sp)
    sp = sub.add_parser("bench", help="control steps per second, stage by stage")
    sp.add_argument("--steps", type=int, default=20000, help="control steps per stage [steps]")
    sp.add_argument("--json", default=None, help="also write the figures to this JSON file")
    _show_defaults(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "learn" and args.resume:
        given = [o for o, v in (("--params", args.params), ("--set", args.set), ("--out", args.out),
                                ("--budget-minutes", args.budget_minutes)) if v]
        given += [o for o, v, d in (("--seed", args.seed, 1), ("--algo", args.algo, "rlga"),
                                    ("--task", args.task, "wall_following")) if v != d]
        if given:
            print(f"rlga learn: error: --resume takes the configuration, seed and directory from the checkpoint; "
                  f"drop {', '.join(given)}", file=sys.stderr)
            return ec.USAGE
    if getattr(args, "params", "x") is None:
        args.params = ["manual"]
    try:
        from .arg_ranges import check as check_ranges
        check_ranges(args)
        if args.cmd == "learn":
            return _learn(args)
        if args.cmd == "demo":
            return cmd_demo(args)
        if args.cmd == "evaluate":
            return cmd_evaluate(args)
        if args.cmd == "baseline-reactive":
            return cmd_baseline_reactive(args)
        if args.cmd == "train-som":
            return cmd_train_som(args)
        if args.cmd == "bench":
            return cmd_bench(args)
        if args.cmd == "seeds":
            from .seeds import main as seeds_main
            return seeds_main(args)
        if args.cmd == "compare":
            from .compare import main as compare_main
            return compare_main(args)
        if args.cmd == "experiment":
            from .experiments import main as experiment_main
            return experiment_main(args)
        if args.cmd == "baseline-dqn":
            from .sb3_baseline import main as dqn_main
            return dqn_main(args)
        if args.cmd == "search":
            from .search import main as search_main
            return search_main(args)
        if args.cmd == "bench-graph":
            from .bench_graph import main as bench_graph_main
            return bench_graph_main(args, argv)
        if args.cmd == "bench-record":
            from .bench_record import main as bench_record_main
            return bench_record_main(args)
        if args.cmd == "bag":
            return cmd_bag(args)
        if args.cmd == "learn-offline":
            from .offline import main as offline_main
            return offline_main(args)
        if args.cmd == "launch":
            from .launcher import run as launch_run
            return launch_run(args)
    except (RlgaError, FileNotFoundError) as e:
        # bad input: one line; any other exception (a plain ValueError from a bug too) keeps its traceback
        text = " ".join(str(e).split())
        print(f"rlga {args.cmd}: error: {text if len(text) <= 500 else text[:500] + ' ...'}", file=sys.stderr)
        return EXIT_BAD_INPUT
    return ec.FAILURE


if __name__ == "__main__":
    sys.exit(main())
