"""The dynamic number of states: a Markov chain estimated from visits, and its steady vector χ.

Paper II.D: the robot's states form a chain with transition matrix P; the steady vector χ = χP tells
how the robot sees its environment in the long run, and only states with χ(s) ≠ 0 are considered in
learning. Here that means: the GA's operators only change genes of *active* states (χ(s) above a
threshold, 1e-6 by default, i.e. numerically non-zero); every other state follows the greedy policy.
Frequent situations are therefore learnt first and rare ones join as the chain is re-estimated.

Estimation choices (why):
- P is the row-normalised count of observed consecutive-state transitions, plus, for every trajectory
  that ended (the robot was put somewhere else: a GA restart, a reset), one transition from its last
  state to the empirical distribution of trajectory starts. Learning is a renewal process — trajectories
  end and the robot starts again — and without these links any group of states the robot has not
  yet been seen leaving would absorb all of χ (measured: 2 active states of 200 visited). States
  never left and never ended in restart the same way.
- The trajectory the robot is on is still open (its end is counted at the next teleport). The learner
  computes χ with it ended where the robot is (``open_end``: a virtual end, not stored); else a state the
  robot was last seen looping on forms a closed class that absorbs χ (measured: 3 of 136 χ calls of seed 3
  left 1 active state, docs/LEARNING.md).
- With every trajectory closed the flow is balanced and χ = D/ΣD exactly, D(s) = transitions out of s +
  trajectory ends in s = the visits of s: χ is the visit frequency (:meth:`TransitionModel.balanced_flow`),
  no solve. Otherwise χ solves χ(P − I) = 0 over the visited states; failing that, it is the limit of the
  empirical visit frequencies pushed through the lazy chain (P + I)/2, which has the same stationary
  vectors as P but is aperiodic: for a reducible chain the stationary vector the robot's own history
  converges to; transient states decay to exactly 0.
"""

from __future__ import annotations

import numpy as np


def steady_vector(p: np.ndarray, start: np.ndarray | None = None, max_squarings: int = 60) -> np.ndarray:
    """χ with χ = χP for a row-stochastic ``p``: ``start`` times the limit of the lazy chain's powers.

    Repeated squaring reaches (P+I)/2 to the power 2^k in k matrix products, so slowly mixing chains
    (a robot that rarely changes situation) converge as surely as fast ones.
    """
    n = p.shape[0]
    if p.ndim != 2 or p.shape != (n, n):
        raise ValueError(f"transition matrix must be square, got {p.shape}")
    if not np.all(np.isfinite(p)) or np.any(p < 0):
        raise ValueError("transition matrix has negative or non-finite entries")
    rows = p.sum(axis=1)
    if not np.allclose(rows, 1.0, atol=1e-9):
        bad = int(np.argmax(np.abs(rows - 1.0)))
        raise ValueError(f"transition matrix row {bad} sums to {rows[bad]}, not 1")
    x = np.full(n, 1.0 / n) if start is None else np.asarray(start, dtype=np.float64) / np.sum(start)
    a = 0.5 * (p + np.eye(n))
    for _ in range(max_squarings):
        b = a @ a
        b /= b.sum(axis=1, keepdims=True)
        if np.abs(b - a).max() < 1e-15:
            a = b
            break
        a = b
    chi = x @ a
    chi[chi < 1e-14] = 0.0
    return chi / chi.sum()


