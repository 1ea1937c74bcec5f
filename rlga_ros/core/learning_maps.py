"""Several learning maps: ``train_map: training,learn_tloop,...`` (docs/LEARNING.md, "Learning in several maps").

Why: tables searched on the test and training maps pass 0.97-1.00 there and 0.34-0.75 on the unseen
evaluation maps ("The ceiling of a state table"); what the learner sees is what it can fit, so more
walls to learn from is the lever. With several maps the robot moves to the **next map, round robin**, at
every restart where the learner restarts it anyway (a new start pose after a failure the GA gave up on,
or TTD's reset after ``reset_after_negatives``); the GA's own teleports (to the failure's approach) stay
in the map of the failure. Round robin and not a seeded draw: it consumes no random numbers (so the
learner's stream is the single-map run's stream), every map gets its share of restarts by construction,
and a run is as easy to follow as before (restart k is in map ``k mod n``). With one name nothing here is
used: a single-map run is the run it always was, bit for bit.

The map a teleport goes to travels in the command (:class:`~.protocol.Teleport` ``world``: an index into
the list); the headless environment switches its simulator's walls (:meth:`.simulator.Simulator.set_world`),
the compiled loop its packed segments. The node graph's simulator node holds one map: the learner node
refuses a list.
"""

from __future__ import annotations

import numpy as np

from .errors import RlgaError
from .eval_maps import refuse_for_learning
from .fields import ConfigError
from .maps import Pose, WorldMap, load_map

KEY = "train_map"


def map_names(value: str) -> list[str]:
    """The names in a ``train_map`` value: comma-separated, blanks around names ignored."""
    names = [n.strip() for n in str(value).split(",")]
    if not names or any(not n for n in names):
        raise ConfigError(f"{KEY}: {value!r} is not a comma-separated list of map names (an empty name)")
    if len(set(names)) != len(names):
        raise ConfigError(f"{KEY}: {value!r} names a map twice")
    return names


def is_list(value: str) -> bool:
    """True when ``train_map`` names more than one map."""
    return "," in str(value)


def load_learning_maps(value: str) -> tuple[WorldMap, ...]:
    """The maps of ``train_map``, loaded and checked: none may be evaluation-only (:mod:`.eval_maps`)."""
    if not is_list(value):
        return (refuse_for_learning(load_map(value), KEY),)
    worlds = []
    for name in map_names(value):
        try:
            w = load_map(name)
        except RlgaError as e:
            raise ConfigError(f"{KEY}: {e}") from None
        worlds.append(refuse_for_learning(w, KEY))
    return tuple(worlds)


class MapRotation:
    """The task in several maps: one task per map (reinforcement, done and episode length from the map the
    robot is in), and :meth:`next_start`, which moves on to the next map round robin.

    ``order`` (an attribute, not a parameter: an experiment's hook, ``scripts/learning_maps_order.py``):
    ``'round_robin'`` (what ``train_map`` lists do) or ``'least_time'``: each restart goes to the map with
    the fewest robot steps so far (ties: the first), to spread the time when restarts are rare."""

    ORDERS = ("round_robin", "least_time")

    def __init__(self, tasks: list, worlds: tuple[WorldMap, ...]):
        if len(tasks) != len(worlds) or len(worlds) < 2:
            raise ValueError("MapRotation needs one task per map and at least two maps")
        self.tasks, self.worlds = list(tasks), tuple(worlds)
        self.index = 0  # the map the robot is in (the first restart goes to map 0)
        self._restarts = 0
        self.steps = [0] * len(worlds)  # robot steps spent in each map up to the last restart
        self._since = 0
        self.order = "round_robin"
        self.name = tasks[0].name
        self.failure_negatives = tasks[0].failure_negatives

    @property
    def current(self):
        return self.tasks[self.index]

    @property
    def world(self) -> WorldMap:
        return self.worlds[self.index]

    @property
    def episode_steps(self) -> int | None:
        return self.current.episode_steps

    def reinforcement(self, frame) -> float:
        return self.current.reinforcement(frame)

    def done(self, frame) -> bool:
        return self.current.done(frame)

    def sample_start(self, rng: np.random.Generator) -> Pose:
        """A start pose in the map the robot is in (no move)."""
        return self.current.sample_start(rng)

    def account(self, robot_steps: int) -> list[int]:
        """Robot steps per map with the ``robot_steps`` so far (the last stretch counted in the current map)."""
        out = list(self.steps)
        out[self.index] += robot_steps - self._since
        return out

    def next_start(self, rng: np.random.Generator, robot_steps: int | None = None) -> tuple[Pose, int]:
        """The restart: the next map (restart k goes to map k mod n) and a start pose there; ``robot_steps``
        (the learner's count so far) books the stretch that ends here to the map it was spent in."""
        if robot_steps is not None:
            self.steps = self.account(robot_steps)
            self._since = robot_steps
        if self.order == "least_time":
            self.index = int(np.argmin(self.steps)) if self._restarts else 0
        elif self.order == "round_robin":
            self.index = self._restarts % len(self.worlds)
        else:
            raise ValueError(f"MapRotation.order: {self.order!r} is not one of {self.ORDERS}")
        self._restarts += 1
        return self.current.sample_start(rng), self.index

    @property
    def restarts(self) -> int:
        return self._restarts


def restart_pose(task, rng: np.random.Generator, robot_steps: int | None = None) -> tuple[Pose, int | None]:
    """Where a learner restarts the robot: (pose, map index) — index None with one map (no move)."""
    if isinstance(task, MapRotation):
        return task.next_start(rng, robot_steps)
    return task.sample_start(rng), None
