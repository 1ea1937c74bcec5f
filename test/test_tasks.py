"""Reinforcement and proper-control rules of both tasks, on hand-made frames."""

import math

import numpy as np
import pytest

from rlga_ros.core.config import LearningConfig
from rlga_ros.core.maps import Pose, load_map
from rlga_ros.core.simulator import SensorFrame
from rlga_ros.core.tasks import ProperControl, make_task


def frame(ranges=None, bumper=False, pose=Pose(0, 0, 0)):
    r = np.full(16, 3.0) if ranges is None else np.asarray(ranges, float)
    return SensorFrame(step=0, time=0.0, pose=pose, ranges=r, bumper=bumper, velocity=(0.0, 0.0))


def with_right(d, front=3.0):
    r = np.full(16, 3.0)
    r[[11, 12, 13]] = d
    r[[15, 0, 1]] = front
    return r


@pytest.fixture
def wall():
    return make_task("wall_following", load_map("training"), LearningConfig())


def test_wall_following_band(wall):
    assert wall.reinforcement(frame(with_right(0.5))) == 0.0
    assert wall.reinforcement(frame(with_right(0.9))) == -1.0  # too far: no wall on the right
    assert wall.reinforcement(frame(with_right(0.2))) == -1.0  # too close
    assert wall.reinforcement(frame(with_right(0.5, front=0.2))) == -1.0  # about to hit a wall ahead
    assert wall.reinforcement(frame(with_right(0.5), bumper=True)) == -1.0
    r = with_right(3.0)
    r[12] = 0.6  # one side sonar sees the wall: fine
    assert wall.reinforcement(frame(r)) == 0.0
    assert not wall.done(frame(with_right(0.5)))


def test_proper_control_counts_consecutive_negatives():
    pc = ProperControl(3)
    assert [pc.update(r) for r in (-1, -1, 0, -1, -1, -1, -1)] == [False, False, False, False, False, True, True]


@pytest.fixture
def door():
    return make_task("door_traversal", load_map("door_100"), LearningConfig())


def test_door_rewards_and_success(door):
    d = door.world.door
    cx, cy = d.center
    n = d.normal
    before = Pose(cx - 1.5 * math.cos(n), cy - 1.5 * math.sin(n), n)  # 1.5 m in front, facing it
    assert door.reinforcement(frame(pose=before)) == 0.0
    assert door.reinforcement(frame(pose=before, bumper=True)) == -1.0
    away = Pose(before.x, before.y, n + math.pi)  # facing away from the door
    assert door.reinforcement(frame(pose=away)) == -1.0
    far = Pose(cx - 4.0 * math.cos(n), cy - 4.0 * math.sin(n), n)
    assert door.reinforcement(frame(pose=far)) == -1.0
    through = Pose(cx + 0.5 * math.cos(n), cy + 0.5 * math.sin(n), n)
    assert door.done(frame(pose=through)) and not door.done(frame(pose=before))
    assert door.episode_steps == LearningConfig().door_traversal.episode_steps


def test_door_task_needs_a_door_map():
    with pytest.raises(ValueError, match="has no door"):
        make_task("door_traversal", load_map("training"), LearningConfig())
    with pytest.raises(ValueError, match="unknown task"):
        make_task("juggling", load_map("training"), LearningConfig())
