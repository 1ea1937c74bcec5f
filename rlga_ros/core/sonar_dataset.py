"""Sonar readings for training a task's state encoder, collected by a scripted wanderer, and the
encoder layout each task uses.

The SOM must know every situation a learner will meet, the bad ones included (wall too close, wall
lost, corner ahead, door post ahead), so each wanderer mixes a crude hand-written controller for the
task with runs of random actions and restarts from random start poses when it is stuck, lost or done.
Seeded: the same seed gives the same readings.

Why door traversal has its own encoder: the paper reuses the wall-following states (front and right
sonars), but in this simulator that encoder sees nothing beyond 1.2 m and nothing on the left, so the
robot starts 1.5-3 m from the door blind to it and cannot tell the left post from open space: 0 of 21
runs converged in 480 robot-minutes. Front and both sides, clipped at 4 m, see the door from every start
(docs/RESULTS.md, section 5, has both results).
"""

from __future__ import annotations

import math

import numpy as np

from .actions import ActionSet
from .maps import WorldMap
from .simulator import Simulator
from .som import EncoderConfig
from .sonar import SonarConfig

#: encoder layout per task (the second group is the right side for wall following, both sides for doors)
ENCODER_PRESETS: dict[str, EncoderConfig] = {
    "wall_following": EncoderConfig(),
    "door_traversal": EncoderConfig(front_sonars=(13, 14, 15, 0, 1, 2, 3), right_sonars=(4, 5, 11, 12), clip_range=4.0),
}
#: map each task's encoder is trained in (its training map)
TRAINING_MAPS: dict[str, str] = {"wall_following": "training", "door_traversal": "door_100"}


#: The sonar model the shipped encoders were trained with (hard 65° specular cut-off, 2 % random misses),
#: kept when the simulator's default became the soft incidence band without random misses, so that
#: ``rlga train-som`` still reproduces config/som/*.npz byte for byte.
ENCODER_TRAINING_SONAR = SonarConfig(p_specular_miss=0.02, incidence_soft_deg=0.0)


class _RandomRuns:
    """A scripted controller interrupted, with probability ``prob`` per step, by runs of one random
    action held for 1 to ``max_hold`` − 1 steps: the wanderers' way into the situations the script avoids."""

    def __init__(self, rng: np.random.Generator, n_actions: int, prob: float, max_hold: int):
        self.rng, self.n, self.prob, self.max_hold = rng, n_actions, prob, max_hold
        self.hold, self.held = 0, 2

    def choose(self, controller) -> int:
        """The action of this step; ``controller()`` is called only when the script drives."""
        if self.hold > 0:
            self.hold -= 1
            return self.held
        if self.rng.random() < self.prob:
            self.held, self.hold = int(self.rng.integers(self.n)), int(self.rng.integers(1, self.max_hold))
            return self.held
        return controller()


def wander_readings(
    world: WorldMap,
    steps: int,
    seed: int,
    actions: ActionSet = ActionSet(),
    random_prob: float = 0.35,
    sim_kwargs: dict | None = None,
) -> np.ndarray:
    """(steps, 16) sonar readings from a noisy wall-following wanderer in ``world``."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    rng = np.random.default_rng(seed)
    sim = Simulator(world, seed=seed, **{"sonar": ENCODER_TRAINING_SONAR, **(sim_kwargs or {})})
    frame = sim.reset(world.sample_start(rng))
    out = np.empty((steps, 16), dtype=np.float64)
    stuck, lost = 0, 0
    ws = np.array(actions.angular_speeds)
    runs = _RandomRuns(rng, actions.n, random_prob, max_hold=8)

    def follow_right_wall() -> int:
        r = frame.ranges
        right, front = min(r[11], r[12], r[13]), min(r[15], r[0], r[1])
        if front < 0.6:
            w = ws.max()  # wall ahead: turn left hard
        elif right > 1.2:
            w = ws.min() / 2  # no wall: drift right to find one
        else:
            w = float(np.clip(-1.2 * (right - 0.5), ws.min(), ws.max()))
        return int(np.argmin(np.abs(ws - w)))

    for k in range(steps):
        a = runs.choose(follow_right_wall)
        v, w = actions.command(a)
        frame = sim.step(v, w)
        out[k] = frame.ranges
        stuck = stuck + 1 if frame.bumper else 0
        lost = lost + 1 if frame.ranges.min() > 2.0 else 0
        if stuck > 5 or lost > 60:
            frame = sim.teleport(world.sample_start(rng))
            stuck = lost = 0
    return out


def door_readings(
    world: WorldMap,
    steps: int,
    seed: int,
    actions: ActionSet = ActionSet(),
    random_prob: float = 0.4,
    max_attempt: int = 150,
) -> np.ndarray:
    """(steps, 16) sonar readings from a noisy door seeker in a door map: it steers towards a point
    just past the door centre, with runs of random actions; a new start after passing the door, after
    ``max_attempt`` steps, or (sometimes) on contact, so contacts with the posts are in the data too."""
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    if world.door is None:
        raise ValueError(f"map {world.name!r} ({world.source}) has no door: door readings need a door map")
    rng = np.random.default_rng(seed)
    sim = Simulator(world, seed=seed, sonar=ENCODER_TRAINING_SONAR)
    ws = np.array(actions.angular_speeds)
    d = world.door
    nx, ny = math.cos(d.normal), math.sin(d.normal)
    gx, gy = d.center[0] + 0.5 * nx, d.center[1] + 0.5 * ny  # aim just past the door line
    frame = sim.reset(world.sample_start(rng))
    out = np.empty((steps, 16), dtype=np.float64)
    n = 0
    runs = _RandomRuns(rng, actions.n, random_prob, max_hold=6)

    def seek_door() -> int:
        p = frame.pose
        bearing = math.remainder(math.atan2(gy - p.y, gx - p.x) - p.theta, 2.0 * math.pi)
        return int(np.argmin(np.abs(ws - np.clip(1.5 * bearing, ws.min(), ws.max()))))

    for k in range(steps):
        frame = sim.step(*actions.command(runs.choose(seek_door)))
        out[k] = frame.ranges
        n += 1
        passed = (frame.pose.x - d.center[0]) * nx + (frame.pose.y - d.center[1]) * ny > 0.3
        if passed or n > max_attempt or (frame.bumper and rng.random() < 0.3):
            frame = sim.teleport(world.sample_start(rng))
            n = 0
    return out


def task_readings(task: str, world: WorldMap, steps: int, seed: int) -> np.ndarray:
    """Training readings for ``task``'s encoder (the wall-following or the door wanderer)."""
    if task == "wall_following":
        return wander_readings(world, steps, seed)
    if task == "door_traversal":
        return door_readings(world, steps, seed)
    raise ValueError(f"task: no sonar wanderer for {task!r} (wall_following, door_traversal)")
