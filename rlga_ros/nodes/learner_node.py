"""``learner``: a core learning run (``core.learning.build_run``, as ``rlga learn``) driven over ROS.

The run's :class:`~rlga_ros.core.session.LearningSession` is stepped exactly like
``LearningSession.run`` steps it headless, with ROS in place of ``ControlEnv.apply``:

1. wait until ``cmd_vel``/``initialpose`` have subscribers and ``state``/``sonar``/``bumper``/``odom``
   have publishers (nothing is lost at start-up), then issue ``session.pending``;
2. ``Act(a)`` → ``cmd_vel`` Twist from ``run.actions.command(a)``; ``Teleport(p)`` → ``initialpose``
   with the quaternion of ``p.theta`` (``core.wire.yaw_to_quaternion``);
3. the answer is the first complete cycle (16 ranges + bumper + odom + state, gathered by stamp) whose
   stamp is newer than every stamp seen when the command was issued (the sim's start-up cycle has
   stamp 0 and never answers). It becomes a :class:`~rlga_ros.core.simulator.SensorFrame` (pose from
   odom via ``wire.quaternion_to_yaw``, float32 ranges as float64) and
   ``core.env.make_observation(frame, state, task)``; ``session.observe(obs)`` gives the next command.

With a lock-step ``sim`` seeded ``core.learning.seeds(seed)[1]`` this is the headless run, value for
value, so the Q-table is identical (test/test_nodes_determinism.py). Artefacts (``run.save``, atomic)
are written on convergence/budget end, every ``save_every_s`` wall seconds, on ``~/save`` and on
shutdown (SIGINT/SIGTERM), never over a better policy unless ``overwrite``. ``out_dir/checkpoint.json``
is written every ``checkpoint_every`` answered commands and with each save; ``resume:=true`` rebuilds
that run, re-executes it headless to the checkpoint, verifies it (``core.checkpoint``) and continues
from the sim's current cycle (a sim started with ``resume:=out_dir`` continues bit for bit).
"""

from __future__ import annotations

import functools
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PoseWithCovarianceStamped, Twist
from nav_msgs.msg import Odometry
from rclpy.clock import Clock, ClockType
from rclpy.serialization import serialize_message
from sensor_msgs.msg import JointState, Range
from std_srvs.srv import Trigger

from ..core import artifacts, cdr, checkpoint, contract
from ..core import exit_codes as ec
from ..core.config import LearningConfig, learning_config_from_mapping, param
from ..core.env import make_observation
from ..core.learning import build_run, seeds
from ..core.learning_maps import is_list
from ..core.protocol import Act, Teleport
from ..core.simulator import SensorFrame
from ..progress import ProgressLine, describe
from . import diagnostics as diag
from . import messages, parameters, spinning
from .encoder_node import check_sonar_params, load_encoder, sonar_input_topic, subscribe_sonars


