"""Steady vector of known chains and the transition model's estimate."""

import numpy as np
import pytest

from rlga_ros.core.config import RLGAParams, TTDParams, load_task_config
from rlga_ros.core.learning import build_run
from rlga_ros.core.markov import TransitionModel, steady_vector
from rlga_ros.core.rlga import RLGALearner


def test_two_state_chain_closed_form():
    a, b = 0.3, 0.1
    p = np.array([[1 - a, a], [b, 1 - b]])
    chi = steady_vector(p)
    np.testing.assert_allclose(chi, [b / (a + b), a / (a + b)], atol=1e-10)
    np.testing.assert_allclose(chi @ p, chi, atol=1e-12)


def test_periodic_chain_converges_to_uniform():
    p = np.array([[0, 1, 0], [0, 0, 1], [1, 0, 0]], dtype=float)
    np.testing.assert_allclose(steady_vector(p), [1 / 3] * 3, atol=1e-10)


def test_transient_states_get_zero():
    # 0 → 1 → {2 ⇄ 3}: states 0 and 1 are transient
    p = np.array([[0, 1, 0, 0], [0, 0.5, 0.5, 0], [0, 0, 0.2, 0.8], [0, 0, 0.6, 0.4]])
    chi = steady_vector(p)
    assert chi[0] == 0 and chi[1] == 0
    np.testing.assert_allclose(chi[2:], [0.6 / 1.4, 0.8 / 1.4], atol=1e-10)


def test_rejects_non_stochastic():
    with pytest.raises(ValueError, match="row 1"):
        steady_vector(np.array([[1.0, 0.0], [0.5, 0.4]]))
    with pytest.raises(ValueError):
        steady_vector(np.array([[np.nan, 1.0], [0.5, 0.5]]))


def test_model_estimates_p_and_handles_dangling_and_unvisited():
    tm = TransitionModel(5)
    tm.add_sequence(np.array([0, 1, 2, 1, 2, 1, 3]))  # 3 is dangling (trajectory cut after it)
    p = tm.transition_matrix()
    np.testing.assert_allclose(p.sum(1), 1.0)
    np.testing.assert_allclose(p[1], [0, 0, 2 / 3, 1 / 3, 0])
    np.testing.assert_allclose(p[3], [1, 0, 0, 0, 0])  # the trajectory ended in 3: restart where it began
    active = tm.active_states()
    assert not active[4]  # never visited
    assert active[:4].all()


def test_empty_model_has_no_active_states():
    assert not TransitionModel(4).active_states().any()


def test_trajectory_ends_keep_unleft_groups_from_absorbing_chi():
    # two trajectories; the first loops 1 ⇄ 2 and ends there, the second visits 3 → 4 and ends.
    tm = TransitionModel(6)
    tm.add_sequence(np.array([0, 1, 2, 1, 2, 1, 2]))
    tm.add_sequence(np.array([3, 4, 4, 4]))
    chi = tm.steady_vector()
    np.testing.assert_allclose(chi @ tm.transition_matrix(), chi, atol=1e-12)
    assert (chi[:5] > 1e-3).all() and chi[5] == 0  # every visited state keeps a share; 5 never seen
    # without the end links {1, 2} and {4} would be closed classes and 0, 3 would get nothing
    tm.ends[:] = 0
    assert tm.steady_vector()[0] == 0


def test_a_self_looping_failure_state_does_not_absorb_chi_once_the_trajectory_is_closed():
    """The RL-GA computes χ at a local problem; the robot is stuck there, looping on a new state. While
    that trajectory is open the state is never left, forms a closed class and takes all of χ."""
    m = TransitionModel(6)
    for _ in range(5):  # earlier trajectories over states 0..3
        m.add_sequence(np.array([0, 1, 2, 3, 0, 1]))
    m.start(0)
    for s, t in [(0, 1), (1, 2), (2, 5), (5, 5), (5, 5), (5, 5)]:  # the failing run: stuck in new state 5
        m.add(s, t)
    open_chi = m.steady_vector()
    assert open_chi[5] > 0.99  # the defect: one state holds χ
    m.end(5)  # what the learner now does before computing χ
    chi = m.steady_vector()
    assert chi[5] < 0.5 and (chi[:4] > 0.05).all()
    assert m.active_states().sum() == 5


def test_relative_threshold_keeps_frequent_states_first():
    m = TransitionModel(4)
    for _ in range(50):
        m.add_sequence(np.array([0, 1, 0, 1, 0]))
    m.add_sequence(np.array([0, 2]))  # state 2 seen once
    assert m.active_states().tolist() == [True, True, True, False]
    assert m.active_states(relative=0.5).tolist() == [True, True, False, False]


