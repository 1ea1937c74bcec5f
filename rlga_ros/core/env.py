"""The headless control loop: simulator + state encoder + task, one control period per command.

This is the in-process stand-in for the node graph (sim → encoder → learner). Observations are made
by :func:`make_observation`, which the learner node calls too, so both see the same values.
"""

from __future__ import annotations

from .actions import ActionSet
from .maps import Pose
from .protocol import Act, Command, Observation, Teleport
from .simulator import SensorFrame, Simulator
from .tasks import Task
from .wire import wire_pose, wire_ranges


def make_observation(frame: SensorFrame, state: int, task: Task) -> Observation:
    """The learner's view of one cycle: state, reinforcement and episode end from one frame."""
    return Observation(state=state, reward=task.reinforcement(frame), frame=frame, done=task.done(frame))


def as_received(frame: SensorFrame) -> SensorFrame:
    """The frame as a node receives it from the simulator node's messages (see :mod:`.wire`)."""
    return SensorFrame(
        frame.step, frame.time, wire_pose(frame.pose), wire_ranges(frame.ranges), frame.bumper, frame.velocity
    )


class ControlEnv:
    """Fulfils learner commands in the pure-Python simulator (lock-step, as fast as the CPU allows)."""

    def __init__(self, sim: Simulator, encoder, task: Task, actions: ActionSet):
        self.sim, self.encoder, self.task, self.actions = sim, encoder, task, actions
        self.last_frame: SensorFrame | None = None  # the simulator's last frame, before the wire

    def observe(self, frame: SensorFrame) -> Observation:
        self.last_frame = frame
        frame = as_received(frame)
        return make_observation(frame, self.encoder.encode(frame.ranges), self.task)

    def apply(self, cmd: Command) -> Observation:
        if isinstance(cmd, Act):
            v, w = self.actions.command(cmd.action)
            return self.observe(self.sim.step(v, w))
        if isinstance(cmd, Teleport):
            if cmd.world is not None and self.task.worlds[cmd.world] is not self.sim.world:
                self.sim.set_world(self.task.worlds[cmd.world])  # several learning maps: the restart's map
            return self.observe(self.sim.teleport(wire_pose(cmd.pose)))
        raise TypeError(f"unknown command {cmd!r}")

    def reset(self, pose: Pose | None = None) -> Observation:
        return self.observe(self.sim.reset(pose))
