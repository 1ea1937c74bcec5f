"""Assembling a learning run from a LearningConfig: maps, simulator, encoder, task, learner, checks.

Headless runs, the learner node and the experiments all build their runs here, so a parameter means
the same thing everywhere. Random streams are split from one seed (numpy SeedSequence): learner,
training simulator and convergence checks each get their own, so e.g. changing the check interval
does not change what the learner does.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from . import artifacts
from .actions import ActionSet
from .baseline import TTDLearner
from .config import LearningConfig, to_mapping
from .env import ControlEnv
from .eval_maps import refuse_for_learning
from .evaluation import ConvergenceCheck
from .learner import Learner
from .learning_maps import MapRotation, is_list, load_learning_maps
from .maps import WorldMap, load_map
from .paths import config_dir
from .rlga import RLGALearner
from .session import LearningSession, SessionResult
from .simulator import Simulator
from .som import StateEncoder
from .tasks import Task, make_task


def resolve_som(name_or_path: str) -> Path:
    """A bare name ('wall_following') means ``config/som/<name>.npz``; anything else is a path."""
    p = Path(name_or_path)
    if p.suffix == ".npz" or len(p.parts) > 1:
        return p
    return config_dir() / "som" / f"{name_or_path}.npz"


def seeds(seed: int) -> tuple[int, int, int]:
    """(learner, training simulator, convergence checks) seeds derived from one run seed."""
    ss = np.random.SeedSequence(seed).spawn(3)
    return tuple(int(s.generate_state(1)[0]) for s in ss)


def make_learner(cfg: LearningConfig, n_states: int, n_actions: int, task: Task, rng: np.random.Generator) -> Learner:
    if cfg.algo == "rlga":
        return RLGALearner(n_states, n_actions, task, cfg.ttd, cfg.rlga, rng, cfg.replay.used_by(cfg.algo))
    if cfg.algo == "ttd":
        return TTDLearner(n_states, n_actions, task, cfg.ttd, cfg.baseline, rng, cfg.replay.used_by(cfg.algo))
    raise ValueError(f"unknown algo {cfg.algo!r}")


@dataclass
class LearningRun:
    cfg: LearningConfig
    seed: int
    world: WorldMap
    test_world: WorldMap
    encoder: StateEncoder
    som_path: Path
    actions: ActionSet
    task: Task
    learner: Learner
    check: ConvergenceCheck
    session: LearningSession
    worlds: tuple[WorldMap, ...] = ()
    """Every learning map (``train_map: a,b,...``); ``world`` is the first. Empty: just ``world``."""

    @property
    def train_map_name(self) -> str:
        """The learning map's name, or the names joined by ',' with several."""
        return ",".join(w.name for w in self.worlds) if len(self.worlds) > 1 else self.world.name

    def map_steps(self) -> dict[str, int]:
        """Several learning maps: robot steps spent in each (where the learning time went)."""
        steps = self.task.account(self.session.robot_steps)
        return {w.name: n for w, n in zip(self.worlds, steps)}

    def make_env(self) -> ControlEnv:
        """The headless training environment (the node graph replaces this with ROS topics)."""
        sim = Simulator(self.world, self.cfg.robot, self.cfg.sonar, seed=seeds(self.seed)[1])
        return ControlEnv(sim, self.encoder, self.task, self.actions)

    @property
    def compiled(self) -> bool:
        """The training loop runs in the kernels (``learning.backend: compiled``): no pymunk environment."""
        return self.cfg.learning.backend == "compiled"

    def run(self, progress: Callable[[LearningSession], None] | None = None) -> SessionResult:
        return self.session.run(None if self.compiled else self.make_env(), progress)

    @property
    def run_id(self) -> str:
        """Names this deterministic run (configuration, seed, encoder): saves of one run share it."""
        if not hasattr(self, "_run_id"):
            config = to_mapping(self.cfg)
            if self.cfg.learning.backend == "reference":
                config.pop("learning", None)  # the default loop: run ids from before the switch still hold
            if not self.cfg.replay.used_by(self.cfg.algo).buffer_steps:
                config.pop("replay", None)  # replay off: run ids from before the option still hold
            doc = json.dumps(
                {"config": config, "seed": self.seed, "som_sha256": artifacts.sha256(self.som_path)},
                sort_keys=True,
                default=str,
            )
            self._run_id = hashlib.sha256(doc.encode()).hexdigest()[:16]
        return self._run_id

    def meta(self) -> dict:
        res = self.session.result()
        return {
            "algo": self.cfg.algo,
            "task": self.cfg.task,
            "seed": self.seed,
            "run_id": self.run_id,
            "n_states": self.encoder.n_states,
            "n_actions": self.actions.n,
            "actions": {"angular_speeds": list(self.actions.angular_speeds), "linear_speed": self.actions.linear_speed},
            "config": to_mapping(self.cfg),
            "som": str(self.som_path),
            "train_map": self.train_map_name,
            **({"map_steps": self.map_steps()} if len(self.worlds) > 1 else {}),
            "test_map": self.test_world.name,
            "result": res.to_dict(),
        }

    def arrays(self) -> dict[str, np.ndarray]:
        d = self.learner.state_dict()
        d["steady_vector"] = (
            self.learner.steady_vector() if self.learner.transitions.visits.sum() else np.zeros(self.encoder.n_states)
        )
        d["negative_flags"] = np.frombuffer(bytes(self.session.negative_flags), dtype=np.uint8).copy()
        return d

    def save(self, out_dir: str | Path, extra_files: dict[str, bytes] | None = None, overwrite: bool = False) -> Path:
        """One atomic artefact unit (``extra_files`` e.g. metrics.json included); refuses to replace a
        better policy unless ``overwrite`` (:func:`.artifacts.check_replace`)."""
        return artifacts.save(
            out_dir, self.arrays(), self.meta(), som_file=self.som_path, extra_files=extra_files, overwrite=overwrite
        )


