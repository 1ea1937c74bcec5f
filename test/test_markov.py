"""Steady vector of known chains and the transition model's estimate."""

import numpy as np
import pytest

from rlga_ros.core.markov import TransitionModel, steady_vector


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
