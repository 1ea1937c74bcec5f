"""rlga_ros: RL-GA robot learning (reinforcement learning + genetic algorithm + dynamic states) on ROS 2.

For scripts, the pure core's main entry points are names of this package (README "Scripting")::

    import rlga_ros as rg
    cfg = rg.load_task_config("wall_following", ["manual"], {"convergence.budget_minutes": 30})
    run = rg.build_run(cfg, seed=22)       # maps, simulator, encoder, task, learner, convergence check
    result = run.run()                     # headless, lock-step: the same run as `rlga learn --seed 22`
    run.save("runs/scripted")              # the artefact `rlga evaluate` and the executor read
    saved = rg.SavedPolicy.load("runs/scripted")

They are imported on first use (PEP 562 ``__getattr__``), so ``import rlga_ros`` alone loads neither numpy
nor rclpy; the ROS node shells stay in :mod:`rlga_ros.nodes`.
"""

import os as _os

# The core's matrices are small (220 states): a multi-threaded BLAS only adds hand-off cost, and it
# thrashes when several learners or nodes share the 2 cores (measured: a 220×220 solve 0.6 ms on one
# thread, 1.4 ms with two, 5 ms under load). Applies when rlga_ros is imported before numpy; a value
# set by the user wins.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

#: public name -> the module of rlga_ros that defines it
_API = {
    # configuration
    "LearningConfig": "core.config",
    "load_learning_config": "core.config",
    "load_task_config": "core.config",
    "parse_overrides": "core.config",
    "ConfigError": "core.config",
    # a learning run and what it is made of
    "build_run": "core.learning",
    "LearningRun": "core.learning",
    "resolve_som": "core.learning",
    "SessionResult": "core.session",
    "load_map": "core.maps",
    "WorldMap": "core.maps",
    "Pose": "core.maps",
    "Simulator": "core.simulator",
    "RobotConfig": "core.simulator",
    "SonarConfig": "core.sonar",
    "StateEncoder": "core.som",
    "EncoderConfig": "core.som",
    "train_encoder": "core.som",
    "ActionSet": "core.actions",
    "make_task": "core.tasks",
    "ControlEnv": "core.env",
    # a learnt policy: load it, run it, judge it
    "SavedPolicy": "core.policy",
    "run_policy": "core.evaluation",
    "assess": "core.assessment",
    "RlgaError": "core.errors",
}
__all__ = sorted(_API)


def __getattr__(name: str):
    module = _API.get(name)
    if module is None:
        raise AttributeError(f"module 'rlga_ros' has no attribute {name!r}")
    import importlib

    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # the next lookup is a plain attribute
    return value


def __dir__():
    return sorted(set(globals()) | set(_API))
