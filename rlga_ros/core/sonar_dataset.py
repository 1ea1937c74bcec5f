"""Sonar readings for training the state encoder, collected by wandering in the training map.

The SOM must know every situation a learner will meet, the bad ones included (wall too close, wall
lost, corner ahead), so the wanderer mixes a crude hand-written right-wall follower with runs of random
actions and restarts from random start poses when it is stuck or lost. Seeded: the same seed gives the
same readings.
"""
from __future__ import annotations

import numpy as np

from .actions import ActionSet
from .maps import WorldMap
from .simulator import Simulator


def wander_readings(world: WorldMap, steps: int, seed: int, actions: ActionSet = ActionSet(),
                    random_prob: float = 0.35, sim_kwargs: dict | None = None) -> np.ndarray:
    """(steps, 16) sonar readings from a noisy wall-following wanderer in ``world``."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    rng = np.random.default_rng(seed)
    sim = Simulator(world, seed=seed, **(sim_kwargs or {}))
    frame = sim.reset(world.sample_start(rng))
    out = np.empty((steps, 16), dtype=np.float64)
    hold, held, stuck, lost = 0, 2, 0, 0
    ws = np.array(actions.angular_speeds)
    for k in range(steps):
        r = frame.ranges
        if hold > 0:
            a, hold = held, hold - 1
        elif rng.random() < random_prob:
            held, hold = int(rng.integers(actions.n)), int(rng.integers(1, 8))
            a = held
        else:
            right, front = min(r[11], r[12], r[13]), min(r[15], r[0], r[1])
            if front < 0.6:
                w = ws.max()                      # wall ahead: turn left hard
            elif right > 1.2:
                w = ws.min() / 2                  # no wall: drift right to find one
            else:
                w = float(np.clip(-1.2 * (right - 0.5), ws.min(), ws.max()))
            a = int(np.argmin(np.abs(ws - w)))
        v, w = actions.command(a)
        frame = sim.step(v, w)
        out[k] = frame.ranges
        stuck = stuck + 1 if frame.bumper else 0
        lost = lost + 1 if frame.ranges.min() > 2.0 else 0
        if stuck > 5 or lost > 60:
            frame = sim.teleport(world.sample_start(rng))
            stuck = lost = 0
    return out
