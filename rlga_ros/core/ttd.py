"""Q-table and truncated temporal differences TTD(λ,m) (Cichosz 1995; paper section I).

The learner remembers its last m (state, action, reinforcement) triples. When a new state s_t arrives,
the oldest pair (s_{t-m}, a_{t-m}) is updated towards the truncated λ-return

    Z_{t-k} = r_{t-k} + γ[λ Z_{t-k+1} + (1-λ) max_a Q(s_{t-k+1}, a)],   Z_{t-1} = r_{t-1} + γ max_a Q(s_t, a)
    ΔQ(s_{t-m}, a_{t-m}) = β (Z_{t-m} - Q(s_{t-m}, a_{t-m}))

With Z_t := max_a Q(s_t, a) the recursion unrolls to a dot product (used below, checked in the tests
against the recursion written literally):

    Z_{t-m} = Σ_{i=0}^{m-1} (γλ)^i [r_i + γ(1-λ) M_{i+1}] + (γλ)^m M_m,    M_i = max_a Q(s_i, a)

with i counting from the oldest remembered step. When a trajectory is cut (teleport, end of episode) the
pairs still remembered are updated with the returns available, bootstrapping from the last state, or
from 0 if that state is terminal.
"""

from __future__ import annotations

import functools

import numpy as np

from .config import TTDParams


def init_q(n_states: int, n_actions: int, rng: np.random.Generator, low: float = -1.0) -> np.ndarray:
    """Random non-positive Q-values (paper: Q(s,a) ≤ 0 ∀ s,a), float64 (n_states, n_actions)."""
    if n_states < 1 or n_actions < 1:
        raise ValueError(f"Q-table needs >= 1 state and action, got {n_states}×{n_actions}")
    return rng.uniform(low, 0.0, size=(n_states, n_actions)) if low < 0 else np.zeros((n_states, n_actions))


def greedy_policy(q: np.ndarray) -> np.ndarray:
    """π*(s) = argmax_a Q(s,a) (Eq. 2); ties go to the lowest action index."""
    return np.argmax(q, axis=1)


def truncated_return(rewards: np.ndarray, next_max: np.ndarray, gamma: float, lam: float) -> float:
    """Z for the oldest step of a chain: rewards r_0..r_{k-1}, next_max M_1..M_k (M_k is the bootstrap)."""
    k = len(rewards)
    w = (gamma * lam) ** np.arange(k)
    c = rewards + gamma * (1.0 - lam) * next_max
    return float(w @ c + (gamma * lam) ** k * next_max[-1])


@functools.lru_cache(maxsize=16)
def _ring_tables(m: int, gamma: float, lam: float) -> tuple[np.ndarray, np.ndarray, float]:
    """(ring order per head, (γλ)^i weights, (γλ)^m): shared by every TTD instance with these parameters
    (the RL-GA starts one per chromosome evaluation)."""
    order = (np.arange(m)[None, :] + np.arange(m)[:, None]) % m
    gl = gamma * lam
    return order, gl ** np.arange(m), gl**m


class TTD:
    """On-line TTD(λ,m) updates of a shared Q-table.

    One instance follows one continuous trajectory; call :meth:`observe` once per control step and
    :meth:`end` when the trajectory is cut. Several instances may update the same table in turn.
    """

    def __init__(self, q: np.ndarray, params: TTDParams):
        self.q = q
        self.p = params
        m = params.m
        self._s = np.zeros(m, dtype=np.int64)
        self._a = np.zeros(m, dtype=np.int64)
        self._r = np.zeros(m, dtype=np.float64)
        self._n = 0  # triples remembered
        self._head = 0  # ring index of the oldest
        self._order, self._w, self._wm = _ring_tables(m, params.gamma, params.lam)
        self._c = params.gamma * (1.0 - params.lam)
        self.updates = 0

    def __len__(self) -> int:
        return self._n

    def observe(self, s: int, a: int, r: float, s_next: int) -> None:
        """Record (s, a, r) that led to ``s_next``; update the pair m steps back once m are remembered."""
        m = self.p.m
        i = (self._head + self._n) % m
        self._s[i], self._a[i], self._r[i] = s, a, r
        self._n += 1
        if self._n == m:
            order = self._order[self._head]
            states = self._s[order]
            nxt = np.empty(m, dtype=np.int64)
            nxt[:-1] = states[1:]
            nxt[-1] = s_next
            mx = self.q[nxt].max(axis=1)
            z = float(self._w @ (self._r[order] + self._c * mx) + self._wm * mx[-1])
            self._update(int(states[0]), int(self._a[self._head]), z)
            self._head = (self._head + 1) % m
            self._n -= 1

    def end(self, s_last: int, terminal: bool = False) -> None:
        """The trajectory is cut at ``s_last``: update every remembered pair, oldest first, with its
        truncated return. Each update sees the Q-values changed by the ones before it (a later pair's
        bootstrap may be the state just updated), exactly as if the pairs were updated one by one.
        Plain floats: the chains are short (< m) and this runs at every teleport of the RL-GA."""
        n = self._n
        if n == 0:
            self._head = 0
            return
        order = self._order[self._head][:n]
        states = self._s[order].tolist()
        actions = self._a[order].tolist()
        rewards = self._r[order].tolist()
        nxt = states[1:] + [int(s_last)]
        mx = self.q[nxt].max(axis=1).tolist()
        if terminal:
            mx[-1] = 0.0
        g, lam, beta = self.p.gamma, self.p.lam, self.p.beta
        gl, gml = g * lam, g * (1.0 - lam)
        q = self.q
        for i in range(n):
            z = mx[-1]
            for k in range(n - 1, i - 1, -1):
                z = rewards[k] + gml * mx[k] + gl * z
            s, a = states[i], actions[i]
            q[s, a] += beta * (z - q[s, a])
            self.updates += 1
            new_max = max(q[s].tolist())  # a 5-element row: the builtin is 4x faster than ndarray.max
            for k in range(i + 1, n):
                if nxt[k] == s and not (terminal and k == n - 1):
                    mx[k] = new_max
        self._n = 0
        self._head = 0

    def _update(self, s: int, a: int, z: float) -> None:
        self.q[s, a] += self.p.beta * (z - self.q[s, a])
        self.updates += 1


def replay(
    q: np.ndarray,
    params: TTDParams,
    states: np.ndarray,
    actions: np.ndarray,
    rewards: np.ndarray,
    s_last: int,
    terminal: bool = False,
    times: int = 1,
) -> None:
    """Replay a recorded sequence off-line ``times`` times through TTD(λ,m) (paper II.B)."""
    for _ in range(times):
        t = TTD(q, params)
        for k in range(len(actions)):
            nxt = states[k + 1] if k + 1 < len(states) else s_last
            t.observe(int(states[k]), int(actions[k]), float(rewards[k]), int(nxt))
        t.end(s_last, terminal)
