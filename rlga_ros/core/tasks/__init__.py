"""Tasks: what counts as good behaviour, used identically by learning and by evaluation.

A task turns a :class:`~rlga_ros.core.simulator.SensorFrame` into a reinforcement, says when an episode
ends in success, where attempts start, and (through :class:`ProperControl`) when control has failed.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..maps import Pose, WorldMap
from ..simulator import SensorFrame


class Task(Protocol):
    name: str
    failure_negatives: int

    def reinforcement(self, frame: SensorFrame) -> float:
        """Negative when the behaviour is wrong, otherwise 0."""

    def done(self, frame: SensorFrame) -> bool:
        """The episode ended in success (never for continuous tasks)."""

    def sample_start(self, rng: np.random.Generator) -> Pose:
        """A start pose for a new attempt."""

    @property
    def episode_steps(self) -> int | None:
        """Steps an attempt may take (None: unbounded)."""


class ProperControl:
    """Tracks consecutive negative reinforcements; control has failed once ``limit`` are in a row.

    This one rule defines a *local problem* for the RL-GA, the baseline's 'lost' detector (with its own
    limit), the GA fitness, and the convergence check, so learning and evaluation agree.
    """

    __slots__ = ("limit", "run")

    def __init__(self, limit: int):
        self.limit = limit
        self.run = 0

    def update(self, reward: float) -> bool:
        """Feed one reinforcement; True when control has just failed or stays failed."""
        self.run = self.run + 1 if reward < 0 else 0
        return self.run >= self.limit

    def reset(self) -> None:
        self.run = 0


def make_task(name: str, world: WorldMap, config) -> Task:
    """The task ``name`` bound to ``world`` with its parameters from a LearningConfig."""
    if name == "wall_following":
        from .wall_following import WallFollowing

        return WallFollowing(world, config.wall_following)
    if name == "door_traversal":
        from .door_traversal import DoorTraversal

        return DoorTraversal(world, config.door_traversal)
    raise ValueError(f"unknown task {name!r} (expected wall_following or door_traversal)")