def _stuck_after_a_generation() -> TransitionModel:
    """Earlier closed trajectories over 0..3, then the last chromosome's evaluation: teleported to 0, it
    reaches a new state 5 and loops on it; its trajectory stays open until the next teleport."""
    m = TransitionModel(6)
    for _ in range(5):
        m.add_sequence(np.array([0, 1, 2, 3, 0, 1]))
    m.start(0)
    for s, t in [(0, 1), (1, 2), (2, 5), (5, 5), (5, 5), (5, 5)]:
        m.add(s, t)
    return m


def test_chi_after_a_generation_ends_the_open_trajectory_where_the_robot_is():
    """After every generation ``mutable_mask`` recomputes χ while the last evaluation's trajectory is
    open: its self-looping last state must not absorb χ (measured before: 3 of 137 χ calls of seed 3 left
    1 active state of 28–40 visited). The virtual end is not stored."""
    m = _stuck_after_a_generation()
    before = (m.counts.copy(), m.ends.copy(), m.starts.copy(), m.visits.copy())
    chi = m.steady_vector(open_end=5)
    assert chi[5] < 0.5 and (chi[:4] > 0.05).all()
    assert m.active_states(open_end=5).sum() == 5
    for a, b in zip(before, (m.counts, m.ends, m.starts, m.visits)):
        assert np.array_equal(a, b)
    for close, want in ((True, 5), (False, 1)):  # markov_virtual_end=false keeps the counts' own χ
        learner = RLGALearner(6, 5, None, TTDParams(), RLGAParams(markov_virtual_end=close), np.random.default_rng(0))
        learner.transitions, learner._last_state = m, 5
        assert learner.mutable_mask().sum() == want, close


def _chi_lu(m: TransitionModel, open_end=None) -> np.ndarray:
    return m.steady_vector_solve(open_end)


def test_closed_form_equals_the_linear_solve_on_random_balanced_chains():
    rng = np.random.default_rng(11)
    for trial in range(40):
        n = int(rng.integers(3, 60))
        p = rng.random((n, n)) ** 4
        p /= p.sum(axis=1, keepdims=True)
        m = TransitionModel(n)
        for _ in range(int(rng.integers(1, 12))):
            s = int(rng.integers(0, n))
            seq = [s]
            for _ in range(int(rng.integers(0, 80))):
                s = int(rng.choice(n, p=p[s]))
                seq.append(s)
            m.add_sequence(np.array(seq))
        open_end = None
        if trial % 2:  # an open trajectory, ended virtually where it is
            s = int(rng.integers(0, n))
            m.start(s)
            for _ in range(int(rng.integers(0, 30))):
                t = int(rng.choice(n, p=p[s]))
                m.add(s, t)
                s = t
            open_end = s
        d = m.balanced_flow(open_end)
        assert d is not None
        np.testing.assert_allclose(m.steady_vector(open_end), _chi_lu(m, open_end), rtol=0, atol=1e-12)
        np.testing.assert_allclose(d, m.visits)  # each appearance of a state is left once: χ = visit frequency
        if open_end is not None:
            assert m.balanced_flow() is None  # the open trajectory unbalances the stored counts


def test_an_unbalanced_chain_keeps_the_linear_solve():
    m = _stuck_after_a_generation()
    assert m.balanced_flow() is None
    np.testing.assert_allclose(m.steady_vector(), _chi_lu(m), atol=0)
    assert m.steady_vector()[5] > 0.99


def test_chains_recorded_from_a_learning_run_are_balanced_and_match_the_solve(monkeypatch):
    """Every χ the reference RL-GA computes in a short run (seed 3, the lead's defect seed): balanced once
    the open trajectory is ended virtually, closed form = solve to 1e-12, and no collapse (with the end
    links every visited state is active)."""
    calls = []
    orig = TransitionModel.active_states

    def record(self, threshold=1e-6, relative=0.0, open_end=None):
        mask = orig(self, threshold, relative, open_end)
        calls.append((self.counts.copy(), self.visits.copy(), self.starts.copy(), self.ends.copy(), open_end, mask))
        return mask

    monkeypatch.setattr(TransitionModel, "active_states", record)
    over = {"convergence.budget_minutes": 25.0, "convergence.check_every_steps": 10**7}
    build_run(load_task_config("wall_following", ["manual"], over), 3).run()
    assert len(calls) > 20 and sum(c[4] is not None for c in calls) > 10  # χ with an open trajectory
    for counts, visits, starts, ends, open_end, mask in calls:
        m = TransitionModel(len(visits))
        m.counts, m.visits, m.starts, m.ends = counts, visits, starts, ends
        assert m.balanced_flow(open_end) is not None
        np.testing.assert_allclose(m.steady_vector(open_end), _chi_lu(m, open_end), rtol=0, atol=1e-12)
        assert np.array_equal(mask, (visits > 0) | (starts > 0))
