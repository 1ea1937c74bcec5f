"""Running a fixed (greedy) policy in a map and judging whether it controls the robot properly.

The convergence rule of the paper: the greedy policy controls the robot properly for 10 minutes of
robot time (2000 steps of 0.3 s) in the test map, a map it never learnt in. "Properly" is the task's
own rule (:class:`~rlga_ros.core.tasks.ProperControl`): no run of ``failure_negatives`` consecutive
negative reinforcements; in an episodic task (door traversal) every attempt must also succeed within
``episode_steps``, after which the robot starts again at a sampled start pose.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Iterator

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
    steps: int  # steps run
    proper_steps: int  # steps before control failed (== steps when it never failed)
    failed: bool
    negatives: int
    episodes: int  # successful episodes (episodic tasks)
    poses: np.ndarray | None = None  # (steps+1, 3) x, y, theta when recorded
    ranges: np.ndarray | None = None  # (steps+1, 16) when recorded
    states: np.ndarray | None = None
    failure_reason: str = ""
    extra: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return not self.failed


def compiled_result(steps: int, proper: int, failed: bool, negatives: int, end) -> EvalResult:
    """The :class:`EvalResult` of a compiled judging run (what :meth:`Rollouts.run` returns for it)."""
    res = EvalResult(steps, proper, failed, negatives, 0, failure_reason="local problem" if failed else "")
    res.extra.update(end=end, backend="compiled")
    return res


def run_policy(
    policy: np.ndarray | Callable[[Observation], int],
    env: ControlEnv,
    task: Task,
    steps: int,
    start: Pose,
    rng: np.random.Generator,
    record: bool = False,
    stop_on_failure: bool = True,
) -> EvalResult:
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
    res = EvalResult(
        steps=steps,
        proper_steps=proper,
        failed=failed,
        negatives=int(negatives),
        episodes=episodes,
        failure_reason=reason,
    )
    if record:
        res.poses, res.ranges, res.states = np.array(poses), np.array(ranges), np.array(states, dtype=np.int64)
    return res


def run_attempt(
    policy: np.ndarray | Callable[[Observation], int], env: ControlEnv, task: Task, start: Pose, record: bool = False
) -> EvalResult:
    """One attempt of an episodic task from ``start``: success (``failed`` False) when the episode ends
    (``task.done``) within ``task.episode_steps`` without a local problem; nothing after the episode is run."""
    act = policy if callable(policy) else (lambda o: policy[o.state])
    obs = env.apply(Teleport(start))
    pc = ProperControl(task.failure_negatives)
    negatives, trace = 0, [obs]
    res = None
    for k in range(task.episode_steps):
        obs = env.apply(Act(int(act(obs))))
        if record:
            trace.append(obs)
        negatives += obs.reward < 0
        if pc.update(obs.reward):
            res = EvalResult(k + 1, k + 1 - pc.limit, True, int(negatives), 0, failure_reason="local problem")
            break
        if obs.done:
            res = EvalResult(k + 1, k + 1, False, int(negatives), 1)
            break
    if res is None:
        res = EvalResult(
            task.episode_steps, task.episode_steps, True, int(negatives), 0, failure_reason="episode timeout"
        )
    if record:
        res.poses = np.array([(o.frame.pose.x, o.frame.pose.y, o.frame.pose.theta) for o in trace])
        res.ranges = np.array([o.frame.ranges for o in trace])
        res.states = np.array([o.state for o in trace], dtype=np.int64)
    return res


class Rollouts:
    """One greedy judging run, on the pymunk reference or in the compiled kernels (``convergence.rollouts``).

    The convergence check, :func:`~rlga_ros.core.assessment.assess` and ``rlga compare``'s fresh re-tests
    all make their runs here: ``backend='pymunk'`` is :func:`run_policy` in a fresh
    :class:`~rlga_ros.core.simulator.Simulator` (the reference); ``'compiled'`` is
    :class:`~rlga_ros.core.compiled.CompiledJudge` (same model and stop rule, its own noise stream),
    which falls back to pymunk where the kernels do not apply (door traversal, callable policies; the
    reactive wall follower runs compiled when it asks for it, ``compiled_rollouts``).
    """

    def __init__(
        self,
        world: WorldMap,
        encoder,
        task,
        actions,
        robot: RobotConfig | None = None,
        sonar: SonarConfig | None = None,
        backend: str = "pymunk",
    ):
        if backend not in compiled.BACKENDS:
            raise ValueError(f"rollouts backend must be one of {compiled.BACKENDS}, got {backend!r}")
        if backend == "compiled":
            compiled.require_numba()
        self.world, self.encoder, self.task, self.actions = world, encoder, task, actions
        self.robot, self.sonar = robot or RobotConfig(), sonar or SonarConfig()
        self.backend = backend
        self._judge: compiled.CompiledJudge | None = None

    def judge(self) -> compiled.CompiledJudge:
        """The compiled judge of this map (built on first use)."""
        if self._judge is None:
            self._judge = compiled.CompiledJudge(
                self.world, self.encoder, self.task, self.actions, self.robot, self.sonar
            )
        return self._judge

    def uses_compiled(self, policy) -> bool:
        return self.backend == "compiled" and compiled.supports(self.task, policy)

    def uses_compiled_reactive(self, policy, record: bool) -> bool:
        """The reactive wall follower in the kernels: only when it asks for it (``compiled_rollouts``)."""
        return (
            self.backend == "compiled"
            and not record
            and getattr(policy, "compiled_rollouts", False)
            and getattr(self.task, "name", None) == "wall_following"
        )

    def run(
        self,
        policy,
        start: Pose,
        seed: int,
        steps: int,
        sampler: np.random.Generator | None = None,
        record: bool = False,
    ) -> EvalResult:
        """``steps`` greedy steps from ``start`` with sonar noise seeded by ``seed``, stopped at the first
        failure; ``sampler`` draws episodic restarts (pymunk path; default ``default_rng(seed)``).
        ``extra['end']`` is the final (x, y, theta), ``extra['backend']`` the path taken."""
        if self.uses_compiled(policy):
            r = self.judge().run(policy, start, seed, steps, record)
            res = compiled_result(r.steps, r.proper_steps, r.failed, r.negatives, r.end)
            if record:
                res.poses, res.ranges, res.states = r.poses, r.ranges, r.states
            return res
        if self.uses_compiled_reactive(policy, record):
            r = compiled.reactive_rollout(self.judge(), policy, start, seed, steps)
            res = EvalResult(
                steps=r.steps, proper_steps=r.proper_steps, failed=r.failed, negatives=r.negatives, episodes=0,
                failure_reason="local problem" if r.failed else "",
            )  # fmt: skip
            res.extra.update(end=r.end, backend="compiled")
            return res
        sim = Simulator(self.world, self.robot, self.sonar, seed=seed)
        env = ControlEnv(sim, self.encoder, self.task, self.actions)
        res = run_policy(
            policy, env, self.task, steps, start, np.random.default_rng(seed) if sampler is None else sampler, record
        )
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
      learning time is never charged for checks under either rule. ``also`` = (world, task) of further maps
      (``convergence.also_maps``, e.g. the training map) whose starts are certified after the test map's,
      ``rounds`` runs each, noise seeds of their own: a certificate judged on more than one map.
    - ``'attempts'`` (episodic tasks): ``attempts`` fresh single attempts (each from a start the task samples,
      with its own noise), the check stopping as soon as more than ``attempt_failures`` have failed. Ten
      minutes without a failure fits a continuing task, not one of repeated episodes: at ~93 % per traversal
      a door policy passes 480 traversals in a row with probability 1e-15. A policy succeeding in a fraction
      p of attempts passes one check with P(Binomial(attempts, 1 − p) ≤ attempt_failures): 58 of 60 is
      passed with 0.73 at p = 0.97, 0.20 at p = 0.93, 0.05 at p = 0.90, 0.004 at p = 0.85 (docs/LEARNING.md).
    """

    def __init__(
        self,
        world: WorldMap,
        encoder,
        task: Task,
        actions: ActionSet,
        steps: int,
        start_index: int,
        seed: int,
        runs: int = 1,
        sim_kwargs: dict | None = None,
        rule: str = "paper",
        rounds: int = 2,
        also: list | None = None,
        attempts: int = 60,
        attempt_failures: int = 2,
        rollouts: str = "pymunk",
    ):
        if not 0 <= start_index < len(world.starts):
            raise ValueError(
                f"convergence.test_start {start_index} outside the {len(world.starts)} starts of map {world.name!r}"
            )
        if rule not in ("paper", "certified", "attempts"):
            raise ValueError(f"convergence.rule must be 'paper', 'certified' or 'attempts', got {rule!r}")
        if also and rule != "certified":
            raise ValueError(f"convergence.also_maps needs convergence.rule 'certified', not {rule!r}")
        if rule == "attempts" and task is not None and task.episode_steps is None:
            raise ValueError(
                "convergence.rule 'attempts' needs an episodic task (e.g. door_traversal): this task has no episodes"
            )
        self.world, self.encoder, self.task, self.actions = world, encoder, task, actions
        self.steps, self.seed, self.runs, self.rule, self.rounds = steps, seed, runs, rule, rounds
        self.start_index = start_index
        self.starts = [world.starts[(start_index + i) % len(world.starts)] for i in range(runs)]
        self.sim_kwargs = sim_kwargs or {}
        self.also = list(also or [])
        self.attempts, self.attempt_failures = attempts, attempt_failures
        self.calls = 0
        self._wired = None  # the test map's starts through the wire (compiled runs)
        self.rollouts = Rollouts(
            world, encoder, task, actions, self.sim_kwargs.get("robot"), self.sim_kwargs.get("sonar"), rollouts
        )
        self.also_rollouts = [
            Rollouts(w, encoder, t, actions, self.sim_kwargs.get("robot"), self.sim_kwargs.get("sonar"), rollouts)
            for w, t in self.also
        ]

    @classmethod
    def from_config(
        cls, world: WorldMap, encoder, task: Task, actions: ActionSet, cfg, seed: int
    ) -> "ConvergenceCheck":
        """The judge a LearningConfig describes (``cfg.convergence``, robot and sonar models)."""
        from .config import ConfigError
        from .errors import RlgaError
        from .eval_maps import refuse_for_learning
        from .maps import load_map
        from .tasks import make_task

        c = cfg.convergence
        also = []
        for name in (m.strip() for m in c.also_maps.split(",")):
            if name:
                try:
                    w = load_map(name)
                except RlgaError as e:
                    raise ConfigError(f"convergence.also_maps: {e}") from None
                w = refuse_for_learning(w, "convergence.also_maps")
                also.append((w, make_task(cfg.task, w, cfg)))
        return cls(
            world,
            encoder,
            task,
            actions,
            c.steps,
            c.test_start,
            seed,
            c.runs,
            sim_kwargs={"robot": cfg.robot, "sonar": cfg.sonar},
            rule=c.rule,
            rounds=c.rounds,
            also=also,
            attempts=c.attempts,
            attempt_failures=c.attempt_failures,
            rollouts=c.rollouts,
        )

    @property
    def certificate_runs(self) -> int:
        """Runs a policy must pass in one call to converge."""
        if self.rule == "attempts":
            return self.attempts - self.attempt_failures
        if self.rule == "certified":
            return self.rounds * (len(self.world.starts) + sum(len(w.starts) for w, _ in self.also))
        return len(self.starts)

    def plan(self, call: int) -> list[tuple[Pose, int]]:
        """(start pose, noise seed) of every run of call number ``call``, in the order they are run."""
        return list(self.iter_plan(call))

    def iter_plan(self, call: int) -> Iterator[tuple[Pose, int]]:
        """:meth:`plan` one run at a time: a check stops at its first failure (usually the first run), and
        each seed is a ``SeedSequence`` of ~10 µs, so the seeds of runs never made are not computed."""
        if self.rule == "paper":
            for i, start in enumerate(self.starts):
                seed = (
                    self.seed * 1_000_003 + call
                    if i == 0
                    else int(np.random.SeedSequence([self.seed, call, i]).generate_state(1)[0])
                )
                yield start, seed
            return
        n = len(self.world.starts)
        first = (self.start_index + call) % n
        order = [(first, 0)] + [(i, r) for r in range(self.rounds) for i in range(n) if (i, r) != (first, 0)]
        for j, (i, _r) in enumerate(order):
            yield self.world.starts[i], int(np.random.SeedSequence([self.seed, 7, call, j]).generate_state(1)[0])

    def _compiled_runs(self, policy, call: int) -> tuple[EvalResult, int]:
        """The test map's runs of :meth:`iter_plan` in the compiled judge, without its per-run Python: the
        policy checked once, the starts through the wire once, each run's rollout seed (``kernel_seed``
        of its noise seed) by the kernels' SeedSequence, one result object (the failing run's, else the
        last one's): the same runs, seeds and verdicts as a loop of :meth:`Rollouts.run` over
        :meth:`iter_plan`. Returns (result, runs passed)."""
        judge = self.rollouts.judge()
        pol = judge.prepare(policy)
        run_seed = judge._kernels.run_kernel_seed
        passed, last = 0, None
        for pose, w, hashed in self._compiled_plan(judge, call):
            last = judge.run_prepared(pol, pose, int(run_seed(w, len(w), hashed)), True, self.steps)
            if last[2]:
                break
            passed += 1
        return compiled_result(*last, judge.end_pose()), passed

    def _compiled_plan(self, judge, call: int) -> Iterator[tuple[tuple, np.ndarray, bool]]:
        """:meth:`iter_plan` as (wired start, entropy words of the run's noise seed, whether that seed is
        their ``SeedSequence`` or the int itself), one run at a time."""
        words = compiled.int_words(self.seed)
        if self.rule == "paper":
            for i, start in enumerate(self.starts):
                if i == 0:
                    yield (
                        judge.start_pose(start),
                        np.array(compiled.int_words(self.seed * 1_000_003 + call), np.int64),
                        False,
                    )
                else:
                    w = words + compiled.int_words(call) + compiled.int_words(i)
                    yield judge.start_pose(start), np.array(w, np.int64), True
            return
        if self._wired is None:
            self._wired = [judge.start_pose(s) for s in self.world.starts]
        n = len(self.world.starts)
        first = (self.start_index + call) % n
        order = [(first, 0)] + [(i, r) for r in range(self.rounds) for i in range(n) if (i, r) != (first, 0)]
        w = np.array([*words, 7, *compiled.int_words(call), 0], np.int64)  # the last word: the run's index j
        for j, (i, _r) in enumerate(order):
            w[-1] = j
            yield self._wired[i], w, True

    def also_plan(self, call: int) -> list[tuple[int, int, int]]:
        """(map index in ``also``, start index, noise seed) of the further maps' runs of call ``call``."""
        return [
            (k, i, int(np.random.SeedSequence([self.seed, 8, call, k, i, r]).generate_state(1)[0]))
            for k, (w, _) in enumerate(self.also)
            for r in range(self.rounds)
            for i in range(len(w.starts))
        ]

    def attempt_seeds(self, call: int) -> list[int]:
        """Noise (and start-sampling) seed of every attempt of call ``call`` (rule 'attempts')."""
        return [int(s) for s in np.random.SeedSequence([self.seed, 9, call]).generate_state(self.attempts)]

    def attempt(self, policy, seed: int, record: bool = False) -> EvalResult:
        """One fresh attempt: start sampled by the task and sensor noise, both from ``seed``."""
        env = ControlEnv(Simulator(self.world, seed=seed, **self.sim_kwargs), self.encoder, self.task, self.actions)
        return run_attempt(policy, env, self.task, self.task.sample_start(np.random.default_rng(seed)), record)

    def _attempts(self, policy, call: int, record: bool = False) -> EvalResult:
        failures = episodes = steps = 0
        res, traces = None, []
        for seed in self.attempt_seeds(call):
            res = self.attempt(policy, seed, record) if record else self.attempt(policy, seed)
            if record:
                traces.append(res)
            steps += res.steps
            failures += res.failed
            episodes += res.episodes
            if failures > self.attempt_failures:
                break
        ok = failures <= self.attempt_failures
        out = EvalResult(
            steps=steps,
            proper_steps=steps if ok else steps - res.steps + res.proper_steps,
            failed=not ok,
            negatives=0,
            episodes=episodes,
            failure_reason="" if ok else f"{failures} failed attempts",
        )
        out.extra.update(runs=episodes + failures, passed=episodes, required=self.certificate_runs, failures=failures)
        if record:  # the attempts one after another, as the paper-rule run shows them
            out.poses = np.concatenate([t.poses for t in traces])
            out.ranges = np.concatenate([t.ranges for t in traces])
            out.states = np.concatenate([t.states for t in traces])
        return out

    def replay_last(self, policy: np.ndarray, record: bool = True) -> EvalResult:
        """Run the most recent check again with the same seeds (e.g. recorded, to plot what was judged)."""
        self.calls = max(0, self.calls - 1)
        return self(policy, record)

    def __call__(self, policy: np.ndarray, record: bool = False) -> EvalResult:
        """Judge ``policy``: the first failing run is returned (the others are skipped), else the last run.
        ``extra['runs']`` / ``extra['passed']`` say how far the call got."""
        call = self.calls
        self.calls += 1
        if self.rule == "attempts":
            return self._attempts(policy, call, record)
        if not record and self.rollouts.uses_compiled(policy):
            res, passed = self._compiled_runs(policy, call)
        else:
            res, passed = None, 0
            for start, seed in self.iter_plan(call):
                res = self.rollouts.run(policy, start, seed, self.steps, record=record)
                if res.failed:
                    break
                passed += 1
        if not res.failed:
            for k, i, seed in self.also_plan(call) if self.rule == "certified" else ():
                res = self.also_rollouts[k].run(policy, self.also[k][0].starts[i], seed, self.steps, record=record)
                if res.failed:
                    break
                passed += 1
        res.extra.update(runs=passed + int(res.failed), passed=passed, required=self.certificate_runs)
        return res