def build_run(cfg: LearningConfig, seed: int, on_check=None) -> LearningRun:
    som_path = resolve_som(cfg.som)
    encoder = StateEncoder.load(som_path)
    worlds = load_learning_maps(cfg.train_map)
    world = worlds[0]
    test_world = refuse_for_learning(load_map(cfg.convergence.test_map), "convergence.test_map")
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    if is_list(cfg.train_map):  # several learning maps: the robot moves on at every restart
        task = MapRotation([make_task(cfg.task, w, cfg) for w in worlds], worlds)
    else:
        task = make_task(cfg.task, world, cfg)
    test_task = make_task(cfg.task, test_world, cfg)
    s_learn, s_sim, s_check = seeds(seed)
    learner = make_learner(cfg, encoder.n_states, actions.n, task, np.random.default_rng(s_learn))
    check = ConvergenceCheck.from_config(test_world, encoder, test_task, actions, cfg, s_check)
    if cfg.learning.backend == "compiled":
        from .compiled_learning import CompiledSession, refuse_unsupported

        refuse_unsupported(cfg)  # before anything is built
        run = LearningRun(cfg, seed, world, test_world, encoder, som_path, actions, task, learner, check, None, worlds)
        run.session = CompiledSession(run, s_sim, on_check=on_check)
        return run
    session = LearningSession(
        learner, check, cfg.convergence, control_period=cfg.robot.control_period, on_check=on_check
    )
    return LearningRun(cfg, seed, world, test_world, encoder, som_path, actions, task, learner, check, session, worlds)


def warm_up_compiled(algos: tuple[str, ...] = ("ttd", "rlga"), reactive: bool = True) -> float:
    """Compile (or load from the cache) the compiled learning loop's kernels once: a short run of each of
    ``algos`` with ``learning.backend: compiled``, and (``reactive``) the reactive follower's rollout (the
    experiments' compiled path); returns the seconds it took."""
    import dataclasses
    import time

    t0 = time.perf_counter()
    for algo in algos:
        cfg = LearningConfig(algo=algo)
        cfg = dataclasses.replace(
            cfg,
            learning=dataclasses.replace(cfg.learning, backend="compiled"),
            convergence=dataclasses.replace(cfg.convergence, budget_minutes=1.5, check_every_steps=100),
        )
        run = build_run(cfg, 1)
        run.run()
    if not reactive:
        return time.perf_counter() - t0
    from .evaluation import Rollouts
    from .reactive import reactive_policy

    follower = reactive_policy(run.actions)
    follower.compiled_rollouts = True  # the experiments' reactive row on the compiled path
    Rollouts(run.test_world, run.encoder, run.check.task, run.actions, cfg.robot, cfg.sonar, "compiled").run(
        follower, run.test_world.starts[0], 1, 5
    )
    return time.perf_counter() - t0