@dataclass(frozen=True)
class LearnerNodeParams:
    """The learner node's own parameters (the learning ones are every LearningConfig field, dotted)."""

    seed: int = param(
        1, "run seed, as `rlga learn --seed` (the sim needs seed core.learning.seeds(seed)[1])", 0, 2**63 - 1
    )
    out_dir: str = param("runs/ros-learn", "artefact directory (policy.npz, meta.json, som.npz, metrics.json)")
    save_every_s: float = param(60.0, "also save every this many wall seconds (0 = only at the end)", 0.0, 1e6)
    mode: str = param(
        "lockstep", "lockstep (deterministic, one cycle per command) or realtime", choices=("realtime", "lockstep")
    )
    exit_on_done: bool = param(True, "exit (code 0) once learning has ended (converged or budget)")
    sensor_qos: str = param(
        "auto",
        "auto (reliable in lockstep, sensor_data in realtime), sensor_data or reliable",
        choices=("auto", "sensor_data", "reliable"),
    )
    sonar_layout: str = param(
        "single_topic", "single_topic, per_topic or scan (as the sim's)", choices=("single_topic", "per_topic", "scan")
    )
    sonar_topic: str = param("sonar", "sonar topic (single_topic) or prefix (per_topic, scan)")
    sonar_frame_format: str = param(contract.SONAR_FRAME_FORMAT, "frame_id of transducer i, as a %-format of i")
    sonar_frame_ids: tuple[str, ...] = param(("",), "explicit 16 frame_ids ([''] = use sonar_frame_format)")
    status_every_s: float = param(1.0, "publish learner/status every this many wall seconds", 0.01, 3600.0)
    settle_s: float = param(0.3, "after all endpoints matched, wait this long before the first command", 0.0, 60.0)
    answer_timeout_s: float = param(10.0, "warn when a command has no answer after this many wall seconds", 0.1, 3600.0)
    wait_for_recorder: bool = param(
        False,
        "also wait until a recorder (nodes/recorder_node.py) has matched every "
        "topic and our commands (`rlga launch --record` sets it)",
    )
    resume: bool = param(
        False,
        "continue the run checkpointed in out_dir (re-executed headless, verified bit for "
        "bit; the sim needs resume:=out_dir for a bit-identical continuation)",
    )
    checkpoint_every: int = param(
        1000, "write out_dir/checkpoint.json every this many answered commands (0 = only with each save)", 0, 10**9
    )
    overwrite: bool = param(False, "let saves replace a converged or better policy in out_dir")


OFFLINE_MOVED = {
    k: "offline learning from bags is the offline_learner node (ros2 run rlga_ros offline_learner "
    '--ros-args -p "bag:=[...]" ...) or `rlga learn-offline`'
    for k in ("bag", "offline_passes", "offline_train_som")
}
"""The offline mode's parameters of earlier versions: refused with a pointer instead of being ignored."""


def _build_learning(nested: dict) -> LearningConfig:
    """The learning parameters plus the files they name: start-up and runtime refuse the same values."""
    cfg = learning_config_from_mapping(nested)
    if cfg.learning.backend != "reference":
        raise parameters.ParamError(
            f"parameter learning.backend: {cfg.learning.backend!r} runs the simulator inside the learner; "
            f"the node graph learns over topics with 'reference' only"
        )
    load_encoder(cfg.som)  # the SOM file must load (ParamError "parameter som: ...")
    if is_list(cfg.train_map):
        raise parameters.ParamError(
            f"parameter train_map: {cfg.train_map!r} names several maps; the simulator node holds one map, "
            f"so the node graph learns in one (several learning maps: `rlga learn`, headless)"
        )
    world = parameters.load_map_param(cfg.train_map, "train_map")
    test = parameters.load_map_param(cfg.convergence.test_map, "convergence.test_map")
    if cfg.convergence.test_start >= len(test.starts):
        raise parameters.ParamError(
            f"parameter convergence.test_start: {cfg.convergence.test_start} outside the "
            f"{len(test.starts)} start poses of map {test.name!r}"
        )
    if cfg.task == "door_traversal":
        for key, w in (("train_map", world), ("convergence.test_map", test)):
            if w.door is None:
                raise parameters.ParamError(f"parameter {key}: map {w.name!r} has no door (task door_traversal)")
    for key in ("close_sonars", "side_sonars"):
        bad = [i for i in getattr(cfg.wall_following, key) if i >= cfg.sonar.n_transducers]
        if bad:
            raise parameters.ParamError(
                f"parameter wall_following.{key}: sonar {bad[0]} beyond the {cfg.sonar.n_transducers} transducers"
            )
    return cfg


def _build_node(nested: dict) -> "LearnerNodeParams":
    p = parameters.config_from_nested(LearnerNodeParams, nested)
    check_sonar_params(p)
    return p


