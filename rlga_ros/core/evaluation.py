"""Running a fixed (greedy) policy in a map and judging whether it controls the robot properly.

The convergence rule of the paper: the greedy policy controls the robot properly for 10 minutes of
robot time (2000 steps of 0.3 s) in the test map, a map it never learnt in. "Properly" is the task's
own rule (:class:`~rlga_ros.core.tasks.ProperControl`): no run of ``failure_negatives`` consecutive
negative reinforcements; in an episodic task (door traversal) every attempt must also succeed within
``episode_steps``, after which the robot starts again at a sampled start pose.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import compiled
from .actions import ActionSet
from .env import ControlEnv
from .maps import Pose, WorldMap
from .protocol import Act, Observation, Teleport
from .simulator import RobotConfig, Simulator
from .sonar import SonarConfig
from .tasks import ProperControl, Task


@dataclass
class EvalResult:
    steps: int                       # steps run
    proper_steps: int                # steps before control failed (== steps when it never failed)
    failed: bool
    negatives: int
    episodes: int                    # successful episodes (episodic tasks)
    poses: np.ndarray | None = None  # (steps+1, 3) x, y, theta when recorded
    ranges: np.ndarray | None = None # (steps+1, 16) when recorded
    states: np.ndarray | None = None
    failure_reason: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return not self.failed


def run_policy(policy: np.ndarray | Callable[[Observation], int], env: ControlEnv, task: Task, steps: int, start: Pose,
               rng: np.random.Generator, record: bool = False, stop_on_failure: bool = True) -> EvalResult:
    """Drive ``env`` with ``policy`` from ``start`` for up to ``steps`` control steps.

    ``policy`` is a state → action table (indexed by the SOM state), or a callable that takes the
    :class:`~rlga_ros.core.protocol.Observation` and returns an action (e.g. a network on the raw readings).
    """
    act = policy if callable(policy) else (lambda o: policy[o.state])
    obs = env.apply(Teleport(start))
    pc = ProperControl(task.failure_negatives)
    limit = task.episode_steps
    poses, ranges, states = [], [], []

    def rec(o):
        if record:
            p = o.frame.pose
            poses.append((p.x, p.y, p.theta))
            ranges.append(o.frame.ranges.copy())
            states.append(o.state)

    rec(obs)
    negatives = episodes = ep_steps = 0
    proper, failed, reason = steps, False, ""
    for k in range(steps):
        obs = env.apply(Act(int(act(obs))))
        rec(obs)
        ep_steps += 1
        negatives += obs.reward < 0
        if pc.update(obs.reward) and not failed:
            failed, proper, reason = True, k + 1 - pc.limit, "local problem"
        elif obs.done:
            episodes += 1
            obs = env.apply(Teleport(task.sample_start(rng)))
            pc.reset()
            ep_steps = 0
        elif limit is not None and ep_steps >= limit and not failed:
            failed, proper, reason = True, k + 1, "episode timeout"
        if failed and stop_on_failure:
            steps = k + 1
            break
    res = EvalResult(steps=steps, proper_steps=proper, failed=failed, negatives=int(negatives),
                     episodes=episodes, failure_reason=reason)
    if record:
        res.poses, res.ranges, res.states = np.array(poses), np.array(ranges), np.array(states, dtype=np.int64)
    return res


class Rollouts:
    """One greedy judging run, on the pymunk reference or in the compiled kernels (``convergence.rollouts``).

    The convergence check, :func:`~rlga_ros.core.assessment.assess` and ``rlga compare``'s fresh re-tests
    all make their runs here: ``backend='pymunk'`` is :func:`run_policy` in a fresh
    :class:`~rlga_ros.core.simulator.Simulator` (the reference); ``'compiled'`` is
    :class:`~rlga_ros.core.compiled.CompiledJudge` (same model and stop rule, its own noise stream),
    which falls back to pymunk where the kernels do not apply (door traversal, callable policies).
    """

    def __init__(self, world: WorldMap, encoder, task, actions, robot: RobotConfig | None = None,
                 sonar: SonarConfig | None = None, backend: str = "pymunk"):
        if backend not in compiled.BACKENDS:
            raise ValueError(f"rollouts backend must be one of {compiled.BACKENDS}, got {backend!r}")
        if backend == "compiled":
            compiled.require_numba()
        self.world, self.encoder, self.task, self.actions = world, encoder, task, actions
        self.robot, self.sonar = robot or RobotConfig(), sonar or SonarConfig()
        self.backend = backend
        self._judge: compiled.CompiledJudge | None = None

    def uses_compiled(self, policy) -> bool:
        return self.backend == "compiled" and compiled.supports(self.task, policy)

    def run(self, policy, start: Pose, seed: int, steps: int, sampler: np.random.Generator | None = None,
            record: bool = False) -> EvalResult:
        """``steps`` greedy steps from ``start`` with sonar noise seeded by ``seed``, stopped at the first
        failure; ``sampler`` draws episodic restarts (pymunk path; default ``default_rng(seed)``).
        ``extra['end']`` is the final (x, y, theta), ``extra['backend']`` the path taken."""
        if self.uses_compiled(policy):
            if self._judge is None:
                self._judge = compiled.CompiledJudge(self.world, self.encoder, self.task, self.actions,
                                                     self.robot, self.sonar)
            r = self._judge.run(policy, start, seed, steps, record)
            res = EvalResult(steps=r.steps, proper_steps=r.proper_steps, failed=r.failed, negatives=r.negatives,
                             episodes=0, failure_reason="local problem" if r.failed else "")
            if record:
                res.poses, res.ranges, res.states = r.poses, r.ranges, r.states
            res.extra.update(end=r.end, backend="compiled")
            return res
        sim = Simulator(self.world, self.robot, self.sonar, seed=seed)
        env = ControlEnv(sim, self.encoder, self.task, self.actions)
        res = run_policy(policy, env, self.task, steps, start,
                         np.random.default_rng(seed) if sampler is None else sampler, record)
        p = sim.pose
        res.extra.update(end=(p.x, p.y, p.theta), backend="pymunk")
        return res


class ConvergenceCheck:
    """Judges the greedy policy in a private simulator of the test map (not robot learning time).

    Two rules (``convergence.rule``):

    - ``'paper'``: ``runs`` run(s) of ``steps`` from ``test_start`` (and the next starts), all proper. One
      noisy 10-minute run retried every 200 learning steps is mostly a lucky draw: converged RL-GA
      policies passed the very same test again in 5 of 120 fresh repeats (docs/LEARNING.md).
    - ``'certified'`` (default): a *screen* of one run from the next start pose in turn (call k uses start
      k mod n, so every part of the map is screened), then, only if it is proper, a *certificate* of
      ``rounds`` fresh-noise runs from *every* start pose (the screen counts as one of them), in a fixed
      order, stopping at the first failure. Every run has its own noise seed, never reused by another call.
      Most checks fail during the screen, so the certificate costs CPU only when it has a chance; robot
      learning time is never charged for checks under either rule.
    """

    def __init__(self, world: WorldMap, encoder, task: Task, actions: ActionSet, steps: int, start_index: int,
                 seed: int, runs: int = 1, sim_kwargs: dict | None = None, rule: str = "paper", rounds: int = 2,
                 rollouts: str = "pymunk"):
        if not 0 <= start_index < len(world.starts):
            raise ValueError(f"convergence.test_start {start_index} outside the {len(world.starts)} starts of "
                             f"map {world.name!r}")
        if rule not in ("paper", "certified"):
            raise ValueError(f"convergence.rule must be 'paper' or 'certified', got {rule!r}")
        self.world, self.encoder, self.task, self.actions = world, encoder, task, actions
        self.steps, self.seed, self.runs, self.rule, self.rounds = steps, seed, runs, rule, rounds
        self.start_index = start_index
        self.starts = [world.starts[(start_index + i) % len(world.starts)] for i in range(runs)]
        self.sim_kwargs = sim_kwargs or {}
        self.calls = 0
        self.rollouts = Rollouts(world, encoder, task, actions, self.sim_kwargs.get("robot"),
                                 self.sim_kwargs.get("sonar"), rollouts)

    @classmethod
    def from_config(cls, world: WorldMap, encoder, task: Task, actions: ActionSet, cfg, seed: int
                    ) -> "ConvergenceCheck":
        """The judge a LearningConfig describes (``cfg.convergence``, robot and sonar models)."""
        c = cfg.convergence
        return cls(world, encoder, task, actions, c.steps, c.test_start, seed, c.runs,
                   sim_kwargs={"robot": cfg.robot, "sonar": cfg.sonar}, rule=c.rule, rounds=c.rounds,
                   rollouts=c.rollouts)

    @property
    def certificate_runs(self) -> int:
        """Runs a policy must pass in one call to converge."""
        return self.rounds * len(self.world.starts) if self.rule == "certified" else len(self.starts)

    def plan(self, call: int) -> list[tuple[Pose, int]]:
        """(start pose, noise seed) of every run of call number ``call``, in the order they are run."""
        if self.rule == "paper":
            out = []
            for i, start in enumerate(self.starts):
                seed = self.seed * 1_000_003 + call if i == 0 else \
                    int(np.random.SeedSequence([self.seed, call, i]).generate_state(1)[0])
                out.append((start, seed))
            return out
        n = len(self.world.starts)
        first = (self.start_index + call) % n
        order = [(first, 0)] + [(i, r) for r in range(self.rounds) for i in range(n) if (i, r) != (first, 0)]
        return [(self.world.starts[i], int(np.random.SeedSequence([self.seed, 7, call, j]).generate_state(1)[0]))
                for j, (i, r) in enumerate(order)]

    def replay_last(self, policy: np.ndarray, record: bool = True) -> EvalResult:
        """Run the most recent check again with the same seeds (e.g. recorded, to plot what was judged)."""
        self.calls = max(0, self.calls - 1)
        return self(policy, record)

    def __call__(self, policy: np.ndarray, record: bool = False) -> EvalResult:
        """Judge ``policy``: the first failing run is returned (the others are skipped), else the last run.
        ``extra['runs']`` / ``extra['passed']`` say how far the call got."""
        call = self.calls
        self.calls += 1
        res = None
        plan = self.plan(call)
        passed = 0
        for start, seed in plan:
            res = self.rollouts.run(policy, start, seed, self.steps, record=record)
            if res.failed:
                break
            passed += 1
        res.extra.update(runs=passed + int(res.failed), passed=passed, required=len(plan))
        return res
