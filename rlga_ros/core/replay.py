"""Experience replay (Lin 1992, "Self-improving reactive agents based on reinforcement learning, planning
and teaching", Machine Learning 8): a bounded buffer of recent trajectory segments replayed off-line
through TTD(λ,m) (:func:`.ttd.replay`), for either learner (``replay.*``; by default the RL-GA only,
``replay.learners``).

Why: the failures that keep policies from a certificate sit in rare places (concave corners, wall ends,
met a few times per lap, docs/LEARNING.md "Why learning stops short"); learning time counts robot steps
only, and an off-line replay costs none, so each robot-minute at those places can update Q more than once.

The buffer holds whole segments: a trajectory (teleport to teleport) is cut into pieces of at most
``segment_steps`` steps, each kept as (states, actions, rewards, end state, terminal) — what
:func:`.ttd.replay` takes, so a replayed segment bootstraps from its end state like the on-line update
did. Segments are dropped oldest first once the buffer holds more than ``buffer_steps`` steps (bounded
memory). Every ``every_steps`` robot steps a burst replays ``segments`` segments once each, oldest first: a
fraction ``prioritise_failures`` of them drawn uniformly among the segments holding a negative
reinforcement (the rare, informative part), the rest uniformly among all. Old segments came from earlier
policies; with ``replay.lam = 0`` every replayed target is the one-step r + γ max Q(s'), the textbook choice
for such off-policy experience (Lin replayed only policy-consistent experience; λ > 0 credits the old
policy's later actions). Measured, λ = 0.8 (the default) did better for both learners: with λ = 0, TTD
learnt significantly worse than with no replay at all (docs/LEARNING.md, "Experience replay"). Random draws
use the learner's generator (checkpoints digest it), so a run stays a pure function of (config, seed) and
the node graph learns the same Q-table as a headless run. The compiled learning loop keeps the same buffer
in its kernels (:mod:`.compiled_replay`) and draws from its own generator: the same distribution.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections import deque

import numpy as np

from .config import ReplayParams, TTDParams
from .ttd import replay


class ReplayBuffer:
    """Recent experience as trajectory segments, bounded by ``params.buffer_steps`` steps."""

    def __init__(self, params: ReplayParams, ttd: TTDParams):
        if params.buffer_steps < params.segment_steps:
            raise ValueError(
                f"replay.buffer_steps ({params.buffer_steps}) must be >= replay.segment_steps ({params.segment_steps})"
            )
        self.p = params
        self.ttd = dataclasses.replace(ttd, lam=params.lam)
        #: closed segments, oldest first: (states, actions, rewards, end state, terminal, has a negative)
        self.segments: deque[tuple[np.ndarray, np.ndarray, np.ndarray, int, bool, bool]] = deque()
        self.steps = 0  # steps held in closed segments
        self._s: list[int] = []
        self._a: list[int] = []
        self._r: list[float] = []
        self._end: int | None = None
        self._terminal = False
        self.since_burst = 0
        self.bursts = 0
        self.replayed = 0  # segments replayed
        self.replayed_steps = 0

    def __len__(self) -> int:
        return len(self.segments)

    def record(self, s: int, a: int, r: float, s_next: int, terminal: bool = False) -> None:
        """One robot step of the current trajectory; a full segment is closed at ``segment_steps``."""
        self._s.append(int(s))
        self._a.append(int(a))
        self._r.append(float(r))
        self._end, self._terminal = int(s_next), bool(terminal)
        self.since_burst += 1
        if len(self._a) >= self.p.segment_steps or terminal:
            self.close()

    def close(self) -> None:
        """The current trajectory (or segment) ends: keep it, drop the oldest segments beyond the bound."""
        if not self._a:
            return
        r = np.asarray(self._r, dtype=np.float64)
        self.segments.append(
            (
                np.asarray(self._s, dtype=np.int64),
                np.asarray(self._a, dtype=np.int64),
                r,
                int(self._end),
                self._terminal,
                bool((r < 0).any()),
            )
        )
        self.steps += len(r)
        self._s, self._a, self._r, self._end, self._terminal = [], [], [], None, False
        while self.steps > self.p.buffer_steps:
            self.steps -= len(self.segments.popleft()[1])

    def due(self) -> bool:
        return self.since_burst >= self.p.every_steps and bool(self.segments)

    def choose(self, rng: np.random.Generator) -> list[int]:
        """Indices of the segments of one burst: ``round(segments · prioritise_failures)`` among those with a
        negative reinforcement (as many as there are), the rest among all; each part without replacement."""
        n = self.p.segments
        failing = [i for i, seg in enumerate(self.segments) if seg[5]]
        k = min(int(round(n * self.p.prioritise_failures)), len(failing))
        out = [failing[j] for j in rng.choice(len(failing), size=k, replace=False)] if k else []
        rest = min(n - k, len(self.segments))
        if rest:
            out += rng.choice(len(self.segments), size=rest, replace=False).tolist()
        return out

    def burst(self, q: np.ndarray, rng: np.random.Generator) -> int:
        """Replay one burst into ``q`` (oldest chosen segment first); returns the steps replayed."""
        self.since_burst = 0
        steps = 0
        chosen = sorted(self.choose(rng))
        n = len(chosen)
        for i in chosen:
            s, a, r, end, terminal, _ = self.segments[i]
            replay(q, self.ttd, s, a, r, end, terminal, times=1)
            steps += len(a)
        self.bursts += 1
        self.replayed += n
        self.replayed_steps += steps
        return steps

    def digest(self) -> str:
        """SHA-256 of everything the run's future depends on (checkpoints verify the re-executed buffer)."""
        h = hashlib.sha256()
        for s, a, r, end, terminal, _ in self.segments:
            h.update(s.tobytes() + a.tobytes() + r.tobytes() + repr((end, terminal)).encode())
        h.update(repr((self._s, self._a, self._r, self._end, self._terminal, self.since_burst, self.steps)).encode())
        return h.hexdigest()
