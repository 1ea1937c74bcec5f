"""Driving a saved greedy policy safely, ROS-free: the artefact consistency check and the wall-time watchdog.

Why here and not in the executor node: both are decisions (is this artefact usable? must the robot
stop now?) that a test can check without DDS, and the node only wires them to timers and topics.
"""

from __future__ import annotations

import numpy as np

__all__ = ["check_policy", "Watchdog"]


def check_policy(policy, q, n_states: int, n_actions: int, where: str = "policy") -> None:
    """Raise ``ValueError`` naming the mismatch unless policy, Q-table, SOM and action table fit together.

    An executor that checks this before its first command never dies in a callback on an index error
    (which would leave the robot with its last non-zero command).
    """
    policy = np.asarray(policy)
    q = np.asarray(q)
    if policy.ndim != 1:
        raise ValueError(f"{where}: policy must be a vector of actions, got shape {policy.shape}")
    if len(policy) != n_states:
        raise ValueError(f"{where}: the policy has {len(policy)} states, the state encoder (som.npz) {n_states}")
    if q.ndim != 2 or q.shape != (n_states, n_actions):
        raise ValueError(
            f"{where}: the Q-table has shape {q.shape}, expected ({n_states} states, "
            f"{n_actions} actions of the action table)"
        )
    if not np.issubdtype(policy.dtype, np.integer) and not (
        np.isfinite(policy).all() and (policy == np.round(policy)).all()
    ):
        raise ValueError(f"{where}: policy entries must be integer action indices")
    if len(policy) and (policy.min() < 0 or policy.max() >= n_actions):
        raise ValueError(
            f"{where}: policy uses action {int(policy.max() if policy.max() >= n_actions else policy.min())}"
            f", the action table has {n_actions} (0..{n_actions - 1})"
        )


class Watchdog:
    """Wall-time (monotonic) deadline since the last complete cycle, independent of stamps and sim time.

    ``cycle(now)`` on every complete cycle acted on; ``check(now)`` from a steady timer returns the
    reason to send a zero Twist now (None while fresh). While holding, the zero is repeated every
    ``repeat_s`` (drivers with their own command time-outs keep seeing it).
    """

    def __init__(self, deadline_s: float, repeat_s: float):
        self.deadline_s = float(deadline_s)
        self.repeat_s = float(repeat_s)
        self.last_cycle: float | None = None
        self.last_zero: float | None = None
        self.tripped_after: float | None = None  # wall seconds from the last cycle to the first zero

    def cycle(self, now: float) -> None:
        self.last_cycle = now
        self.last_zero = None
        self.tripped_after = None

    def check(self, now: float) -> str | None:
        if self.last_cycle is None:
            why = "no complete sonar cycle yet"
        elif now - self.last_cycle > self.deadline_s:
            why = f"sonar data stale: no complete cycle for > {1e3 * self.deadline_s:.0f} ms (wall)"
        else:
            return None
        if self.last_zero is not None and now - self.last_zero < self.repeat_s:
            return None
        if self.last_zero is None and self.last_cycle is not None:
            self.tripped_after = now - self.last_cycle
        self.last_zero = now
        return why