class TransitionModel:
    """Counts of observed transitions between encoder states; yields P and χ on demand."""

    def __init__(self, n_states: int):
        self.n = n_states
        self.counts = np.zeros((n_states, n_states), dtype=np.float64)
        self.visits = np.zeros(n_states, dtype=np.float64)
        self.starts = np.zeros(n_states, dtype=np.float64)
        self.ends = np.zeros(n_states, dtype=np.float64)

    def start(self, s: int) -> None:
        """A trajectory begins in ``s`` (after a reset or teleport)."""
        self.starts[s] += 1
        self.visits[s] += 1

    def end(self, s: int) -> None:
        """The trajectory that was in ``s`` ends here (the robot is teleported away)."""
        self.ends[s] += 1

    def add(self, s: int, s_next: int) -> None:
        """The robot went from ``s`` to ``s_next`` in one control step."""
        self.counts[s, s_next] += 1
        self.visits[s_next] += 1

    def add_sequence(self, states: np.ndarray) -> None:
        """A complete trajectory: starts at states[0], ends at states[-1]."""
        states = np.asarray(states, dtype=np.int64)
        if len(states) == 0:
            return
        self.start(int(states[0]))
        np.add.at(self.counts, (states[:-1], states[1:]), 1.0)
        np.add.at(self.visits, states[1:], 1.0)
        self.end(int(states[-1]))

    def _ends(self, open_end: int | None) -> np.ndarray:
        """Trajectory ends, with the open trajectory ended at ``open_end`` (a virtual end, not stored)."""
        if open_end is None:
            return self.ends
        ends = self.ends.copy()
        ends[open_end] += 1.0
        return ends

    def transition_matrix(self, open_end: int | None = None) -> np.ndarray:
        """Row-stochastic P: observed transitions, trajectory ends linked to the start distribution."""
        ends = self._ends(open_end)
        restart = self.starts if self.starts.sum() > 0 else (self.visits > 0).astype(np.float64)
        if restart.sum() == 0:
            restart = np.ones(self.n)
        restart = restart / restart.sum()
        p = self.counts + ends[:, None] * restart[None, :]
        out = p.sum(axis=1)
        dangling = out == 0
        p[dangling] = restart
        p[~dangling] /= out[~dangling, None]
        return p

    def balanced_flow(self, open_end: int | None = None) -> np.ndarray | None:
        """D(s) = Σ_s' counts(s, s') + ends(s) when every state's in-flow (transitions in, plus its share
        Σends · starts(s)/Σstarts of the end links) equals D(s), else None.

        Why: P = F/D with the flow F = counts + ends ⊗ starts/Σstarts, so a balanced flow makes D
        stationary (χP = χ for χ = D/ΣD) without a solve. Every closed trajectory balances it (each
        appearance of a state is entered by a transition or a start and left by a transition or an end):
        then χ is the visit frequency. An open trajectory unbalances it by one at both of its ends."""
        ssum = self.starts.sum()
        if ssum <= 0:
            return None
        ends = self._ends(open_end)
        d = self.counts.sum(axis=1) + ends
        inflow = self.counts.sum(axis=0) + ends.sum() * (self.starts / ssum)
        if np.abs(inflow - d).max() > 1e-9 * max(1.0, d.max()):
            return None
        return d

    def steady_vector(self, open_end: int | None = None) -> np.ndarray:
        """χ of the estimated chain; ``open_end``: the state the current trajectory is in, counted as its
        end (a virtual end, not stored: the next teleport stores the real one).

        Balanced chain (every trajectory closed): χ = D/ΣD (:meth:`balanced_flow`), exact. Otherwise,
        with the end links every visited state communicates with the starts, so χ restricted to the
        visited states is the unique solution of χ(P − I) = 0, Σχ = 1: one linear solve (≈1 ms for 220
        states) instead of repeated squaring (≈100 ms here), which stays the fallback."""
        seen = (self.visits > 0) | (self.starts > 0)
        if not seen.any():
            return np.zeros(self.n)
        d = self.balanced_flow(open_end)
        if d is not None:
            return d / d.sum()
        return self.steady_vector_solve(open_end)

    def steady_vector_solve(self, open_end: int | None = None) -> np.ndarray:
        """χ by the linear solve (repeated squaring if the solve is not acceptable), whatever the balance."""
        seen = (self.visits > 0) | (self.starts > 0)
        if not seen.any():
            return np.zeros(self.n)
        p = self.transition_matrix(open_end)
        idx = np.flatnonzero(seen)
        sub = p[np.ix_(idx, idx)]
        if np.allclose(sub.sum(axis=1), 1.0, atol=1e-9):
            a = sub.T - np.eye(len(idx))
            a[-1, :] = 1.0
            b = np.zeros(len(idx))
            b[-1] = 1.0
            try:
                x = np.linalg.solve(a, b)
                if np.all(np.isfinite(x)) and x.min() > -1e-9 and np.allclose(x @ sub, x, atol=1e-9):
                    chi = np.zeros(self.n)
                    chi[idx] = np.clip(x, 0.0, None)
                    return chi / chi.sum()
            except np.linalg.LinAlgError:
                pass
        return steady_vector(p, start=self.visits if self.visits.sum() > 0 else None)

    def active_states(self, threshold: float = 1e-6, relative: float = 0.0, open_end: int | None = None) -> np.ndarray:
        """Boolean mask of states with χ(s) > threshold (the states 'considered in learning'); with
        ``relative`` > 0 also χ(s) ≥ relative / |visited states|, so that rare states join only once the
        robot meets them often enough (the paper's 'frequent situations first'; with every trajectory
        closed χ is the visit frequency, so this keeps the states visited at least ``relative`` times
        the mean visits of a visited state). ``open_end``: as in :meth:`steady_vector`."""
        if self.visits.sum() == 0:
            return np.zeros(self.n, dtype=bool)
        chi = self.steady_vector(open_end)
        mask = chi > threshold
        if relative > 0.0:
            seen = int(((self.visits > 0) | (self.starts > 0)).sum())
            mask &= chi >= relative / max(seen, 1)
        return mask
