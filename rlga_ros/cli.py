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
import importlib
import sys

from .core import exit_codes as ec
from .core.errors import EXIT_BAD_INPUT, RlgaError

DEMO_SEED = 24


class _Command:
    """``set_defaults(func=...)`` of a subcommand: ``module:function``, imported only when it runs (so
    ``rlga --help`` and the other commands do not load it)."""

    def __init__(self, target: str, with_argv: bool = False):
        self.module, _, self.function = target.partition(":")
        self.with_argv = with_argv

    def __call__(self, args, argv):
        fn = getattr(importlib.import_module(f".{self.module}", __package__), self.function)
        return fn(args, argv) if self.with_argv else fn(args)


#: subcommand -> the function that runs it (``rlga_ros.<module>:<function>``); ``rlga bag`` has one per
#: sub-subcommand (:data:`BAG_COMMANDS`)
COMMANDS = {
    "learn": _Command("commands.learn:main"),
    "demo": _Command("demo:main"),
    "evaluate": _Command("commands.evaluate:main"),
    "baseline-reactive": _Command("commands.evaluate:baseline_reactive"),
    "train-som": _Command("commands.learn:train_som"),
    "launch": _Command("launcher:run"),
    "bench-graph": _Command("bench_graph:main", with_argv=True),
    "bench-record": _Command("bench_record:main"),
    "seeds": _Command("seeds:main"),
    "experiment": _Command("experiments.command:main"),
    "baseline-dqn": _Command("sb3_baseline:main"),
    "search": _Command("search:main"),
    "learn-offline": _Command("offline:main"),
    "compare": _Command("compare:main"),
    "bench": _Command("bench:main"),
}
BAG_COMMANDS = {
    "info": _Command("bags.command:info"),
    "repair": _Command("bags.command:repair"),
    "play": _Command("nodes.player:play"),
    "render": _Command("bags.command:render"),
}


