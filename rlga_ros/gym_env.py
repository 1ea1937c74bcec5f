"""Gymnasium interface to the learning core: the same simulator, state encoder, task and action set.

``RlgaWallFollowingEnv`` is one robot in one map (the training map by default), stepped one control
period (0.3 s) per :meth:`~RlgaWallFollowingEnv.step`, exactly as :class:`~rlga_ros.core.env.ControlEnv`
does for the RL-GA and TTD learners (readings pass through the same float32 wire conversion). So an
agent trained here sees what they see:

* observation: the SOM state, ``Discrete(220)`` (``obs="state"``, default), or the 16 sonar readings in
  metres, ``Box(0, max_range, (16,), float32)`` (``obs="sonar"``);
* action: ``Discrete(5)``, the angular speeds of :mod:`rlga_ros.core.actions`;
* reward: the task's reinforcement (wall following: −1 too close / too far / contact, else 0);
* ``terminated``: a *local problem* — ``task.failure_negatives`` (3) consecutive negative
  reinforcements, the rule of the RL-GA, the GA fitness and the convergence check — or, in an episodic
  task, success; ``truncated``: ``max_steps`` steps without either.

``reset(seed=…)`` seeds ``self.np_random``, which draws the start pose (``task.sample_start``, as the
learners' random restarts) and the sonar-noise seed of the simulator: same seed, same actions → the same
observations. Registered as ``rlga_ros/WallFollowing-v0`` when this module is imported
(``gymnasium.make("rlga_ros.gym_env:rlga_ros/WallFollowing-v0")`` imports it for you).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from .core.actions import ActionSet
from .core.config import LearningConfig, load_learning_config, task_preset
from .core.env import ControlEnv
from .core.learning_maps import one_learning_map
from .core.maps import Pose, load_map
from .core.protocol import Act
from .core.simulator import Simulator
from .core.som import StateEncoder
from .core.tasks import ProperControl, make_task

ENV_ID = "rlga_ros/WallFollowing-v0"
OBS_TYPES = ("state", "sonar")


def default_config(params: tuple[str, ...] = ("manual",), sets: dict | None = None) -> LearningConfig:
    """The wall-following task preset + parameter files + dotted overrides, as ``rlga learn`` builds it."""

    return load_learning_config([task_preset("wall_following"), *params], sets or {})


class RlgaWallFollowingEnv(gym.Env):
    """The core's control loop as a ``gymnasium.Env`` (see the module docstring)."""

    metadata = {"render_modes": []}

    def __init__(
        self,
        obs: str = "state",
        config: LearningConfig | None = None,
        map_name: str | None = None,
        max_steps: int = 2000,
        start: str = "random",
        encoder: StateEncoder | None = None,
        render_mode: str | None = None,
    ):
        if obs not in OBS_TYPES:
            raise ValueError(f"obs must be one of {OBS_TYPES}, got {obs!r}")
        if start not in ("random", "first"):
            raise ValueError(f"start must be 'random' or 'first', got {start!r}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        if render_mode is not None:
            raise ValueError("this environment does not render (render_mode must be None)")
        from .core.learning import resolve_som

        self.cfg = cfg = config or default_config()
        self.obs_type, self.max_steps, self.start = obs, int(max_steps), start
        self.world = load_map(one_learning_map(map_name or cfg.train_map, "the Gymnasium environment"))
        self.encoder = encoder or StateEncoder.load(resolve_som(cfg.som))
        self.actions = ActionSet(linear_speed=cfg.robot.linear_speed)
        self.task = make_task(cfg.task, self.world, cfg)
        self.sim = Simulator(self.world, cfg.robot, cfg.sonar, seed=0)
        self.control = ControlEnv(self.sim, self.encoder, self.task, self.actions)
        self.action_space = spaces.Discrete(self.actions.n)
        if obs == "state":
            self.observation_space = spaces.Discrete(self.encoder.n_states)
        else:
            n = int(self.sim.sense().ranges.size)
            self.observation_space = spaces.Box(0.0, float(cfg.sonar.max_range), (n,), np.float32)
        self._pc = ProperControl(self.task.failure_negatives)
        limit = self.task.episode_steps
        self._cap = self.max_steps if limit is None else min(self.max_steps, limit)
        self._steps = 0
        self._obs = None

    # ------------------------------------------------------------------------------------------------
    def _convert(self, o) -> Any:
        if self.obs_type == "state":
            return int(o.state)
        return np.asarray(o.frame.ranges, dtype=np.float32)

    def _info(self, o) -> dict:
        p = o.frame.pose
        return {
            "state": int(o.state),
            "pose": (float(p.x), float(p.y), float(p.theta)),
            "reward_negative": bool(o.reward < 0),
            "steps": self._steps,
        }

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        options = options or {}
        pose = options.get("pose")
        if pose is None:
            pose = self.task.sample_start(self.np_random) if self.start == "random" else self.world.starts[0]
        elif not isinstance(pose, Pose):
            pose = Pose(*pose)
        noise_seed = int(self.np_random.integers(2**63))
        o = self.control.observe(self.sim.reset(pose, seed=noise_seed))
        self._pc.reset()
        self._steps = 0
        self._obs = o
        return self._convert(o), self._info(o)

    def step(self, action):
        if self._obs is None:
            raise RuntimeError("call reset() before step()")
        if not self.action_space.contains(action):
            raise ValueError(f"action {action!r} not in {self.action_space}")
        o = self.control.apply(Act(int(action)))
        self._steps += 1
        self._obs = o
        local_problem = self._pc.update(o.reward)
        terminated = bool(local_problem or o.done)
        truncated = bool(not terminated and self._steps >= self._cap)
        info = self._info(o)
        info["local_problem"] = bool(local_problem)
        info["success"] = bool(o.done)
        return self._convert(o), float(o.reward), terminated, truncated, info


def register() -> None:
    """Register :data:`ENV_ID` (idempotent)."""
    if ENV_ID not in gym.registry:
        gym.register(id=ENV_ID, entry_point="rlga_ros.gym_env:RlgaWallFollowingEnv")


register()
