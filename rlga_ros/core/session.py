"""A learning run: the learner's command loop plus robot-time accounting, convergence and metrics.

Robot time is what the paper's Table I measures: every executed control step in the training map
(greedy runs and GA evaluations alike) costs one control period (``robot.control_period``, 0.3 s by default);
teleports, off-line replays and
the convergence checks in the test map cost nothing. Every ``check_every_steps`` steps the greedy policy
is judged in the test map; the first success ends learning with that learning time. The same class
drives the headless run (:meth:`run`) and the learner node (:meth:`observe`), so both stop at the same step.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Callable

import numpy as np

from .config import ConvergenceParams
from .evaluation import EvalResult
from .learner import Learner
from .protocol import Act, Command, Observation
from .simulator import RobotConfig


@dataclass
class CheckRecord:
    robot_steps: int
    minutes: float
    proper_steps: int
    converged: bool
    runs_passed: int = 0  # runs of the check that were proper (rule 'certified': screen + certificate)


@dataclass
class SessionResult:
    algo: str
    converged: bool
    learning_steps: int
    learning_minutes: float
    checks: list[CheckRecord] = field(default_factory=list)
    wall_seconds: float = 0.0
    stats: dict = field(default_factory=dict)
    timeline: list = field(default_factory=list)
    """``[robot_steps, local_problems, generations]`` whenever one of the two counters changed (RL-GA;
    empty for TTD): the learning-curve figure's third panel."""

    def to_dict(self) -> dict:
        return asdict(self)


class LearningSession:
    def __init__(
        self,
        learner: Learner,
        check: Callable[[np.ndarray], EvalResult],
        params: ConvergenceParams,
        control_period: float = RobotConfig.control_period,
        on_check: Callable[[CheckRecord], None] | None = None,
    ):
        self.learner, self.check, self.p = learner, check, params
        self.period = control_period
        self.on_check = on_check
        self.robot_steps = 0
        self.negative_flags = bytearray()  # one per robot step: 1 if the reinforcement was negative
        self.checks: list[CheckRecord] = []
        self.timeline: list[list[int]] = []
        self._counters = (0, 0)
        self.finished = False
        self.converged = False
        self._budget_steps = int(round(params.budget_minutes * 60.0 / control_period))
        self._loop = learner.run()
        self.pending: Command = next(self._loop)
        self._t0 = time.perf_counter()

    @property
    def minutes(self) -> float:
        return self.robot_steps * self.period / 60.0

    def observe(self, obs: Observation) -> Command | None:
        """The result of ``self.pending``; returns the next command, or None when learning has ended."""
        if self.finished:
            raise RuntimeError("learning session already finished")
        was_act = isinstance(self.pending, Act)
        self.pending = self._loop.send(obs)
        if was_act:
            self.robot_steps += 1
            self.negative_flags.append(1 if obs.reward < 0 else 0)
            st = self.learner.stats
            if (st.local_problems, st.generations) != self._counters:
                self._counters = (st.local_problems, st.generations)
                self.timeline.append([self.robot_steps, *self._counters])
            if self.robot_steps % self.p.check_every_steps == 0:
                res = self.check(self.learner.greedy())
                rec = CheckRecord(
                    self.robot_steps,
                    self.minutes,
                    res.proper_steps,
                    res.converged,
                    int(res.extra.get("passed", int(res.converged))),
                )
                self.checks.append(rec)
                if self.on_check:
                    self.on_check(rec)
                if res.converged:
                    self.finished = self.converged = True
                    return None
            if self.robot_steps >= self._budget_steps:
                self.finished = True
                return None
        return self.pending

    def run(
        self,
        env,
        progress: Callable[["LearningSession"], None] | None = None,
        progress_every: int = 200,
        on_observe: Callable[[Observation], None] | None = None,
    ) -> SessionResult:
        """Drive the session headless with ``env.apply`` until convergence or the budget (from wherever it
        is: a resumed session continues); ``on_observe(obs)`` after every observation (checkpoints)."""
        cmd = self.pending
        while cmd is not None:
            obs = env.apply(cmd)
            cmd = self.observe(obs)
            if on_observe:
                on_observe(obs)
            if progress and self.robot_steps % progress_every == 0 and isinstance(cmd, Act):
                progress(self)
        return self.result()

    def result(self) -> SessionResult:
        st = asdict(self.learner.stats)
        return SessionResult(
            algo=self.learner.algo,
            converged=self.converged,
            learning_steps=self.robot_steps,
            learning_minutes=self.minutes,
            checks=list(self.checks),
            wall_seconds=time.perf_counter() - self._t0,
            stats=st,
            timeline=[list(x) for x in self.timeline],
        )

    def negatives_per_window(self, window_minutes: float = 4.7) -> np.ndarray:
        """Negative reinforcements per window of robot time (paper Fig. 7 uses 4.7 min)."""
        return negatives_per_window(self.negative_flags, self.period, window_minutes)


def negatives_per_window(flags, period: float, window_minutes: float = 4.7) -> np.ndarray:
    """Counts of negative reinforcements per ``window_minutes`` of robot time from per-step 0/1 flags
    (a session's ``negative_flags`` or an artefact's ``negative_flags`` array); the last window may be short."""
    f = (
        np.frombuffer(bytes(flags), dtype=np.uint8)
        if isinstance(flags, (bytes, bytearray))
        else np.asarray(flags, dtype=np.uint8)
    )
    w = max(1, int(round(window_minutes * 60.0 / period)))
    n = (len(f) + w - 1) // w
    return np.array([int(f[i * w : (i + 1) * w].sum()) for i in range(n)], dtype=np.int64)


def negatives_csv(flags, period: float, window_minutes: float = 4.7) -> str:
    """``negatives.csv`` of an artefact: ``window_end_min,negatives`` per window (paper Fig. 7: 4.7 min)."""
    counts = negatives_per_window(flags, period, window_minutes)
    lines = ["window_end_min,negatives"] + [f"{(i + 1) * window_minutes:.1f},{c}" for i, c in enumerate(counts)]
    return "\n".join(lines) + "\n"


def write_negatives_csv(flags, period: float, path, window_minutes: float = 4.7) -> None:
    """:func:`negatives_csv` written atomically to ``path``."""
    from pathlib import Path

    from .artifacts import atomic_write_bytes

    atomic_write_bytes(Path(path), negatives_csv(flags, period, window_minutes).encode())
