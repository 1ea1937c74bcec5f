"""Door traversal (paper III.C): go through the door without touching its frame.

Reinforcement is negative on contact with the door frame (bumper), when the robot is farther than
``d_far`` from the door centre, or when it no longer faces the door (bearing to the door centre beyond
``max_bearing_deg``) while still on the near side; 0 otherwise. The episode succeeds once the robot's
centre is ``passed_margin`` beyond the door line within the door's width. It needs the robot pose
relative to the door (odometry on the real robot), which the frame carries.
"""

from __future__ import annotations

import math

import numpy as np

from ..config import DoorTraversalParams
from ..maps import Pose, WorldMap
from ..simulator import SensorFrame


class DoorTraversal:
    name = "door_traversal"

    def __init__(self, world: WorldMap, params: DoorTraversalParams = DoorTraversalParams()):
        if world.door is None:
            raise ValueError(f"map {world.name!r} ({world.source}) has no door: door_traversal needs a door map")
        self.world = world
        self.p = params
        self.failure_negatives = params.failure_negatives
        d = world.door
        self._c = np.array(d.center, dtype=np.float64)
        self._n = np.array([math.cos(d.normal), math.sin(d.normal)])
        self._t = np.array([-self._n[1], self._n[0]])
        self._half = d.width / 2.0
        self._max_bearing = math.radians(params.max_bearing_deg)

    @property
    def episode_steps(self) -> int | None:
        return self.p.episode_steps

    def _rel(self, pose: Pose) -> tuple[float, float]:
        """(along the door normal, along the door line) of the robot centre from the door centre."""
        v = np.array([pose.x, pose.y]) - self._c
        return float(v @ self._n), float(v @ self._t)

    def passed(self, pose: Pose) -> bool:
        along, lateral = self._rel(pose)
        return along > self.p.passed_margin and abs(lateral) < self._half + 0.5

    def reinforcement(self, frame: SensorFrame) -> float:
        pose = frame.pose
        if frame.bumper:
            return self.p.negative
        along, lateral = self._rel(pose)
        if math.hypot(along, lateral) > self.p.d_far:
            return self.p.negative
        if along < 0.0:
            bearing = math.atan2(self._c[1] - pose.y, self._c[0] - pose.x) - pose.theta
            bearing = (bearing + math.pi) % (2 * math.pi) - math.pi
            if abs(bearing) > self._max_bearing:
                return self.p.negative
        return 0.0

    def done(self, frame: SensorFrame) -> bool:
        return self.passed(frame.pose)

    def sample_start(self, rng: np.random.Generator) -> Pose:
        return self.world.sample_start(rng)
