"""What a learner says to the robot and hears back: the contract shared by headless runs and nodes.

A learner is a generator that yields :class:`Act` or :class:`Teleport` commands and is sent one
:class:`Observation` per command. :class:`~rlga_ros.core.env.ControlEnv` fulfils the commands in the
headless simulator; the learner node fulfils the same commands over ROS topics. Because the learner
sees identical observations either way, it learns identical Q-values.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Generator, Union

from .maps import Pose
from .simulator import SensorFrame


@dataclass(frozen=True)
class Act:
    """Execute action ``action`` for one control period (counts as robot time)."""

    action: int


@dataclass(frozen=True)
class Teleport:
    """Put the robot at ``pose`` (simulation only; not robot time); ``world``: the index of the learning map
    to put it in, when there are several (``train_map: a,b``; :mod:`.learning_maps`), None: the map it is in."""

    pose: Pose
    world: int | None = None


Command = Union[Act, Teleport]


@dataclass(frozen=True)
class Observation:
    """One control cycle as the learner sees it: encoder state, reinforcement, raw frame.

    ``done`` marks a task episode that ended in success (the door was traversed).
    """

    state: int
    reward: float
    frame: SensorFrame
    done: bool = False


LearnerLoop = Generator[Command, Observation, None]
