"""RL-GA and TTD learners on a tiny deterministic toy world (no simulator): protocol and learning."""

from dataclasses import dataclass

import numpy as np
import pytest

from rlga_ros.core.baseline import TTDLearner
from rlga_ros.core.config import BaselineParams, ConvergenceParams, RLGAParams, TTDParams
from rlga_ros.core.evaluation import EvalResult
from rlga_ros.core.maps import Pose
from rlga_ros.core.protocol import Act, Observation, Teleport
from rlga_ros.core.rlga import RLGALearner
from rlga_ros.core.session import LearningSession


@dataclass
class Frame:
    pose: Pose
    ranges: np.ndarray = None
    bumper: bool = False


class Lane:
    """Position 0..19 drifts +1 per step; actions shift it by -2, -1, 0, +1; now and then a gust pushes
    it 3 cells either way (like sonar noise and wall changes, it keeps showing the learner new states).
    Band 6..12 is proper."""

    n_states, n_actions = 20, 4
    failure_negatives = 3
    episode_steps = None
    name = "lane"

    def __init__(self, seed=0, gusts=0.1):
        self.p = 6
        self.acts = 0
        self.rng = np.random.default_rng(seed)
        self.gusts = gusts

    def sample_start(self, rng):
        return Pose(float(rng.integers(6, 10)), 0.0, 0.0)

    def obs(self):
        r = 0.0 if 6 <= self.p <= 12 else -1.0
        return Observation(state=self.p, reward=r, frame=Frame(Pose(float(self.p), 0.0, 0.0)))

    def apply(self, cmd):
        if isinstance(cmd, Teleport):
            self.p = int(cmd.pose.x)
        else:
            self.acts += 1
            gust = 3 * self.rng.choice((-1, 1)) if self.rng.random() < self.gusts else 0
            self.p = int(np.clip(self.p + (-2, -1, 0, 1)[cmd.action] + 1 + gust, 0, 19))
        return self.obs()


def proper_steps(policy, start=6, steps=300):
    env = Lane(gusts=0.0)
    env.p = start
    run = 0
    for k in range(steps):
        o = env.apply(Act(int(policy[env.p])))
        run = run + 1 if o.reward < 0 else 0
        if run >= 3:
            return k
    return steps


def check(policy):
    n = min(proper_steps(policy, s) for s in (6, 8, 10))
    return EvalResult(steps=300, proper_steps=n, failed=n < 300, negatives=0, episodes=0)


def test_rlga_protocol_backtracks_and_explores():
    env = Lane()
    learner = RLGALearner(
        20,
        4,
        env,
        TTDParams(m=5),
        RLGAParams(backtrack_steps=2, solve_margin=5, population_initial=4),
        np.random.default_rng(0),
    )
    loop = learner.run()
    cmd = next(loop)
    assert isinstance(cmd, Teleport)
    cmds = []
    for _ in range(400):
        cmds.append(cmd)
        cmd = loop.send(env.apply(cmd))
    teleports = [c for c in cmds if isinstance(c, Teleport)]
    assert learner.stats.local_problems >= 1 and learner.stats.generations >= 1
    assert len(teleports) > 3  # chromosome evaluations restart from the same pose
    assert learner.stats.robot_steps == sum(isinstance(c, Act) for c in cmds)
    assert learner.population is not None and 3 <= len(learner.population) <= 20


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_learners_solve_the_lane(algo):
    env = Lane()
    rng = np.random.default_rng(3)
    ttd = TTDParams(beta=0.35, lam=0.8, gamma=0.95, m=10)
    if algo == "rlga":
        learner = RLGALearner(20, 4, env, ttd, RLGAParams(backtrack_steps=3, solve_margin=10), rng)
    else:
        learner = TTDLearner(20, 4, env, ttd, BaselineParams(epsilon=0.2, reset_after_negatives=5), rng)
    session = LearningSession(learner, check, ConvergenceParams(steps=300, check_every_steps=50, budget_minutes=100))
    res = session.run(env)
    assert res.converged, res
    assert proper_steps(learner.greedy(), 7) == 300
    assert res.learning_steps == env.acts  # robot time = executed actions, nothing else