def _assessment_args(sp, maps_default: str | None, seeds_default: int | None = 10) -> None:
    """The options of a many-run assessment (``rlga evaluate --maps``, ``rlga baseline-reactive``)."""
    sp.add_argument(
        "--maps",
        default=maps_default,
        help="comma list of maps; 'eval' = every evaluation-only map (config/maps/eval_*.yaml)"
        + (f" (default: {maps_default})" if maps_default else "; switches to the assessment"),
    )
    sp.add_argument("--starts", default="all", help="'all' or a comma list of start indices (default: all)")
    sp.add_argument("--seeds", type=int, default=seeds_default, help="fresh noise seeds per start (default: 10)")
    sp.add_argument("--salt", type=int, default=0, help="another independent set of fresh seeds")
    sp.add_argument("--json", default=None, help="save every run and the per-map/per-start figures here")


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
        sp.add_argument(
            "--task",
            default="wall_following",
            choices=["wall_following", "door_traversal"],
            help="behaviour to learn (task preset in config/tasks)",
        )
        sp.add_argument(
            "--algo",
            default=default_algo,
            choices=["rlga", "ttd"],
            help="rlga: TTD(λ,m) + GA + dynamic states; ttd: TTD(λ,m) with ε-greedy exploration",
        )
        sp.add_argument(
            "--params",
            action="append",
            default=None,
            help="parameter file or name in config/params (repeatable; default: manual)",
        )
        sp.add_argument(
            "--set",
            action="append",
            default=[],
            metavar="KEY=VALUE",
            help="override one parameter, e.g. --set ttd.beta=0.3",
        )
        sp.add_argument("--seed", type=int, default=1, help="run seed (learner, sonar noise and checks derive from it)")
        sp.add_argument(
            "--budget-minutes",
            type=float,
            default=None,
            help="learning budget [robot minutes] (default: the parameter set's, 120)",
        )
        sp.add_argument("--out", default=None, help="artefact directory (default runs/<task>-<algo>-seed<seed>)")
        sp.add_argument("--no-plot", action="store_true", help="write no trajectory_test.png / learning_curve.png")
        sp.add_argument("--verbose", action="store_true", help="a progress line per 200 steps (not every 2 s)")

    sp = sub.add_parser("learn", help="learn a behaviour headless (lock-step core, no ROS)")
    learn_args(sp)
    sp.add_argument(
        "--resume",
        default=None,
        metavar="DIR",
        help="continue the run whose checkpoint is in DIR (configuration and seed from it)",
    )
    sp.add_argument(
        "--checkpoint-every",
        type=int,
        default=None,
        metavar="N",
        help="write DIR/checkpoint.json every N answered commands (0 = never; default 1000; "
        "learning.backend=compiled keeps none)",
    )
    sp.add_argument(
        "--overwrite", action="store_true", help="replace a converged or better policy in --out (refused otherwise)"
    )
    sp = sub.add_parser(
        "demo",
        help="the main job: learn wall following through the node graph (sim, encoder, "
        "learner over DDS), save the policy and a plot",
    )
    learn_args(sp)
    sp.add_argument("--headless", action="store_true", help="skip the node graph, run the core in-process")
    sp.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID of the graph (default: env or derived)")
    # the demo's seed is one that earns the certificate well within its budget (61 robot-minutes with the
    # RL-GA's default experience replay); about a third of the seeds earn it within 120 (docs/LEARNING.md)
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

    sp = sub.add_parser(
        "baseline-reactive",
        help="judge the hand-coded reactive wall follower (same sonars, "
        "actions and judge as a learnt policy) over maps x starts x seeds",
    )
    _assessment_args(sp, "training,test,eval")
    sp.add_argument("--steps", type=int, default=2000, help="control steps per run (2000 = 10 robot-minutes)")
    sp.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a controller parameter (core/reactive.py ReactiveParams), e.g. --set side=-1",
    )

    sp = sub.add_parser("train-som", help="train the two-layer Kohonen state encoder of a task")
    sp.add_argument(
        "--task",
        default="wall_following",
        choices=("wall_following", "door_traversal"),
        help="whose wanderer collects the readings and whose sonar layout the encoder uses",
    )
    sp.add_argument("--map", default=None, help="default: the task's training map (training, door_100)")
    sp.add_argument("--steps", type=int, default=30000, help="wanderer steps that collect readings [steps]")
    sp.add_argument("--states", type=int, default=220, help="number of states of the encoder")
    sp.add_argument("--seed", type=int, default=0, help="seed of the wanderer and the SOM training")
    sp.add_argument("--out", default=None, help="default: config/som/<task>.npz")

    sp = sub.add_parser("launch", help="start a ROS node graph (learn | execute | execute-external)")
    from .launcher import add_arguments as launch_arguments

    launch_arguments(sp)

    sp = sub.add_parser(
        "bench-graph",
        help="the node graph over real DDS: lock-step cycles/s, real-time period jitter, sonar->cmd_vel latency",
    )
    from .bench_graph import add_arguments as bench_graph_arguments

    bench_graph_arguments(sp)

    sp = sub.add_parser(
        "bench-record", help="a 60 robot-minute recorded lock-step run: messages published vs recorded (lost)"
    )
    from .bench_record import add_arguments as bench_record_arguments

    bench_record_arguments(sp)

    sp = sub.add_parser("seeds", help="one learning setup over many seeds, in parallel, with a summary table")
    sp.add_argument("--algo", default="rlga,ttd", help="comma list of rlga, ttd")
    sp.add_argument("--seeds", default="1..12", help="'A..B' or a comma list")
    sp.add_argument(
        "--params",
        action="append",
        default=None,
        help="parameter file or name in config/params (repeatable; default: manual)",
    )
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    sp.add_argument("--budget-minutes", type=float, default=120.0, help="learning budget per run [robot minutes]")
    sp.add_argument(
        "--rejudge",
        type=int,
        default=2,
        help="fresh 10-minute runs per start pose of the test map that "
        "re-judge every final policy (0: none; default: %(default)s)",
    )
    sp.add_argument("--jobs", type=int, default=2, help="parallel runs [processes, or CPUs of a local Ray]")
    from .backends import add_arguments as backend_arguments

    backend_arguments(sp)
    sp.add_argument("--out", default="runs/seeds", help="per-run JSON, summary.json, learning_curves.png")

    sp = sub.add_parser(
        "experiment",
        help="the paper's experiments over seeds: table1, fig7, stability, trajectories, door (raw JSON, tables, PNGs)",
    )
    from .experiments.command import add_arguments as experiment_arguments

    experiment_arguments(sp)

    sp = sub.add_parser(
        "baseline-dqn",
        help="Stable-Baselines3 DQN baseline judged by the same convergence rule (needs the experiments extra)",
    )
    from .sb3_baseline import add_arguments as dqn_arguments

    dqn_arguments(sp)

    sp = sub.add_parser(
        "search",
        help="Optuna (TPE) search over beta, lambda, gamma, m; local pool or Ray (needs the experiments extra)",
    )
    from .search import add_arguments as search_arguments

    search_arguments(sp)

    sp = sub.add_parser(
        "bag",
        help="rosbag2 bags of the graph: info (like ros2 bag info), play (into a live graph), "
        "render (an animation), repair (after a crash)",
    )
    bsub = sp.add_subparsers(dest="bag_cmd", required=True)
    bp = bsub.add_parser("info", help="topics, types, counts, duration, storage of a bag")
    bp.add_argument("bag", help="rosbag2 bag directory")
    bp.add_argument("--json", action="store_true", help="print the info as JSON")
    bp = bsub.add_parser(
        "repair",
        help="rebuild a bag whose recorder was killed (index, summary, metadata.yaml) "
        "from what it wrote; the original is kept as BAG.damaged",
    )
    bp.add_argument("bag", help="rosbag2 bag directory (mcap or sqlite3) left behind by a killed recorder")
    bp = bsub.add_parser("play", help="publish a bag's messages (recorded types and QoS) and /clock into a live graph")
    from .nodes.player import add_arguments as play_arguments

    play_arguments(bp)
    bp = bsub.add_parser(
        "render",
        help="animate a bag (walls, robot, 16 sonar cones, trajectory) into a GIF or MP4",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    bp.add_argument("bag", help="rosbag2 bag directory")
    bp.add_argument("--out", required=True, help="output file: .gif (Pillow) or .mp4 (needs ffmpeg on PATH)")
    bp.add_argument("--map", default=None, help="map name or file, for bags without /map_markers")
    bp.add_argument("--fps", type=float, default=10.0, help="frames per second of the animation [1/s]")
    bp.add_argument("--every", type=int, default=1, help="draw every N-th odometry cycle [cycles]")
    bp.add_argument("--dpi", type=int, default=80, help="resolution [dots per inch] (6.4 x 5.2 in figure)")

    sp = sub.add_parser("learn-offline", help="learn a Q-table by TTD(λ,m) from recorded bags (no robot, no ROS)")
    from .offline import add_arguments as offline_arguments

    offline_arguments(sp)

    sp = sub.add_parser(
        "compare",
        help="learning variants over the same seeds: convergence, learning time, fresh re-test, significance tests",
    )
    from .compare import add_arguments as compare_arguments

    compare_arguments(sp)
    sp = sub.add_parser("bench", help="control steps per second, stage by stage")
    sp.add_argument("--steps", type=int, default=20000, help="control steps per stage [steps]")
    sp.add_argument(
        "--loop-steps",
        type=int,
        default=20000,
        help="robot steps of each whole learning loop with its convergence checks [steps]",
    )
    sp.add_argument(
        "--backends",
        default=None,
        help="judge backends to time, comma separated: pymunk, compiled (default: both where numba is installed)",
    )
    sp.add_argument(
        "--compiled-loop-steps",
        type=int,
        default=20_000,
        help="robot steps of each run of the compiled learning loop (learning.backend=compiled) [steps]",
    )
    sp.add_argument(
        "--repeats",
        type=int,
        default=7,
        help="runs of each compiled learning loop (the same seed: the same work); their median, min and max",
    )
    sp.add_argument("--no-jit", action="store_true", help="skip timing the numba compile (two subprocesses)")
    sp.add_argument("--json", default=None, help="also write the figures to this JSON file")
    for name, command in COMMANDS.items():
        sub.choices[name].set_defaults(func=command)
    for name, command in BAG_COMMANDS.items():
        bsub.choices[name].set_defaults(func=command)
    _show_defaults(p)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    if args.cmd == "learn" and args.resume:
        given = [
            o
            for o, v in (
                ("--params", args.params),
                ("--set", args.set),
                ("--out", args.out),
                ("--budget-minutes", args.budget_minutes),
            )
            if v
        ]
        given += [
            o
            for o, v, d in (
                ("--seed", args.seed, 1),
                ("--algo", args.algo, "rlga"),
                ("--task", args.task, "wall_following"),
            )
            if v != d
        ]
        if given:
            print(
                f"rlga learn: error: --resume takes the configuration, seed and directory from the checkpoint; "
                f"drop {', '.join(given)}",
                file=sys.stderr,
            )
            return ec.USAGE
    if getattr(args, "params", "x") is None:
        args.params = ["manual"]
    try:
        from .arg_ranges import check as check_ranges

        check_ranges(args)
        return args.func(args, argv)
    except (RlgaError, FileNotFoundError) as e:
        # bad input: one line; any other exception (a plain ValueError from a bug too) keeps its traceback
        text = " ".join(str(e).split())
        print(f"rlga {args.cmd}: error: {text if len(text) <= 500 else text[:500] + ' ...'}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
