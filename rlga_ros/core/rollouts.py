"""One greedy judging run, on the pymunk reference or in the compiled kernels (``convergence.rollouts``).

Why one place: the convergence check (:class:`~rlga_ros.core.evaluation.ConvergenceCheck`), the fresh
re-tests (:func:`~rlga_ros.core.assessment.assess`, ``rlga compare``) all drive a fixed policy from a
start pose with a noise seed and ask "proper or not, and for how long". :class:`Rollouts` answers that
with ``backend='pymunk'`` (:func:`~rlga_ros.core.evaluation.run_policy` in a fresh
:class:`~rlga_ros.core.simulator.Simulator`: the reference) or ``'compiled'``
(:class:`~rlga_ros.core.compiled.CompiledJudge`: same model, same stop rule, its own noise stream),
falling back to pymunk where the kernels do not apply (door traversal, callable policies).
"""
from __future__ import annotations

import numpy as np

from . import compiled
from .env import ControlEnv
from .evaluation import EvalResult, run_policy
from .maps import Pose, WorldMap
from .simulator import RobotConfig, Simulator
from .sonar import SonarConfig


class Rollouts:
    """Greedy runs of policies in one map with one encoder, task, action set and robot/sonar model."""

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