def test_rlga_is_deterministic_for_a_seed():
    def q_after(seed):
        env = Lane()
        learner = RLGALearner(20, 4, env, TTDParams(m=10), RLGAParams(), np.random.default_rng(seed))
        s = LearningSession(learner, check, ConvergenceParams(steps=300, check_every_steps=50, budget_minutes=3))
        s.run(env)
        return learner.q.copy()

    np.testing.assert_array_equal(q_after(5), q_after(5))
    assert not np.array_equal(q_after(5), q_after(6))


def test_budget_stops_unconverged_run():
    env = Lane()
    learner = TTDLearner(20, 4, env, TTDParams(), BaselineParams(epsilon=1.0), np.random.default_rng(0))
    never = lambda policy: EvalResult(1, 0, True, 0, 0)
    s = LearningSession(learner, never, ConvergenceParams(budget_minutes=1.5, check_every_steps=100))
    res = s.run(env)
    assert not res.converged and res.learning_steps == 300 and res.learning_minutes == pytest.approx(1.5)
    assert len(res.checks) == 3 and s.negatives_per_window(0.5).sum() == learner.stats.negatives


def test_last_k_scope_lets_the_ga_change_only_the_states_of_the_last_k_steps():
    """Paper II.C: of M proper greedy steps before a local problem, only the states of the last K may be
    changed by the GA; those of the first M−K are locked as learnt."""
    env = Lane(gusts=0.0)
    k = 2
    for scope in ("last_k", "unlocked"):
        learner = RLGALearner(
            20,
            4,
            env,
            TTDParams(m=5),
            RLGAParams(learnt_margin=k, mutable_scope=scope, markov_filter=False),
            np.random.default_rng(0),
        )
        # a greedy policy that drifts right: states 6, 7, ... until out of the band (3 negatives)
        learner.q[:] = -1.0
        learner.q[:, 2] = 0.0  # action 2 = stay (+1 drift per step)
        env.p = 6
        loop = learner.greedy_until_problem(env.obs())
        cmd = next(loop)
        visited = [env.p]
        try:
            while True:
                o = env.apply(cmd)
                visited.append(o.state)
                cmd = loop.send(o)
        except StopIteration:
            pass
        mask = learner.mutable_mask()
        proper = len(visited) - 3 - 1  # steps before the first negative
        recent = set(visited[proper - k :])
        if scope == "last_k":
            assert set(np.flatnonzero(mask)) == recent
        else:
            assert set(np.flatnonzero(mask)) == set(range(20)) - set(visited[: proper - k])
        assert learner.locked[visited[: proper - k]].all()


def test_certified_judge_refuses_a_policy_that_fails_one_run_in_three():
    """Toy world: a 'policy' that is proper on two of every three runs (deterministically by noise seed)
    passes the paper's single-run rule now and then, never the certificate of every start × 2 rounds."""
    from rlga_ros.core.evaluation import ConvergenceCheck
    from rlga_ros.core.maps import load_map

    world = load_map("test")
    calls = {"n": 0}

    class Flaky(ConvergenceCheck):
        def __call__(self, policy, record=False):  # same plan/bookkeeping, toy runs instead of the sim
            call = self.calls
            self.calls += 1
            passed = 0
            for start, seed in self.plan(call):
                calls["n"] += 1
                if seed % 3 == 0:  # one run in three fails
                    return EvalResult(2000, 100, True, 3, 0, extra={"passed": passed})
                passed += 1
            return EvalResult(2000, 2000, False, 0, 0, extra={"passed": passed})

    paper = Flaky(world, None, None, None, 2000, 0, seed=11, rule="paper")
    cert = Flaky(world, None, None, None, 2000, 0, seed=11, rule="certified", rounds=2)
    assert cert.certificate_runs == 12
    paper_pass = sum(paper(None).converged for _ in range(300))
    cert_pass = sum(cert(None).converged for _ in range(300))
    assert 150 < paper_pass < 250  # ≈ 2/3 of single runs pass
    assert cert_pass <= 6  # (2/3)^12 ≈ 0.8 %: ~2 of 300
    # every start pose is screened in turn, and every certificate covers all starts twice
    plan = cert.plan(4)
    assert plan[0][0] == world.starts[4 % len(world.starts)]
    assert sorted(world.starts.index(p) for p, _ in plan) == sorted(list(range(6)) * 2)
    assert len({s for _, s in plan}) == 12  # fresh noise seed for every run
