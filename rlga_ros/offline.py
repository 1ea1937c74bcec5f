"""``rlga learn-offline``: a Q-table learnt by TTD(λ,m) from recorded bags, saved as the learner saves.

    rlga learn-offline --bag bags/learn_lockstep --out runs/offline [--train-som] [--passes 3]

1. **Frames.** Messages are read in the bag's order (= receive order, see :mod:`rlga_ros.nodes.recorder_node`).
   A cycle is one ``header.stamp``: its 16 ``sonar`` ranges (by ``frame_id`` ``sonar_00`` … or by topic
   ``sonar_00`` … ``sonar_15``), ``bumper`` and ``odom`` (pose, twist); repeated stamps (the lock-step sim's
   idle republish) are ignored. REP 117 as in the nodes: ±inf → max/min range; NaN → cycle invalid.
2. **Actions.** The command a period was driven with is in the odometry twist of the cycle that ends it
   (the sim publishes it there): ``ActionSet.nearest(angular.z)``. A cycle with zero linear velocity was
   not driven (a teleport, or a held robot) and starts a new trajectory. (Pairing by the receive order of
   ``cmd_vel`` and sensor messages was tried first: under load the recorder can get them swapped.)
3. **Trajectories** are cut at teleports, at gaps (a stamp jump > 1.5 control periods, a missing or
   invalid cycle) and at successful episode ends (terminal).
4. **Learning** with the core only: reinforcement = ``task.reinforcement(frame)``, states =
   ``StateEncoder.encode`` (the configured SOM, or ``--train-som``: a new one trained on the recorded
   sonar), Markov chain = ``core.markov.TransitionModel.add_sequence``, Q = ``core.ttd.replay`` over the
   trajectories (``--passes`` times, Q initialised as the learner does from ``--seed``), saved with
   ``core.artifacts.save`` (the learner's format: ``rlga evaluate DIR`` works).

Errors (missing bag, damaged file, missing topic, wrong type, other names → ``--remap OLD:=NEW``) name the
bag and the problem and happen before anything is written.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .bags import JOINT, ODOM, POSE, RANGE, SCAN, TWIST, BagError, open_reader
from .core import contract
from .core.contract import N_SONARS, SONAR_FRAME_FORMAT
from .core.errors import UsageError
from .core.fields import ConfigError
from .core.learning_maps import one_learning_map
from .core.simulator import RobotConfig

BOOL = "std_msgs/msg/Bool"


def add_arguments(sp: argparse.ArgumentParser) -> None:
    sp.add_argument("--bag", action="append", required=True, help="rosbag2 bag directory (repeatable)")
    sp.add_argument("--out", required=True, help="artefact directory (policy.npz, meta.json, som.npz, metrics.json)")
    sp.add_argument("--overwrite", action="store_true", help="replace a converged or better policy in --out")
    sp.add_argument(
        "--remap",
        action="append",
        default=[],
        metavar="OLD:=NEW",
        help="read bag topic OLD as NEW, e.g. /robot1/sonar:=/sonar (repeatable)",
    )
    sp.add_argument(
        "--task",
        default="wall_following",
        choices=["wall_following", "door_traversal"],
        help="task whose reinforcement and encoder are used",
    )
    sp.add_argument("--params", action="append", default=None, help="parameter file or name in config/params")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override one parameter")
    sp.add_argument("--seed", type=int, default=1, help="seed of the initial Q-table (and of --train-som)")
    sp.add_argument("--passes", type=int, default=3, help="replays of the whole data set through TTD")
    sp.add_argument("--train-som", action="store_true", help="train a new SOM from the recorded sonar first")
    sp.add_argument(
        "--sonar-frame-format", default=SONAR_FRAME_FORMAT, help="frame_id of transducer i (a %%-format of i)"
    )
    sp.add_argument(
        "--topic-prefix",
        default="",
        metavar="NS",
        help="read NS/sonar (or NS/sonar_00..15), NS/bumper, NS/odom, NS/cmd_vel, e.g. /nomad",
    )
    sp.add_argument(
        "--cycle-assembly",
        default="stamp",
        choices=["stamp", "window"],
        help="stamp: a ring is one header.stamp (the sim); window: the newest reading of each "
        "transducer within one control period, robot.control_period of --params/--set "
        "(real drivers stamp each transducer)",
    )
    sp.add_argument(
        "--missing",
        default="hold",
        choices=["hold", "last"],
        help="window: a dropped reading drops the ring (hold) or uses the transducer's last one (last)",
    )
    sp.add_argument(
        "--window",
        type=float,
        default=0.0,
        help="window: the longest span of one ring's stamps [s] (0 = robot.control_period)",
    )
    sp.add_argument(
        "--max-age",
        type=float,
        default=0.0,
        help="--missing last: oldest reading that may fill a gap [s] (0 = 1.5 periods)",
    )
    sp.add_argument("--check", action="store_true", help="judge the result with the learner's convergence check")
    sp.set_defaults(algo="ttd", budget_minutes=None)


@dataclass
class CycleRec:
    ns: int
    ranges: np.ndarray = field(default_factory=lambda: np.full(N_SONARS, np.nan))
    have: np.ndarray = field(default_factory=lambda: np.zeros(N_SONARS, dtype=bool))
    bumper: bool | None = None
    odom: tuple | None = None
    commands: list = field(default_factory=list)  # ('act', w) / ('teleport',) received before this cycle
    state: int | None = None  # the recorded encoder state, if any

    @property
    def complete(self) -> bool:
        return (
            bool(self.have.all())
            and self.bumper is not None
            and self.odom is not None
            and not np.isnan(self.ranges).any()
        )


def _remaps(items: list[str]) -> dict[str, str]:
    out = {}
    for it in items or []:
        old, sep, new = it.partition(":=")
        if not sep or not old or not new:
            raise UsageError(f"--remap expects OLD:=NEW, got {it!r}")
        out["/" + old.lstrip("/")] = "/" + new.lstrip("/")
    return out


def read_cycles(
    bag,
    remap: dict[str, str] | None = None,
    frame_format: str = SONAR_FRAME_FORMAT,
    cycle_cfg=None,
    period: float = RobotConfig.control_period,
    prefix: str = "",
) -> tuple[list[CycleRec], dict]:
    """The cycles of one bag in stamp order, and counts.

    Messages are read and cycles assembled by :mod:`rlga_ros.core.contract` exactly as the nodes do (``cycle_cfg``, a
    :class:`~rlga_ros.core.cycles.CycleConfig`; default: one stamp per ring). With the stamp rule and a
    ``sensor_msgs/Range`` bumper, bumper and odometry belong to the cycle by stamp; otherwise (window rule,
    ``std_msgs/Bool`` bumper of a real driver) a cycle takes the newest bumper state and odometry read
    before it completed (bag order = receive order). ``prefix`` (e.g. ``/nomad``) is prepended to every
    topic name looked for.
    """
    cycle_cfg = cycle_cfg or contract.CycleConfig()
    remap = remap or {}
    pre = "/" + prefix.strip("/") if prefix.strip("/") else ""
    reader = open_reader(bag)
    try:
        by_name = {}
        for c in reader.connections:
            by_name.setdefault(remap.get(c.topic, c.topic), []).append(c)
        per_topic = [f"{pre}/{t}" for t in contract.sonar_topics("per_topic")]
        sonar_type = RANGE
        if f"{pre}/sonar" in by_name:
            sonar_topics = {f"{pre}/sonar": None}
        elif all(t in by_name for t in per_topic):
            sonar_topics = {t: i for i, t in enumerate(per_topic)}
        elif f"{pre}/{contract.scan_topic()}" in by_name:  # sonar_layout scan: one LaserScan per ring
            sonar_topics, sonar_type = {f"{pre}/{contract.scan_topic()}": "scan"}, SCAN
        else:
            sonar_topics = {}
        T = {k: f"{pre}/{k}" for k in ("bumper", "odom", "cmd_vel", "initialpose", "state")}
        want = {T["bumper"]: RANGE, T["odom"]: ODOM, T["cmd_vel"]: TWIST}
        missing = [t for t in want if t not in by_name] + (
            [] if sonar_topics else [f"{pre}/sonar (or {pre}/sonar_00..{pre}/sonar_15, or {pre}/sonar_scan)"]
        )
        if missing:
            have = ", ".join(sorted(c.topic for c in reader.connections)) or "none"
            raise BagError(
                f"{bag}: topic(s) {', '.join(missing)} missing; use --remap OLD:=NEW or "
                f"--topic-prefix for other names (the bag has: {have})"
            )
        bool_bumper = all(c.msgtype == BOOL for c in by_name[T["bumper"]])
        if bool_bumper:
            want[T["bumper"]] = BOOL
        types = {**{t: sonar_type for t in sonar_topics}, **want, T["initialpose"]: POSE, T["state"]: JOINT}
        for t, msgtype in types.items():
            for c in by_name.get(t, []):
                if c.msgtype != msgtype:
                    exp = f"{RANGE} or {BOOL}" if t == T["bumper"] else msgtype
                    raise BagError(f"{bag}: topic {c.topic} has type {c.msgtype}, expected {exp}")
        conns = [c for t in types for c in by_name.get(t, [])]
        topic_of = {c.id: remap.get(c.topic, c.topic) for c in conns}
        frame_index = contract.FrameIndex(frame_format % i for i in range(N_SONARS))
        by_stamp = cycle_cfg.assembly == "stamp" and not bool_bumper
        try:
            asm = contract.make_assembler(cycle_cfg, period, extras=("bumper", "odom") if by_stamp else (), bag=True)
        except ValueError as e:
            raise BagError(f"{bag}: {e}") from None
        cycles: dict[int, CycleRec] = {}
        pending: list = []
        counts = {
            "messages": 0,
            "duplicates": 0,
            "unknown_frames": 0,
            "states": 0,
            "late": 0,
            "incomplete_dropped": 0,
            "filled": 0,
            "resyncs": 0,
        }
        newest = {"bumper": None, "odom": None}
        states: dict[int, int] = {}

        def emit(cyc) -> None:
            nonlocal pending
            if cyc is None:
                return
            extras = cyc.extras if by_stamp else newest
            rec = CycleRec(cyc.ns, cyc.ranges.copy(), cyc.have.copy(), extras["bumper"], extras["odom"], pending)
            pending = []
            cycles[cyc.ns] = rec

        try:
            for c, t_log, raw in reader.messages(connections=conns):
                counts["messages"] += 1
                topic = topic_of[c.id]
                m = reader.deserialize(raw, c.msgtype)
                if topic == T["cmd_vel"]:
                    pending.append(("act", float(m.angular.z)))
                    continue
                if topic == T["initialpose"]:
                    pending.append(("teleport",))
                    continue
                if topic == T["bumper"] and bool_bumper:
                    newest["bumper"] = contract.bumper_pressed(m)
                    continue
                ns = contract.stamp_ns(m.header.stamp)
                if topic == T["state"]:
                    s = contract.state_of(m)
                    if s is not None:  # the encoder's answer may precede the cycle's odom
                        states.setdefault(ns, s)
                    continue
                if topic in sonar_topics and sonar_type == SCAN:
                    if len(m.ranges) != N_SONARS:
                        counts["bad_scans"] = counts.get("bad_scans", 0) + 1
                        continue
                    emit(asm.poll(t_log * 1e-9))
                    for i, v in enumerate(contract.scan_readings(m)):
                        emit(asm.add_range(ns, i, v, t_log * 1e-9))
                elif topic in sonar_topics:
                    i = sonar_topics[topic]
                    if i is None:
                        i = frame_index(m.header.frame_id)
                        if i is None:
                            counts["unknown_frames"] += 1
                            continue
                    emit(asm.poll(t_log * 1e-9))
                    emit(contract.add_reading(asm, m, i, t_log * 1e-9))
                elif topic == T["bumper"]:
                    newest["bumper"] = contract.bumper_pressed(m)
                    if by_stamp:
                        emit(contract.add_extra(asm, m, "bumper", newest["bumper"]))
                elif topic == T["odom"]:
                    newest["odom"] = contract.odom_value(m)
                    if by_stamp:
                        emit(contract.add_extra(asm, m, "odom", newest["odom"]))
        except BagError:
            raise
        except Exception as e:  # a damaged chunk / record in the middle of the file
            raise BagError(f"{bag}: unreadable bag ({type(e).__name__}: {e})") from None
    finally:
        reader.close()
    for ns, st in states.items():
        if ns in cycles:
            cycles[ns].state = st
            counts["states"] += 1
    counts.update(
        duplicates=asm.duplicates, late=asm.late, incomplete_dropped=asm.dropped, filled=asm.filled, resyncs=asm.resyncs
    )
    if unknown := counts["unknown_frames"]:
        if not cycles:
            raise BagError(
                f"{bag}: no sonar frame_id matches {frame_format!r} ({unknown} messages); see --sonar-frame-format"
            )
    return [cycles[k] for k in sorted(cycles)], counts


@dataclass
class Trajectory:
    states: list[int]
    actions: list[int]
    rewards: list[float]
    terminal: bool = False


def trajectories(
    cycles: list[CycleRec], encode, task, actions, period: float, stats: dict
) -> tuple[list[Trajectory], list]:
    """Cut ``cycles`` into trajectories (see the module docstring); returns them and the frames used."""
    from .core.simulator import SensorFrame

    period_ns = int(round(period * 1e9))
    out: list[Trajectory] = []
    frames = []
    cur: Trajectory | None = None
    prev_ns = None
    for cyc in cycles:
        if not cyc.complete:
            stats["incomplete"] += 1
            cur, prev_ns = None, None
            continue
        pose, velocity = cyc.odom
        frame = SensorFrame(
            step=cyc.ns // period_ns,
            time=cyc.ns * 1e-9,
            pose=pose,
            ranges=cyc.ranges,
            bumper=bool(cyc.bumper),
            velocity=velocity,
        )
        s = int(encode(frame.ranges))
        frames.append((frame, s, cyc.state))
        gap = prev_ns is not None and cyc.ns - prev_ns > 1.5 * period_ns
        if gap:
            stats["gaps"] += 1
        # the action that led to this cycle is the command its period was driven with, which the sim
        # stamps into this cycle's odometry twist: no reliance on the order in which the recorder got the
        # cmd_vel and the sensor messages from different publishers (under load they can swap).
        # A cycle that was not driven (v = 0: a teleport, or the robot held) starts a new trajectory.
        v, w = velocity
        driven = abs(v) > 1e-9
        if not driven:
            stats["teleports"] += 1
        if cur is None or gap or not driven:
            cur = Trajectory([s], [], [])
            out.append(cur)
        else:
            cur.states.append(s)
            cur.actions.append(actions.nearest(w))
            cur.rewards.append(float(task.reinforcement(frame)))
            if task.done(frame):
                cur.terminal = True
                cur = None
        prev_ns = cyc.ns
    return [t for t in out if t.actions], frames


def learn(trajs: list[Trajectory], n_states: int, n_actions: int, ttd_params, seed: int, passes: int):
    """Q by ``core.ttd.replay`` over the trajectories; the Markov chain by ``TransitionModel``."""
    from .core.learning import seeds
    from .core.markov import TransitionModel
    from .core.ttd import init_q, replay

    q = init_q(n_states, n_actions, np.random.default_rng(seeds(seed)[0]), ttd_params.q_init_low)
    for _ in range(passes):
        for t in trajs:
            replay(
                q,
                ttd_params,
                np.asarray(t.states),
                np.asarray(t.actions),
                np.asarray(t.rewards),
                t.states[-1],
                t.terminal,
            )
    tm = TransitionModel(n_states)
    for t in trajs:
        tm.add_sequence(np.asarray(t.states))
    return q, tm


def cycle_config(args):
    """The ``--cycle-assembly``/``--missing``/``--max-age`` options as a core CycleConfig (validated)."""
    from .core.cycles import CycleConfig
    from .core.fields import from_mapping

    return from_mapping(
        CycleConfig,
        {"assembly": args.cycle_assembly, "missing": args.missing, "window_s": args.window, "max_age_s": args.max_age},
        "--",
    )


def main(args) -> int:
    """``rlga learn-offline``: the parameters from the command line, then :func:`learn_offline`."""
    from .core.config import config_from_options

    if args.params is None:
        args.params = ["manual"]
    cfg = config_from_options(args.task, args.params, args.set, args.algo, args.budget_minutes)
    learn_offline(
        cfg,
        args.bag,
        Path(args.out),
        remap=args.remap,
        seed=args.seed,
        passes=args.passes,
        train_som=args.train_som,
        frame_format=args.sonar_frame_format,
        check=args.check,
        prefix=args.topic_prefix,
        cycle=cycle_config(args),
        overwrite=args.overwrite,
    )
    return 0


def learn_offline(
    cfg,
    bags: list,
    out: Path,
    *,
    remap: list[str] = (),
    seed: int = 1,
    passes: int = 3,
    train_som: bool = False,
    frame_format: str = SONAR_FRAME_FORMAT,
    check: bool = False,
    prefix: str = "",
    cycle=None,
    overwrite: bool = False,
) -> dict:
    """Learn from ``bags`` with the LearningConfig ``cfg`` and save the artefacts in ``out``; returns the
    learning result (also written to ``out/metrics.json``). Used by the CLI and the learner node. The
    control period of the recording is ``cfg.robot.control_period``, as for every node."""
    from .core import artifacts
    from .core.actions import ActionSet
    from .core.fields import to_mapping
    from .core.learning import resolve_som
    from .core.maps import load_map
    from .core.som import EncoderConfig, StateEncoder, train_encoder
    from .core.tasks import make_task
    from .core.ttd import greedy_policy

    t0 = time.perf_counter()
    period = cfg.robot.control_period
    if cfg.learning.backend != "reference":
        raise ConfigError(
            f"learning.backend: {cfg.learning.backend!r} compiles the training loop of a simulated robot; "
            f"learning from recordings has none (set learning.backend=reference)"
        )
    if passes < 1:
        raise UsageError("--passes must be >= 1")
    one_learning_map(cfg.train_map, "learning from bags")  # before reading any bag
    remap = _remaps(list(remap))
    all_cycles, per_bag = [], []
    for bag in bags:  # every bag is read and checked before anything is written
        cycles, counts = read_cycles(bag, remap, frame_format, cycle, period, prefix)
        if not any(c.complete for c in cycles):
            by_stamp = not cycle or cycle.assembly == "stamp"
            hint = " with one stamp; --cycle-assembly window for per-transducer stamps" if by_stamp else ""
            raise BagError(f"{bag}: no complete cycle (16 sonar ranges + bumper + odom{hint})")
        all_cycles.append(cycles)
        per_bag.append({"bag": str(bag), "cycles": len(cycles), **counts})
    world = load_map(cfg.train_map)
    task = make_task(cfg.task, world, cfg)
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    with tempfile.TemporaryDirectory() as tmp:
        if train_som:
            readings = np.array([c.ranges for cs in all_cycles for c in cs if c.complete])
            try:
                encoder = train_encoder(readings, EncoderConfig(seed=seed))
            except ValueError as e:
                raise BagError(
                    f"{', '.join(map(str, bags))}: cannot train a SOM from the recorded sonar: {e}"
                ) from None
            som_path = encoder.save(Path(tmp) / "som.npz")
        else:
            som_path = resolve_som(cfg.som)
            encoder = StateEncoder.load(som_path)
        trajs, state_match = [], [0, 0]
        for cycles, info in zip(all_cycles, per_bag):
            st = {"incomplete": 0, "gaps": 0, "teleports": 0}
            tr, frames = trajectories(cycles, encoder.encode, task, actions, period, st)
            info.update(st, trajectories=len(tr), transitions=sum(len(t.actions) for t in tr))
            for _f, s, recorded in frames:
                if recorded is not None:
                    state_match[0] += 1
                    state_match[1] += int(recorded == s)
            trajs += tr
        steps = sum(len(t.actions) for t in trajs)
        if steps == 0:
            raise BagError(f"{', '.join(map(str, bags))}: no transitions (no cmd_vel between complete cycles)")
        q, tm = learn(trajs, encoder.n_states, actions.n, cfg.ttd, seed, passes)
        rewards = np.concatenate([np.asarray(t.rewards) for t in trajs])
        arrays = {
            "q": q,
            "policy": greedy_policy(q),
            "transition_counts": tm.counts,
            "visits": tm.visits,
            "trajectory_starts": tm.starts,
            "trajectory_ends": tm.ends,
            "steady_vector": tm.steady_vector(),
            "negative_flags": (rewards < 0).astype(np.uint8),
        }
        result = {
            "algo": "ttd-offline",
            "converged": False,
            "learning_steps": steps,
            "learning_minutes": steps * period / 60.0,
            "checks": [],
            "wall_seconds": time.perf_counter() - t0,
            "stats": {"negatives": int((rewards < 0).sum()), "trajectories": len(trajs), "passes": passes},
        }
        if check:
            from .core.evaluation import ConvergenceCheck
            from .core.learning import seeds

            tw = load_map(cfg.convergence.test_map)
            chk = ConvergenceCheck.from_config(tw, encoder, make_task(cfg.task, tw, cfg), actions, cfg, seeds(seed)[2])
            ev = chk(greedy_policy(q))
            result["checks"] = [
                {
                    "robot_steps": steps,
                    "minutes": result["learning_minutes"],
                    "proper_steps": ev.proper_steps,
                    "converged": ev.converged,
                }
            ]
            result["converged"] = bool(ev.converged)
        meta = {
            "algo": "ttd-offline",
            "task": cfg.task,
            "seed": seed,
            "n_states": encoder.n_states,
            "n_actions": actions.n,
            "actions": {"angular_speeds": list(actions.angular_speeds), "linear_speed": actions.linear_speed},
            "config": to_mapping(cfg),
            "som": "som.npz (trained from the bags)" if train_som else str(som_path),
            "train_map": world.name,
            "test_map": cfg.convergence.test_map,
            "result": result,
            "offline": {
                "bags": per_bag,
                "passes": passes,
                "period": period,
                "recorded_states_checked": state_match[0],
                "recorded_states_equal": state_match[1],
            },
        }
        out = Path(out)
        artifacts.save(
            out,
            arrays,
            meta,
            som_file=som_path,
            overwrite=overwrite,
            extra_files={"metrics.json": (json.dumps(result, indent=2) + "\n").encode()},
        )
    for b in per_bag:
        print(
            f"{b['bag']}: {b['cycles']} cycles, {b['transitions']} transitions in {b['trajectories']} "
            f"trajectories ({b['teleports']} teleports, {b['gaps']} gaps, {b['incomplete']} incomplete cycles)"
        )
    if state_match[0]:
        print(f"encoder states equal to the recorded /state: {state_match[1]}/{state_match[0]}")
    chk = f"; check: {result['checks'][0]['proper_steps']} proper steps" if result["checks"] else ""
    print(
        f"learnt Q by TTD(λ,m) from {steps} transitions ({result['learning_minutes']:.1f} robot-minutes), "
        f"{passes} passes{chk} -> {out}/ (rlga evaluate {out})"
    )
    return result
