"""TTD(λ,m) against hand-computed returns and the paper's recursion written literally."""

import numpy as np
import pytest

from rlga_ros.core.config import TTDParams
from rlga_ros.core.ttd import TTD, greedy_policy, init_q, replay, truncated_return


def literal_z(q, states, rewards, s_next, gamma, lam):
    """Z_{t-m} by the recursion of the paper, newest first (states/rewards oldest first)."""
    m = len(rewards)
    chain = list(states) + [s_next]
    z = rewards[m - 1] + gamma * q[chain[m]].max()
    for k in range(m - 2, -1, -1):
        z = rewards[k] + gamma * (lam * z + (1 - lam) * q[chain[k + 1]].max())
    return z


def test_hand_computed_m3():
    # 3 states, 2 actions; chain s0 -a0-> s1 -a1-> s2 -a0-> s0, rewards -1, 0, -1
    q = np.array([[-0.5, -0.2], [-0.1, -0.4], [-0.3, -0.6]])
    g, lam, beta = 0.9, 0.5, 0.5
    # by hand: Z_{t-1} = r2 + g*max Q(s0) = -1 + 0.9*(-0.2) = -1.18
    #          Z_{t-2} = r1 + g*(lam*Z_{t-1} + (1-lam)*max Q(s2)) = 0 + 0.9*(0.5*-1.18 + 0.5*-0.3) = -0.666
    #          Z_{t-3} = r0 + g*(lam*Z_{t-2} + (1-lam)*max Q(s1)) = -1 + 0.9*(0.5*-0.666 + 0.5*-0.1) = -1.3447
    expected_z = -1.3447
    t = TTD(q, TTDParams(beta=beta, lam=lam, gamma=g, m=3))
    t.observe(0, 0, -1.0, 1)
    t.observe(1, 1, 0.0, 2)
    assert q[0, 0] == -0.5  # nothing updated before m triples are remembered
    t.observe(2, 0, -1.0, 0)
    assert q[0, 0] == pytest.approx(-0.5 + beta * (expected_z - -0.5), abs=1e-12)
    assert t.updates == 1


@pytest.mark.parametrize(
    "m,lam,gamma",
    [(1, 0.8, 0.95), (5, 0.8, 0.95), (30, 0.8, 0.95), (53, 0.869965, 0.796462), (7, 0.0, 0.9), (7, 1.0, 0.9)],
)
def test_vectorised_return_equals_recursion(m, lam, gamma):
    rng = np.random.default_rng(m)
    q = rng.uniform(-1, 0, (20, 5))
    states = rng.integers(0, 20, m)
    rewards = rng.choice([0.0, -1.0], m)
    s_next = int(rng.integers(20))
    mx = np.array([q[s].max() for s in list(states[1:]) + [s_next]])
    assert truncated_return(rewards, mx, gamma, lam) == pytest.approx(literal_z(q, states, rewards, s_next, gamma, lam))
    q2 = q.copy()
    t = TTD(q2, TTDParams(beta=0.3, lam=lam, gamma=gamma, m=m))
    for k in range(m):
        t.observe(int(states[k]), 0, float(rewards[k]), int(states[k + 1]) if k + 1 < m else s_next)
    z = literal_z(q, states, rewards, s_next, gamma, lam)
    assert q2[states[0], 0] == pytest.approx(q[states[0], 0] + 0.3 * (z - q[states[0], 0]))


def test_ring_buffer_over_long_trajectory_matches_literal():
    rng = np.random.default_rng(1)
    p = TTDParams(beta=0.2, lam=0.7, gamma=0.9, m=4)
    q = rng.uniform(-1, 0, (6, 3))
    ref = q.copy()
    traj_s = rng.integers(0, 6, 40)
    traj_a = rng.integers(0, 3, 39)
    traj_r = rng.choice([0.0, -1.0], 39)
    t = TTD(q, p)
    for k in range(39):
        t.observe(int(traj_s[k]), int(traj_a[k]), float(traj_r[k]), int(traj_s[k + 1]))
        if k + 1 >= p.m:
            i = k + 1 - p.m
            z = literal_z(ref, traj_s[i : i + p.m], traj_r[i : i + p.m], traj_s[i + p.m], p.gamma, p.lam)
            ref[traj_s[i], traj_a[i]] += p.beta * (z - ref[traj_s[i], traj_a[i]])
        np.testing.assert_allclose(q, ref, atol=1e-12)


def test_end_flushes_remaining_pairs_and_terminal_bootstraps_zero():
    p = TTDParams(beta=1.0, lam=1.0, gamma=0.5, m=10)
    q = np.full((3, 1), -0.8)
    t = TTD(q, p)
    t.observe(0, 0, 0.0, 1)
    t.observe(1, 0, -1.0, 2)
    t.end(2, terminal=True)
    assert len(t) == 0 and t.updates == 2
    # beta=1, lam=1: Q(s1) = -1 + 0.5*0 (terminal);  Q(s0) = 0 + 0.5*(-1 + 0.5*0) = -0.5
    assert q[1, 0] == pytest.approx(-1.0)
    assert q[0, 0] == pytest.approx(-0.5)


def test_init_q_random_non_positive_and_greedy_ties():
    q = init_q(220, 5, np.random.default_rng(0), -1.0)
    assert q.shape == (220, 5) and (q <= 0).all() and (q >= -1).all() and len(np.unique(q)) > 1000
    assert list(greedy_policy(np.array([[0.0, 0.0], [-1.0, -0.5]]))) == [0, 1]


def test_replay_moves_q_towards_the_replayed_return():
    p = TTDParams(beta=0.35, lam=0.8, gamma=0.95, m=30)
    q = np.full((4, 2), -1.0)
    s = np.array([0, 1, 2])
    a = np.array([1, 1, 1])
    r = np.zeros(3)
    replay(q, p, s, a, r, 3, terminal=True, times=5)
    # 5 replays at β = 0.35 close 1 - 0.65^5 ≈ 88 % of the gap; the pair next to the terminal moves most
    assert (q[[0, 1, 2], 1] > -0.3).all() and (q[:, 0] == -1.0).all()
    assert q[0, 1] < q[1, 1] < q[2, 1] == pytest.approx(-(0.65**5))


@pytest.mark.parametrize("terminal", [False, True])
def test_end_equals_one_by_one_literal_updates_with_repeated_states(terminal):
    rng = np.random.default_rng(11)
    p = TTDParams(beta=0.4, lam=0.7, gamma=0.9, m=12)
    q = rng.uniform(-1, 0, (4, 3))  # 4 states: the chain revisits them
    ref = q.copy()
    s = rng.integers(0, 4, 9)
    a = rng.integers(0, 3, 8)
    r = rng.choice([0.0, -1.0], 8)
    t = TTD(q, p)
    for k in range(8):
        t.observe(int(s[k]), int(a[k]), float(r[k]), int(s[k + 1]))
    t.end(int(s[8]), terminal)
    for i in range(8):  # literal: oldest first, each on the updated table
        chain = list(s[i:9])
        boot = 0.0 if terminal else ref[chain[-1]].max()
        z = r[7] + p.gamma * boot
        for k in range(6, i - 1, -1):
            mk = 0.0 if (terminal and k + 1 == 8) else ref[s[k + 1]].max()
            z = r[k] + p.gamma * (p.lam * z + (1 - p.lam) * mk)
        ref[s[i], a[i]] += p.beta * (z - ref[s[i], a[i]])
    np.testing.assert_allclose(q, ref, atol=1e-12)
