"""A hand-coded right-wall follower on the 16 sonars and the learner's discrete action set.

Why it exists: it calibrates what this simulator allows. If a few lines of geometry follow the walls
of a map properly in nearly every fresh run, a learnt policy that does not has a learning problem; if
this controller also fails at a place, the place (sensor model, action set, band) is hard in itself.

How it steers (every control period, from the raw readings only, as the real robot would):

1. Readings are clipped at ``clip`` m (farther = no wall); the robot-frame point a sonar at angle ``a``
   hit is ``(mount + reading) · (cos a, sin a)`` (11 = -112.5°, 12 = -90°, 13 = -67.5°, 14 = -45°).
2. **Front obstacle** (a concave corner, a pillar ahead): sonar 15 or 0 below ``front_turn``, sonar 1
   below ``front_left_turn`` or sonar 14 below ``front_right_turn``: turn left as sharply as the action
   set allows.
3. **Corner latch**: a wall end and a straight wall look alike to three 25° cones at one instant, so
   the controller remembers one bit. It is set when 13 loses the wall while 12 still sees it (the wall
   ends ahead-right) and cleared when 13 and 14 both see a wall again (the corner is rounded).
4. **Wall on the right** (latch clear, 11 and 13 both echo from points ≥ ``min_wall_span`` apart): the
   line through their hit points gives the wall's direction ``phi`` relative to the heading and the
   body's distance ``d`` to it; the desired heading relative to the wall is
   ``-clip(k_dist · (d - target), ±max_approach)``, the angular speed ``k_heading`` times the error.
5. **Otherwise** (latch set, or no wall line): circle the nearest point sonars 9–13 see at bearing
   -90° and body distance ``corner_target`` (``v · sin(bearing) / distance`` holds a point's bearing,
   plus ``k_heading`` times the bearing error); nothing within ``clip``: turn right on an arc of radius
   ``corner_radius``.

The wanted angular speed is then mapped to the action set by error diffusion (the part of it the
chosen action could not give is carried to the next period), so e.g. a wanted -0.2 rad/s becomes the
mean of -0.3 and 0.0 instead of always -0.3. The carry and the latch are the controller's only state;
:meth:`reset` clears them, and the assessment calls it before every run.

The task's band (``wall_following``: any front/right sonar < 0.25 m is too close, all of 11–13 > 0.75 m
too far) fixed ``target`` = 0.45 m; the gains were chosen on the training and test maps only
(docs/LEARNING.md, "Evaluation maps and the reactive baseline").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .actions import ActionSet
from .protocol import Observation


@dataclass(frozen=True)
class ReactiveParams:
    """Gains and thresholds of :class:`ReactiveWallFollower` (SI units, radians)."""

    target: float = 0.45  # body-to-wall distance aimed at [m], the middle of the 0.25–0.75 m band
    k_dist: float = 2.0  # desired approach angle per metre of distance error [rad/m]
    max_approach: float = 0.6  # steepest approach/departure angle to the wall [rad]
    k_heading: float = 1.0  # angular speed per radian of heading error [1/s]
    front_turn: float = 0.65  # sonars 15 and 0 closer than this: turn left hard [m]
    front_left_turn: float = 0.35  # sonar 1 (+22.5°) closer than this: turn left hard [m] (lower: a wall end
    # passed on the left, e.g. a 1.2 m opening, is not a wall ahead)
    front_right_turn: float = 0.45  # sonar 14 (-45°) closer than this: turn left hard [m]
    min_wall_span: float = 0.3  # two hit points closer than this are one point (a wall end) [m]
    corner_target: float = 0.35  # body distance kept while circling a wall end [m]
    corner_radius: float = 0.6  # arc radius around a lost wall (convex corner) [m]
    clip: float = 1.2  # readings beyond this are "no wall" [m]
    mount_radius: float = 0.24  # transducers sit on the body circle [m]
    side: float = 1.0  # +1 follows the wall on the right; -1 mirrors every turn (a broken
    # controller, for the test that the judge can fail it)


class ReactiveWallFollower:
    """``policy(observation) -> action index``: a callable policy for :func:`~.evaluation.run_policy`."""

    def __init__(self, actions: ActionSet = ActionSet(), params: ReactiveParams = ReactiveParams(), n_sonars: int = 16):
        if n_sonars != 16:
            raise ValueError(f"the reactive wall follower needs the 16-sonar ring, got {n_sonars} sonars")
        self.actions, self.p = actions, params
        self._speeds = np.asarray(actions.angular_speeds, dtype=np.float64)
        self._w_max = float(np.max(np.abs(self._speeds)))
        a = np.arange(16) * (2.0 * math.pi / 16)
        self._cos, self._sin = np.cos(a), np.sin(a)
        self._carry, self._corner = 0.0, False
        #: judge it in the kernels (:mod:`.reactive_kernels`) where the rollouts are compiled; off by default
        #: (its own noise stream): ``rlga experiment`` sets it for ``learning.backend: compiled``
        self.compiled_rollouts = False

    def reset(self) -> None:
        """Forget the quantisation carry and the corner latch (a new run)."""
        self._carry, self._corner = 0.0, False

    # -- the control law ------------------------------------------------------------------------
    def _point(self, r: np.ndarray, i: int) -> tuple[float, float]:
        d = self.p.mount_radius + r[i]
        return d * self._cos[i], d * self._sin[i]

    def angular_speed(self, ranges: np.ndarray) -> float:
        """The wanted angular speed [rad/s, CCW positive] for the next set of 16 readings [m] (updates
        the corner latch, so call it once per control period)."""
        p, v = self.p, self.actions.linear_speed
        r = np.minimum(np.asarray(ranges, dtype=np.float64), p.clip)
        if p.side < 0:  # mirrored: sonar i reads what sonar -i would
            r = r[(-np.arange(16)) % 16]
        if min(r[15], r[0]) < p.front_turn or r[1] < p.front_left_turn or r[14] < p.front_right_turn:
            return self._w_max
        if self._corner and r[13] < p.clip and r[14] < p.clip:
            self._corner = False  # a wall ahead-right again: the corner is rounded
        elif r[13] >= p.clip and r[12] < p.clip:
            self._corner = True  # the wall ends ahead-right: round its end
        if not self._corner and r[11] < p.clip and r[13] < p.clip:
            (x1, y1), (x2, y2) = self._point(r, 11), self._point(r, 13)
            span = math.hypot(x2 - x1, y2 - y1)
            if span >= p.min_wall_span:
                phi = math.atan2(y2 - y1, x2 - x1)  # wall direction in the robot frame (0 = parallel)
                # distance from the robot centre to the wall line, minus the body radius
                d = abs(x1 * y2 - x2 * y1) / span - p.mount_radius
                want = -max(-p.max_approach, min(p.max_approach, p.k_dist * (d - p.target)))
                return p.k_heading * (want + phi)
        # rounding a corner, or no wall line on the right: circle the nearest point sonars 9-13 see
        i = min((9, 10, 11, 12, 13), key=lambda k: r[k])
        if r[i] >= p.clip:
            return -v / p.corner_radius
        rho, beta = r[i] + p.mount_radius, (i - 16) * (2.0 * math.pi / 16)
        err = rho - p.mount_radius - p.corner_target
        want = -0.5 * math.pi + max(-p.max_approach, min(p.max_approach, p.k_dist * err))
        return v * math.sin(beta) / rho + p.k_heading * (beta - want)

    def __call__(self, obs: Observation) -> int:
        w = self.p.side * self.angular_speed(obs.frame.ranges) + self._carry
        a = int(np.argmin(np.abs(self._speeds - w)))
        self._carry = max(-self._w_max, min(self._w_max, w - self._speeds[a]))
        return a


def reactive_policy(actions: ActionSet = ActionSet(), **overrides) -> ReactiveWallFollower:
    """A fresh controller with :class:`ReactiveParams` defaults, e.g. ``reactive_policy(side=-1)``."""
    return ReactiveWallFollower(actions, replace(ReactiveParams(), **overrides))
