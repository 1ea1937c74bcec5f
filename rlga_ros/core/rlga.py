"""The RL-GA: reinforcement learning, a genetic algorithm and a dynamic number of states (paper II).

Three cyclic stages, written as one sequential generator (see :mod:`.protocol`):

(a) *Looking for a new starting position.* The greedy policy drives the robot (its steps still update Q
    by TTD). A *local problem* is ``failure_negatives`` consecutive negative reinforcements. If the robot
    had moved properly for M steps before it, the states of the first M−K steps are labelled learnt
    (locked) and the states of the last K steps are unlocked (they are implicated). The pose
    ``backtrack_steps`` before the failure becomes the start of stage (b).
(b) *Exploration.* Every chromosome π is evaluated from that start; its fitness is the number of steps
    it controls the robot properly, up to a horizon of (steps from the start to the failure) +
    ``solve_margin``; reaching the horizon (or succeeding in an episodic task) solves the problem and
    ends the generation early, saving robot time. The best chromosome's (s, a, r) sequence is replayed
    off-line ``replays`` times through TTD(λ,m). All evaluation steps also update Q on-line.
(c) *New population* by :func:`.genetic.next_generation`: the greedy policy always included, Q-biased
    mutation and uniform crossover on *mutable* genes only = not locked and active in the steady vector
    χ of the estimated Markov chain (:mod:`.markov`). The size follows how close the best fitness came
    to the horizon, between ``population_min`` and ``population_max`` (3…20 in the paper).

Then stage (a) resumes. If the problem was solved, the greedy policy takes over where the solving chromosome
left the robot (Fig. 3c: the robot carries on past the problem), or, with ``revisit_steps``, from a pose drawn
among the greedy steps that led to the problem (docs/LEARNING.md). If it was not solved within
``max_generations``, or the best fitness stopped improving for ``stall_generations``, the robot is put at a
random start pose: a problem the GA cannot solve from there (measured: a sonar-invisible thin wall end) must
not trap learning in an endless loop of identical explorations; TTD keeps the negative experience and later,
better Q-values may solve it on another pass.
"""

from __future__ import annotations

import numpy as np

from .config import ReplayParams, RLGAParams, TTDParams
from .genetic import initial_population, next_generation, population_size
from .learner import Learner
from .maps import Pose
from .protocol import LearnerLoop, Observation
from .tasks import ProperControl, Task
from .ttd import replay