class LearnerNode(spinning.ShellNode):
    def __init__(self, **kwargs):
        super().__init__("learner", **kwargs)
        parameters.refuse_moved(self, {**parameters.MOVED, **OFFLINE_MOVED})
        lspecs = parameters.declare_config(self, LearningConfig(), runtime=())
        nspecs = parameters.declare_config(self, LearnerNodeParams(), runtime=())
        build_l, build_n = _build_learning, _build_node
        self.p = parameters.read_config(self, nspecs, build_n)
        self.cfg = parameters.read_config(self, lspecs, build_l)
        warn_restart = lambda _cfg: self.get_logger().warn(  # noqa: E731
            "learner parameters changed: the running learning run keeps its configuration; "
            "they take effect when the node restarts"
        )
        parameters.install_validator(self, lspecs, build_l, warn_restart)
        parameters.install_validator(self, nspecs, build_n, warn_restart)
        self.done = False
        self.out = Path(self.p.out_dir)
        self.resumed = self._resume() if self.p.resume else None
        if self.resumed is None:
            try:
                self.run = build_run(self.cfg, self.p.seed)
                artifacts.check_replace(self.out, self.run.meta(), self.p.overwrite, starting=True)
            except artifacts.ArtifactRefused as e:
                raise parameters.ParamError(f"out_dir: {e}") from None
            except (ValueError, OSError) as e:  # MapError, SomFileError, ConfigError are ValueErrors
                raise parameters.ParamError(f"cannot build the learning run: {e}") from None
        self.session = self.run.session
        n0 = self.resumed.doc["commands"] if self.resumed else 0
        self.ckpt = checkpoint.Checkpointer(
            self.run, self.out, self.p.checkpoint_every, commands=n0, written_by="learner node"
        )
        if self.resumed:
            self.ckpt.last_obs = self.resumed.last_obs
        elif self.p.checkpoint_every:
            try:
                self.ckpt.write()
            except OSError as e:  # reported like a failed save; learning goes on (and its saves fail)
                print(
                    f"[learner] ERROR: could not save artefacts to {self.out} (checkpoint): {e}",
                    file=sys.stderr,
                    flush=True,
                )
                self.ckpt.every = 0
        self._saved_steps: int | None = None  # robot steps at the last successful save
        self.period_ns = int(round(self.session.period * 1e9))

        qs = messages.sensor_qos(self.p.sensor_qos, self.p.mode)
        qc = messages.command_qos(self.p.mode)
        self.cmd_pub = self.create_publisher(Twist, "cmd_vel", qc)
        self._twist = cdr.Template("twist", serialize_message(messages.twist_msg(0.0, 0.0)))
        self.pose_pub = self.create_publisher(PoseWithCovarianceStamped, "initialpose", qc)
        self.status_pub = self.create_publisher(DiagnosticArray, "learner/status", 10)
        self.cycles = contract.StampAssembler(extras=("bumper", "odom", "state"))
        subscribe_sonars(self, self.p, qs, self.on_reading, self.on_ring, raw=True)
        sub = functools.partial(messages.subscribe_decoded, self)  # read from the bytes: core/cdr.py
        self.inputs = [
            sub(Range, "bumper", cdr.range_msg, self.on_bumper, qs),
            sub(Odometry, "odom", cdr.odometry, self.on_odom, qs),
            sub(JointState, "state", cdr.joint_state, self.on_state, qc),
        ]
        self.create_service(Trigger, "~/save", self.on_save)
        self._recorder_matched = False
        if self.p.wait_for_recorder:  # rlga_ros.nodes.recorder_node: latched True once it has matched every topic
            messages.subscribe_recorder_matched(self, self._on_recorder)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(self.p.status_every_s, self.publish_status, clock=steady)
        self._start_timer = self.create_timer(0.05, self.try_start, clock=steady)
        if self.p.save_every_s > 0:
            self.create_timer(self.p.save_every_s, lambda: self.save("periodic"), clock=steady)
        self.create_timer(1.0, self.check_stall, clock=steady)

        self.phase = "waiting for the graph"
        self.waiting = False  # a command is out and unanswered
        self.floor = 0  # stamps <= floor never answer (0: the sim's start-up cycle)
        self.answered = n0  # commands answered (a resumed run counts from its checkpoint)
        self.invalid = 0
        self.core_s = 0.0  # wall time inside session.observe (learner + convergence checks)
        self._matched_at = None
        self._issued_at = time.monotonic()
        self._stall_warned = False
        self._t_first = None
        self._first = None  # resume: (stamp, pose) of the sim's current cycle before the first command
        self.done = False
        self.bar = ProgressLine(self.cfg.convergence.budget_minutes, "robot-min")
        self._save_error = ""
        self._level = diag.OK  # of the last /diagnostics status; learner/status carries it too
        self._window = diag.Window()
        self._started_at = time.monotonic()
        self.diagnostics = diag.attach(self, self.diagnose)
        self.get_logger().info(
            f"learning {self.cfg.task} with {self.cfg.algo} (seed {self.p.seed}) in map {self.run.world.name!r}; "
            f"mode {self.p.mode}; a run identical to `rlga learn` needs sim map:={self.cfg.train_map} "
            f"seed:={seeds(self.p.seed)[1]} mode:=lockstep; artefacts -> {self.out}"
        )
        self.announce_ready(self.cfg.algo)

    def _warm_up(self) -> None:
        """Load the compiled judge's kernels (numba, from its cache) before the first command, not inside
        the first convergence check, where it stalled one lock-step cycle (~0.6 s of CPU; a first compile
        without a cache ~8 s). A throw-away judge of the run's own maps and arrays (the run's read-only
        state table is another numba type than a fresh one) runs 5 steps; the run's judge is not touched.
        After the readiness line: the launcher's ready wait is not held up."""
        from ..core import compiled

        ro = getattr(getattr(self.session, "check", None), "rollouts", None)
        if ro is None or ro.backend != "compiled" or not compiled.supports(ro.task, None):
            return
        t0, c0 = time.perf_counter(), time.process_time()
        try:
            judge = compiled.CompiledJudge(ro.world, ro.encoder, ro.task, ro.actions, ro.robot, ro.sonar)
            for record in (False, True):
                judge.run(np.zeros(judge.n_states, dtype=np.int64), ro.world.starts[0], 1, 5, record=record)
        except Exception as e:  # only a speed-up: the first check then loads the kernels itself
            self.get_logger().warn(f"could not load the compiled judge ahead of the first check: {e}")
            return
        self.get_logger().info(
            f"compiled judge loaded in {time.perf_counter() - t0:.2f} s wall, {time.process_time() - c0:.2f} s CPU"
        )

    def _resume(self):
        """``resume:=true``: rebuild the run of out_dir's checkpoint, re-execute it headless, verify it."""
        try:
            doc = checkpoint.read(self.out)
            diff = checkpoint.differences(doc, self.cfg, self.p.seed)
            if diff:
                raise checkpoint.CheckpointError(
                    f"{self.out / checkpoint.NAME} was written by a run with other "
                    f"parameters ({', '.join(diff[:8])}): start the learner with the "
                    f"same parameters (and --params-file) as that run"
                )
            if doc.get("finished"):
                raise checkpoint.CheckpointError(
                    f"{self.out / checkpoint.NAME}: that run already finished; nothing to resume"
                )
            r = checkpoint.resume(self.out)
        except checkpoint.CheckpointError as e:
            raise parameters.ParamError(f"resume: {e}") from None
        self.run = r.run
        self.get_logger().info(
            f"resumed from {self.out / checkpoint.NAME}: re-executed {doc['commands']} commands headless in "
            f"{r.replay_seconds:.1f} s wall ({r.replay_cpu_seconds:.1f} s CPU), identical to the checkpoint; "
            f"continuing at {r.run.session.minutes:.1f} robot-minutes"
        )
        return r

    # -- start-up --------------------------------------------------------------------------------
    def graph_ready(self) -> list[str]:
        """What is still missing before the first command can be sent (empty: ready)."""
        missing = []
        if self.cmd_pub.get_subscription_count() < 1:
            missing.append("cmd_vel subscriber")
        if self.pose_pub.get_subscription_count() < 1:
            missing.append("initialpose subscriber")
        for sub in self.inputs:
            if sub.get_publisher_count() < 1:
                missing.append(f"{sub.topic_name} publisher")
        topic = self.resolve_topic_name(sonar_input_topic(self.p))
        if self.count_publishers(topic) < 1:
            missing.append(f"{topic} publisher")
        if self.count_subscribers(topic) < 2:  # us and the encoder
            missing.append(f"{topic} subscriber (encoder)")
        if self.p.wait_for_recorder and not (
            self._recorder_matched
            and self.cmd_pub.get_subscription_count() >= 2
            and self.pose_pub.get_subscription_count() >= 2
        ):
            missing.append("recorder (recorder/matched, cmd_vel and initialpose subscriptions)")
        return missing

    def _on_recorder(self, matched: bool) -> None:
        self._recorder_matched = matched

    def try_start(self) -> None:
        if self.graph_ready() or (self.resumed and self.resumed.last_obs is not None and self._first is None):
            self._matched_at = None
            return
        now = time.monotonic()
        if self._matched_at is None:
            self._matched_at = now
        if now - self._matched_at < self.p.settle_s:
            return
        self._start_timer.cancel()
        self._warm_up()
        self.phase = "learning"
        self._t_first = now = time.monotonic()
        self.get_logger().info("graph ready: sending the first command")
        if self.resumed and self.resumed.last_obs is not None and self._first is not None:
            ns, pose = self._first
            self.floor = max(self.floor, ns)  # the sim's current cycle never answers
            if pose == self.resumed.last_obs.frame.pose and ns == self.answered * self.period_ns:
                self.get_logger().info(
                    "the sim is at the checkpoint (same cycle as the re-executed run): continuing bit for bit"
                )
            else:
                self.get_logger().warn(
                    f"the sim's current cycle (stamp {ns * 1e-9:.1f} s) is not the checkpoint's: "
                    f"learning continues from the restored learner, but not bit for bit as the checkpointed run "
                    f"(a lock-step sim needs resume:={self.out})"
                )
        if self.session.pending is None:
            self.on_finished()
            return
        self.issue(self.session.pending)

    # -- the command loop ------------------------------------------------------------------------
    def issue(self, cmd) -> None:
        newest = max(self.cycles.pending, default=-1)
        self.floor = max(self.floor, self.cycles.last_ns, newest)
        self.cycles.forget_through(self.floor)  # cycles it never waits for are not "dropped"
        self.waiting = True
        self._issued_at = time.monotonic()
        self._stall_warned = False
        if isinstance(cmd, Act):
            v, w = self.run.actions.command(cmd.action)
            self._twist.floats("twist", (float(v), 0.0, 0.0, 0.0, 0.0, float(w)), "d")  # core/cdr.py template
            self.cmd_pub.publish(self._twist.bytes())
        elif isinstance(cmd, Teleport):
            self.pose_pub.publish(messages.initialpose_msg(cmd.pose))
        else:
            raise TypeError(f"unknown command {cmd!r}")

    def on_reading(self, ns: int, index: int, value: float) -> None:
        self.consume(self.cycles.add_range(ns, index, value))

    def on_ring(self, ns: int, values: list[float]) -> None:
        for cyc in self.cycles.add_ring(ns, values):
            self.consume(cyc)

    def on_bumper(self, msg: Range) -> None:
        self.consume(contract.add_extra(self.cycles, msg, "bumper", contract.bumper_pressed(msg)))

    def on_odom(self, msg: Odometry) -> None:
        value = contract.odom_value(msg)
        if self.resumed and self.phase == "waiting for the graph":  # resume: the sim's current cycle
            self._first = (contract.stamp_ns(msg.header.stamp), value[0])
        self.consume(contract.add_extra(self.cycles, msg, "odom", value))

    def on_state(self, msg: JointState) -> None:
        s = contract.state_of(msg)
        if s is None or s >= self.run.encoder.n_states:
            self.get_logger().warn(f"ignoring malformed state message {list(msg.name)} {list(msg.position)}")
            return
        self.consume(contract.add_extra(self.cycles, msg, "state", s))

    def consume(self, cyc) -> None:
        if cyc is None or not self.waiting or cyc.ns <= self.floor:
            return
        if np.isnan(cyc.ranges).any():
            self.invalid += 1
            self.get_logger().warn(f"cycle at {cyc.ns * 1e-9:.3f} s has NaN readings: waiting for the next one")
            return
        obs = self._observation(cyc)
        self.waiting = False
        self.floor = cyc.ns
        self.answered += 1
        t0 = time.perf_counter()
        cmd = self.session.observe(obs)
        self.ckpt.observed(obs)
        self.core_s += time.perf_counter() - t0
        if self.bar.due():  # the text only when it is written (every 2 s; not every cycle)
            self.bar.update(self.session.minutes, describe(self.session))
        if cmd is None:
            self.on_finished()
        else:
            self.issue(cmd)

    def _observation(self, cyc):
        pose, velocity = cyc.extras["odom"]
        frame = SensorFrame(
            step=cyc.ns // self.period_ns,
            time=cyc.ns * 1e-9,
            pose=pose,
            ranges=cyc.ranges,
            bumper=bool(cyc.extras["bumper"]),
            velocity=velocity,
        )
        return make_observation(frame, int(cyc.extras["state"]), self.run.task)

    # -- the end ---------------------------------------------------------------------------------
    def on_finished(self) -> None:
        self.done = True
        res = self.session.result()
        self.phase = "converged" if res.converged else "budget exhausted"
        wall = max(1e-9, time.monotonic() - (self._t_first or time.monotonic()))
        rate, graph_rate = self.answered / wall, self.answered / max(1e-9, wall - self.core_s)
        self.bar.update(res.learning_minutes, describe(self.session), force=True)
        self.bar.close(
            f"{'converged' if res.converged else 'did NOT converge'} after "
            f"{res.learning_minutes:.1f} robot-minutes ({res.learning_steps} steps); "
            f"{self.answered} cycles at {rate:.0f} cycles/s ({graph_rate:.0f} cycles/s without the "
            f"{self.core_s:.1f} s spent in the learner and its convergence checks)"
        )
        saved = self.save("finished")
        self.result_code = ec.FAILURE if saved is None else ec.learning(res.converged)  # a lost result is a failure
        if saved is not None:
            self.plot_curve()
        self.diagnostics.publish()
        self.publish_status()
        if self.p.exit_on_done:
            self.create_timer(0.3, lambda: self.finish(self.result_code), clock=Clock(clock_type=ClockType.STEADY_TIME))

    def save(self, why: str, force: bool = False) -> Path | None:
        """Write the artefacts atomically; periodic and shutdown saves skip when nothing was learnt since
        the last successful save (the service always writes)."""
        if not force and self._saved_steps == self.session.robot_steps:
            return self.out
        try:
            res = self.session.result().to_dict()
            res["ros"] = {"cycles": self.answered, "dropped_cycles": self.cycles.dropped, "mode": self.p.mode}
            self.run.save(
                self.out,
                extra_files={"metrics.json": (json.dumps(res, indent=2) + "\n").encode()},
                overwrite=self.p.overwrite,
            )
            self.ckpt.write(finished=self.done)
        except (OSError, artifacts.ArtifactError) as e:
            print(f"[learner] ERROR: could not save artefacts to {self.out} ({why}): {e}", file=sys.stderr, flush=True)
            self._save_error = f"could not save to {self.out}: {e}"
            return None
        self._save_error = ""
        self._saved_steps = self.session.robot_steps
        print(f"[learner] saved {self.out} ({why}, {self.session.robot_steps} robot steps)", flush=True)
        return self.out

    def plot_curve(self) -> None:
        """``learning_curve.png`` beside the artefacts (skipped with a note without matplotlib)."""
        try:
            from ..plotting import plot_run_curve

            res = self.session.result().to_dict()
            path = plot_run_curve(
                self.out,
                res,
                self.session.negative_flags,
                self.session.period,
                self.cfg.convergence.steps,
                f"{self.cfg.task}, {self.cfg.algo} seed {self.p.seed}",
            )
        except (ImportError, RuntimeError, OSError) as e:  # matplotlib missing, disk full: the artefacts are saved
            print(f"[learner] no learning curve: {e}", flush=True)
            return
        print(f"[learner] wrote {path}", flush=True)

    def on_save(self, request, response):
        path = self.save("service", force=True)
        response.success = path is not None
        response.message = str(path) if path else f"could not save to {self.out}"
        return response

    def check_stall(self) -> None:
        if self.waiting and not self._stall_warned and time.monotonic() - self._issued_at > self.p.answer_timeout_s:
            self._stall_warned = True
            self.get_logger().warn(
                f"no answer to {self.session.pending!r} after {self.p.answer_timeout_s} s; missing: "
                f"{self.graph_ready() or 'nothing'}; cycles: {self.cycles.complete} complete, "
                f"{self.cycles.dropped} dropped, {len(self.cycles.pending)} pending"
            )

    def publish_status(self) -> None:
        s, st = self.session, self.session.learner.stats
        last = s.checks[-1] if s.checks else None
        values = {
            "phase": self.phase if self.phase != "learning" else st.phase,
            "robot_minutes": f"{s.minutes:.2f}",
            "robot_steps": s.robot_steps,
            "negatives": st.negatives,
            "local_problems": st.local_problems,
            "generations": st.generations,
            "population": st.population,
            "locked": st.locked_states,
            "active": st.active_states,
            "last_check": f"{last.proper_steps}/{s.p.steps}" if last else "none",
            "converged": s.converged,
            "cycles": self.answered,
            "dropped_cycles": self.cycles.dropped,
        }
        status = DiagnosticStatus(
            level=self._level,
            name=f"{self.get_name()}: {self.cfg.algo}",
            hardware_id="rlga_ros",
            message=describe(s),
            values=[KeyValue(key=k, value=str(v)) for k, v in values.items()],
        )
        arr = DiagnosticArray(status=[status])
        arr.header.stamp = self.get_clock().now().to_msg()
        self.status_pub.publish(arr)

    def diagnose(self) -> diag.Report:
        """WARN while the graph is not ready or a command goes unanswered for answer_timeout_s, on dropped
        cycles in the window, and when learning ended without convergence; ERROR when saving failed."""
        s, st = self.session, self.session.learner.stats
        last = s.checks[-1] if s.checks else None
        r = diag.Report(
            message=describe(s),
            values={
                "phase": self.phase if self.phase != "learning" else st.phase,
                "robot_minutes": round(s.minutes, 3),
                "robot_steps": s.robot_steps,
                "negatives": st.negatives,
                "local_problems": st.local_problems,
                "generations": st.generations,
                "population": st.population,
                "locked": st.locked_states,
                "active": st.active_states,
                "checks": len(s.checks),
                "converged": bool(s.converged),
                "cycles": self.answered,
                "dropped_cycles": self.cycles.dropped,
                "budget_minutes": self.cfg.convergence.budget_minutes,
            },
        )
        if last is not None:
            r.values.update(last_check_proper_steps=last.proper_steps, last_check_steps=s.p.steps)
        now = time.monotonic()
        if self.phase == "waiting for the graph" and now - self._started_at > self.p.answer_timeout_s:
            r.worse(diag.WARN, f"waiting for the graph: missing {', '.join(self.graph_ready()) or 'nothing'}")
        if self.waiting and now - self._issued_at > self.p.answer_timeout_s:
            r.worse(diag.WARN, f"stalled: no answer to the last command for {now - self._issued_at:.0f} s")
        d = int(self._window.delta("dropped", self.cycles.dropped))
        if d:
            r.worse(diag.WARN, f"{d} incomplete cycles dropped")
        if self.done and not s.converged:
            r.worse(diag.WARN, "budget exhausted without convergence")
        if self._save_error:
            r.worse(diag.ERROR, self._save_error)
        self._level = r.level
        return r

    def interrupt_code(self) -> int:
        """Stopped while learning: INTERRUPTED; after the end: the run's verdict."""
        return getattr(self, "result_code", ec.OK) if self.done else ec.INTERRUPTED

    def close(self) -> bool:
        if not self.done:
            return self.save("shutdown") is not None
        return True


def main(args=None) -> int:
    return spinning.spin_main(lambda: LearnerNode(), args, prog="learner")


if __name__ == "__main__":
    sys.exit(main())
