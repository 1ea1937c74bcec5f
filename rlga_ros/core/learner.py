"""What every learner shares: the Q-table, the transition model, step bookkeeping, artefact state."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .config import ReplayParams, TTDParams
from .learning_maps import restart_pose
from .markov import TransitionModel
from .protocol import Act, LearnerLoop, Observation, Teleport
from .replay import ReplayBuffer
from .tasks import Task
from .ttd import TTD, greedy_policy, init_q


@dataclass
class LearnerStats:
    """Counters a user watches while learning (published as progress)."""

    phase: str = "start"
    robot_steps: int = 0
    negatives: int = 0
    teleports: int = 0
    episodes_done: int = 0
    local_problems: int = 0
    unsolved: int = 0
    generations: int = 0
    population: int = 0
    locked_states: int = 0
    active_states: int = 0
    replays: int = 0
    extra: dict = field(default_factory=dict)


class Learner:
    """Base class: a Q-table learnt by TTD(λ,m) from every interaction, driven through a generator."""

    algo = "base"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        task: Task,
        ttd: TTDParams,
        rng: np.random.Generator,
        replay: ReplayParams | None = None,
    ):
        self.n_states, self.n_actions = n_states, n_actions
        self.task = task
        self.ttd_params = ttd
        self.rng = rng
        self.q = init_q(n_states, n_actions, rng, ttd.q_init_low)
        self.transitions = TransitionModel(n_states)
        self.stats = LearnerStats()
        self._last_state: int | None = None  # where the current trajectory is (for the Markov model)
        #: experience replay (``replay.*``, :mod:`.replay`); None when off, so the default run is untouched
        self.replay_buffer = ReplayBuffer(replay, ttd) if replay is not None and replay.buffer_steps else None

    def markov_open_end(self) -> int | None:
        """The state where χ ends the current, still open trajectory (a virtual end, not stored), so that
        a state never yet seen left cannot absorb χ (:meth:`.markov.TransitionModel.steady_vector`)."""
        return self._last_state

    def steady_vector(self) -> np.ndarray:
        """χ of the chain learnt so far, the open trajectory ended where the robot is."""
        return self.transitions.steady_vector(self.markov_open_end())

    def greedy(self) -> np.ndarray:
        return greedy_policy(self.q)

    def greedy_action(self, s: int) -> int:
        return int(np.argmax(self.q[s]))

    def new_ttd(self) -> TTD:
        return TTD(self.q, self.ttd_params)

    def act(self, ttd: TTD, obs: Observation, action: int) -> LearnerLoop:
        """Execute ``action`` from ``obs``, learn from the transition, return the next observation."""
        nxt = yield Act(action)
        ttd.observe(obs.state, action, nxt.reward, nxt.state)
        self.transitions.add(obs.state, nxt.state)
        self._last_state = nxt.state
        self.stats.robot_steps += 1
        if nxt.reward < 0:
            self.stats.negatives += 1
        buf = self.replay_buffer
        if buf is not None:
            buf.record(obs.state, action, nxt.reward, nxt.state, nxt.done)
            if buf.due():
                buf.burst(self.q, self.rng)
                self.stats.extra.update(
                    replay_bursts=buf.bursts, replayed_segments=buf.replayed, replayed_steps=buf.replayed_steps
                )
        return nxt

    def teleport(self, pose, world: int | None = None) -> LearnerLoop:
        """Put the robot at ``pose`` (in learning map ``world`` when there are several): the current
        trajectory ends, a new one starts (Markov model)."""
        if self._last_state is not None:
            self.transitions.end(self._last_state)
        if self.replay_buffer is not None:
            self.replay_buffer.close()
        obs = yield Teleport(pose, world)
        self.transitions.start(obs.state)
        self._last_state = obs.state
        self.stats.teleports += 1
        return obs

    def restart(self) -> LearnerLoop:
        """A new start pose from the task's sampler (with several learning maps: in the next map)."""
        pose, world = restart_pose(self.task, self.rng, self.stats.robot_steps)
        obs = yield from self.teleport(pose, world)
        return obs

    def run(self) -> LearnerLoop:  # pragma: no cover - abstract
        raise NotImplementedError

    def state_dict(self) -> dict[str, np.ndarray]:
        """Arrays saved as artefacts (Q-table, greedy policy, transition counts)."""
        return {
            "q": self.q.copy(),
            "policy": self.greedy(),
            "transition_counts": self.transitions.counts.copy(),
            "visits": self.transitions.visits.copy(),
            "trajectory_starts": self.transitions.starts.copy(),
            "trajectory_ends": self.transitions.ends.copy(),
        }

    def load_state(self, arrays: dict[str, np.ndarray]) -> None:
        """Resume from saved arrays (shapes are checked by the artefact loader)."""
        self.q[...] = arrays["q"]
        if "transition_counts" in arrays:
            self.transitions.counts[...] = arrays["transition_counts"]
            self.transitions.visits[...] = arrays["visits"]
            self.transitions.starts[...] = arrays["trajectory_starts"]
            self.transitions.ends[...] = arrays["trajectory_ends"]
