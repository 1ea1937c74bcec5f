"""Plain TTD(λ,m), the paper's baseline, with ε-greedy exploration.

Exploration policy: with probability ε a uniformly random action, otherwise the greedy one (ties to the
lowest index). Q starts random non-positive, so untried actions also look plausible until tried. The
paper does not say how its baseline explored; ε-greedy with a constant ε = 0.1 is the common choice
for tabular TTD/Q-learning and needs no schedule tuned per run. When the robot is lost (a run of
``reset_after_negatives`` negative reinforcements) or an episode ends, the trajectory is cut and the robot
is put at a random start pose of the training map — what an operator would do with a real robot.
"""

from __future__ import annotations

import numpy as np

from .config import BaselineParams, ReplayParams, TTDParams
from .learner import Learner
from .protocol import LearnerLoop
from .tasks import ProperControl, Task


class TTDLearner(Learner):
    algo = "ttd"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        task: Task,
        ttd: TTDParams,
        params: BaselineParams,
        rng: np.random.Generator,
        replay: ReplayParams | None = None,
    ):
        super().__init__(n_states, n_actions, task, ttd, rng, replay)
        self.params = params

    def choose(self, s: int) -> int:
        if self.rng.random() < self.params.epsilon:
            return int(self.rng.integers(self.n_actions))
        return self.greedy_action(s)

    def run(self) -> LearnerLoop:
        self.stats.phase = "ttd"
        obs = yield from self.restart()
        lost = ProperControl(self.params.reset_after_negatives)
        limit = self.task.episode_steps
        ttd, steps = self.new_ttd(), 0
        while True:
            nxt = yield from self.act(ttd, obs, self.choose(obs.state))
            steps += 1
            if lost.update(nxt.reward) or nxt.done or (limit is not None and steps >= limit):
                ttd.end(nxt.state, terminal=nxt.done)
                self.stats.episodes_done += int(nxt.done)
                lost.reset()
                nxt = yield from self.restart()
                ttd, steps = self.new_ttd(), 0
            obs = nxt