class RLGALearner(Learner):
    algo = "rlga"

    def __init__(
        self,
        n_states: int,
        n_actions: int,
        task: Task,
        ttd: TTDParams,
        params: RLGAParams,
        rng: np.random.Generator,
        replay: ReplayParams | None = None,
    ):
        super().__init__(n_states, n_actions, task, ttd, rng, replay)
        if params.population_min > params.population_max:
            raise ValueError(
                f"rlga.population_min ({params.population_min}) > population_max ({params.population_max})"
            )
        self.params = params
        self.locked = np.zeros(n_states, dtype=bool)
        self.focus = np.ones(n_states, dtype=bool)  # states of the last K greedy steps (mutable_scope last_k)
        self.population: np.ndarray | None = None
        self._approach: list[Pose] = []  # greedy poses before the last exploration start

    # -- helpers -----------------------------------------------------------------------------------
    @property
    def problem_negatives(self) -> int:
        """Consecutive negatives that make a local problem and end a chromosome's fitness: the task's own
        rule (3), or fewer (``rlga.problem_negatives``) so that the GA also repairs near-misses and
        prefers solutions with a margin — a chromosome that scrapes through on a lucky noise draw then
        does not count as a solution."""
        return self.params.problem_negatives or self.task.failure_negatives

    def mutable_mask(self) -> np.ndarray:
        """Genes the GA may change: not locked, in the focus (last K states) when the scope says so, and
        active in χ. An empty result (every focus state filtered out) falls back to the wider set, so the
        GA always has something to work on."""
        p = self.params
        mask = ~self.locked
        if p.mutable_scope == "last_k" and (mask & self.focus).any():
            mask = mask & self.focus
        if p.markov_filter:
            active = self.transitions.active_states(p.markov_threshold, p.markov_relative, self.markov_open_end())
            self.stats.active_states = int(active.sum())
            if (mask & active).any() or p.mutable_scope != "last_k":
                mask = mask & active
        return mask

    def markov_open_end(self) -> int | None:
        """:meth:`Learner.markov_open_end`, unless ``rlga.markov_virtual_end`` is off. Why:
        after a generation the last chromosome's trajectory is open until the next teleport, and a state
        the robot was last seen looping on, never seen left, would form a closed class absorbing χ
        (measured without it: 17 of 1535 χ calls of seeds 1–12 left 1–3 active states, docs/LEARNING.md)."""
        return self._last_state if self.params.markov_virtual_end else None

    # -- stage (a) ---------------------------------------------------------------------------------
    def greedy_until_problem(self, obs: Observation) -> LearnerLoop:
        """Run the greedy policy until a local problem; return (start pose for stage b, steps to failure)."""
        p, limit = self.params, self.task.episode_steps
        self.stats.phase = "greedy"
        limit_neg = self.problem_negatives
        ttd, pc = self.new_ttd(), ProperControl(limit_neg)
        poses, states, steps = [obs.frame.pose], [obs.state], 0
        while True:
            nxt = yield from self.act(ttd, obs, self.greedy_action(obs.state))
            steps += 1
            failed = pc.update(nxt.reward)
            poses.append(nxt.frame.pose)
            states.append(nxt.state)
            obs = nxt
            if failed:
                ttd.end(nxt.state)
                break
            if nxt.done or (limit is not None and steps >= limit):
                ttd.end(nxt.state, terminal=nxt.done)
                self.stats.episodes_done += int(nxt.done)
                obs = yield from self.restart()
                ttd, poses, states, steps = self.new_ttd(), [obs.frame.pose], [obs.state], 0
                pc.reset()
        # observation k carries the reinforcement of action k-1; the failing run is the last L of them
        first_bad = len(poses) - limit_neg  # index of the first negative observation
        proper = first_bad - 1  # M: steps moved properly before it
        k = p.learnt_margin
        if proper > k:
            early = np.asarray(states[: proper - k], dtype=np.int64)
            self.locked[early] = True
        recent = np.asarray(states[max(0, proper - k) :], dtype=np.int64)
        self.locked[recent] = False
        self.focus[...] = False
        self.focus[recent] = True
        self.stats.locked_states = int(self.locked.sum())
        start = max(0, first_bad - p.backtrack_steps)
        self._approach = poses[max(0, start - p.revisit_steps) : start + 1] if p.revisit_steps else []
        return poses[start], first_bad - start

    # -- stage (b) ---------------------------------------------------------------------------------
    def evaluate(self, chrom: np.ndarray, mutable: np.ndarray, start: Pose, horizon: int) -> LearnerLoop:
        """Fitness of one chromosome from ``start`` and the (s, a, r) sequence it produced."""
        obs = yield from self.teleport(start)
        ttd, pc = self.new_ttd(), ProperControl(self.problem_negatives)
        s_seq, a_seq, r_seq = [obs.state], [], []
        fitness, terminal = horizon, False
        end = obs
        for k in range(horizon):
            s = obs.state
            a = int(chrom[s]) if mutable[s] else self.greedy_action(s)
            nxt = yield from self.act(ttd, obs, a)
            a_seq.append(a)
            r_seq.append(nxt.reward)
            s_seq.append(nxt.state)
            obs = nxt
            end = nxt
            if nxt.done:
                terminal = True
                self.stats.episodes_done += 1
                break
            if pc.update(nxt.reward):
                fitness = k + 1 - pc.limit
                break
        ttd.end(obs.state, terminal=terminal)
        return fitness, (np.array(s_seq[:-1]), np.array(a_seq), np.array(r_seq), s_seq[-1], terminal), end

    def explore(self, start: Pose, to_failure: int) -> LearnerLoop:
        """Stages (b) and (c) on one local problem; returns the robot's last observation if solved, else None."""
        p = self.params
        self.stats.phase = "explore"
        self.stats.local_problems += 1
        horizon = to_failure + p.solve_margin
        if p.markov_close_trajectory and self._last_state is not None:
            # the failing greedy trajectory ends here (the robot is about to be teleported): counting it as
            # still open let a state the stuck robot loops on form a closed class that absorbed all of χ
            self.transitions.end(self._last_state)
            self._last_state = None
        mutable = self.mutable_mask()
        if self.population is None:
            self.population = initial_population(self.q, mutable, p.population_initial, self.rng, p.mutation_rule)
        else:
            self.population[0] = self.greedy()
        record, stalled = -np.inf, 0
        for _ in range(p.max_generations):
            fitness = np.full(len(self.population), -np.inf)
            best_seq = None
            for i, chrom in enumerate(self.population):
                fit, seq, end = yield from self.evaluate(chrom, mutable, start, horizon)
                if fit >= horizon and p.confirm_solution:
                    # one noisy success is a weak sign (the same lucky draw the paper's judge rewards)
                    fit2, seq2, end2 = yield from self.evaluate(chrom, mutable, start, horizon)
                    if fit2 < horizon:
                        fit, seq = fit2, seq2
                    else:
                        end = end2
                fitness[i] = fit
                if best_seq is None or fit > fitness[:i].max(initial=-np.inf):
                    best_seq = seq
                if fit >= horizon:
                    break
            n_eval = int(np.isfinite(fitness).sum())
            best = float(fitness[:n_eval].max())
            s, a, r, s_last, terminal = best_seq
            replay(self.q, self.ttd_params, s, a, r, s_last, terminal, times=p.replays)
            self.stats.replays += p.replays
            self.stats.generations += 1
            size = population_size(max(best, 0.0) / horizon, p.population_min, p.population_max)
            mutable = self.mutable_mask()
            self.population = next_generation(
                self.population[:n_eval],
                fitness[:n_eval],
                self.q,
                mutable,
                size,
                self.rng,
                p.mutation_rule,
                p.tournament_size,
                p.crossover_rate,
                p.selection,
                p.crossover,
            )
            self.stats.population = len(self.population)
            if best >= horizon:
                if p.imprint_replays:
                    self.imprint(s, a, r, s_last, terminal, mutable)
                return end
            stalled = stalled + 1 if best <= record else 0
            record = max(record, best)
            if stalled >= p.stall_generations:
                break
        self.stats.unsolved += 1
        return None

    def imprint(self, s, a, r, s_last, terminal, mutable) -> None:
        """Make a solution stick: replay the solving sequence off-line (at most ``imprint_replays`` more times)
        until the greedy policy takes its action in every mutable state it visited. Why: an audit found
        failures recurring where the GA had 'solved' them, the greedy policy keeping its old action there.
        Measured on 30 seeds as part of the ``ga`` variant: no significant effect, so off by default
        (docs/LEARNING.md, "What changed in learning")."""
        want = {}
        for si, ai in zip(s.tolist(), a.tolist()):
            if mutable[si]:
                want[si] = ai  # the last action the solver took in each state
        if not want:
            return
        st = np.fromiter(want.keys(), dtype=np.int64)
        ac = np.fromiter(want.values(), dtype=np.int64)
        for _ in range(self.params.imprint_replays):
            if np.array_equal(np.argmax(self.q[st], axis=1), ac):
                break
            replay(self.q, self.ttd_params, s, a, r, s_last, terminal, times=1)
            self.stats.replays += 1

    # -- the cycle ---------------------------------------------------------------------------------
    def run(self) -> LearnerLoop:
        obs = yield from self.restart()
        while True:
            start, to_failure = yield from self.greedy_until_problem(obs)
            obs = yield from self.explore(start, to_failure)
            if obs is None:
                obs = yield from self.restart()
            elif self._approach:
                # revisit: drive up to the solved place again, from a varied pose of the approach; a fix that
                # did not stick in the greedy policy fails here at once and becomes the next local problem
                obs = yield from self.teleport(self._approach[int(self.rng.integers(len(self._approach)))])

    def state_dict(self) -> dict[str, np.ndarray]:
        d = super().state_dict()
        d["locked"] = self.locked.copy()
        if self.population is not None:
            d["population"] = self.population.copy()
        return d

    def load_state(self, arrays: dict[str, np.ndarray]) -> None:
        super().load_state(arrays)
        if "locked" in arrays:
            self.locked[...] = arrays["locked"]
        if "population" in arrays:
            self.population = np.array(arrays["population"], dtype=np.int64)
