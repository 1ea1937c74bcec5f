"""Right-wall following: stay inside a distance band from the wall on the right, never touch it.

The reinforcement uses only what the real robot senses (sonars and bumper), so the same definition
works on a Nomad200: negative when a front/right sonar reads closer than ``d_min`` (too close), when
every right-side sonar reads farther than ``d_max`` (too far: no wall on the right), or on bumper
contact; 0 otherwise. Spinning in place is punished by itself: while the robot faces away from the wall
its right sonars see nothing near.
"""

from __future__ import annotations

import numpy as np

from ..config import WallFollowingParams
from ..maps import Pose, WorldMap
from ..simulator import SensorFrame


class WallFollowing:
    name = "wall_following"

    def __init__(self, world: WorldMap, params: WallFollowingParams = WallFollowingParams()):
        if params.d_min >= params.d_max:
            raise ValueError(f"wall_following.d_min ({params.d_min}) must be < d_max ({params.d_max})")
        self.world = world
        self.p = params
        self.failure_negatives = params.failure_negatives
        self._close = np.array(params.close_sonars, dtype=np.int64)
        self._side = np.array(params.side_sonars, dtype=np.int64)

    @property
    def episode_steps(self) -> int | None:
        return None

    def reinforcement(self, frame: SensorFrame) -> float:
        r = frame.ranges
        if frame.bumper or r[self._close].min() < self.p.d_min or r[self._side].min() > self.p.d_max:
            return self.p.negative
        return 0.0

    def done(self, frame: SensorFrame) -> bool:
        return False

    def sample_start(self, rng: np.random.Generator) -> Pose:
        return self.world.sample_start(rng)
