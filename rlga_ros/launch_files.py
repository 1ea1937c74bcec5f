"""What ``launch/*.launch.py`` start, defined once: ``ros2 launch rlga_ros learn.launch.py`` and
``execute.launch.py`` (for colcon users) start the nodes of ``rlga launch learn|execute`` with the same
parameters.

The node list of a scenario is :data:`rlga_ros.launcher.SCENARIOS`; this module adds each launch
file's arguments (:data:`ARGUMENTS`), the ROS parameters each node gets from them (:data:`TEMPLATES`)
and what ``rlga launch`` derives from them (:func:`values`). ``test/test_launch_files.py`` holds
:func:`node_parameters` against :func:`rlga_ros.launcher.node_commands`. Only :func:`description`
imports ``launch``/``launch_ros`` (a ROS install); the rest runs without them.
"""

from __future__ import annotations

import os

import yaml

from .launcher import SCENARIOS

# scenario -> launch argument -> default
ARGUMENTS = {
    "learn": {"seed": "1", "mode": "lockstep", "map": "", "out": "", "params_file": "", "ns": ""},
    "execute": {"policy": "", "mode": "lockstep", "map": "", "params_file": "", "ns": ""},
}
# scenario -> node -> ROS parameters; "{x}" = a launch argument or a derived value; an empty value is left out
TEMPLATES = {
    "learn": {
        "sim": {"mode": "{mode}", "seed": "{sim_seed}", "map": "{train_map}"},
        "encoder": {"mode": "{mode}"},
        "learner": {"mode": "{mode}", "seed": "{seed}", "out_dir": "{out}", "train_map": "{map}"},
    },
    "execute": {
        "sim": {"mode": "{mode}", "map": "{map}"},
        "executor": {"use_sim_time": True, "policy_dir": "{policy}", "mode": "{mode}"},
    },
}
# scenarios whose integer-looking values are passed as integers (the seeds)
_INTEGERS = {"learn"}


def values(scenario: str, args: dict) -> dict:
    """The launch arguments plus what ``rlga launch`` derives from them (learn: the sim's seed, the
    training map; execute: the policy directory made absolute)."""
    v = dict(ARGUMENTS[scenario], **args)
    if scenario == "execute":
        if not v["policy"]:
            raise RuntimeError("execute.launch.py: policy:=DIR is required (an artefact directory from a learner)")
        return dict(v, policy=os.path.abspath(v["policy"]))
    from .core.learning import seeds

    v["sim_seed"] = str(seeds(int(v["seed"]))[1])
    v["out"] = os.path.abspath(v["out"] or f"runs/ros-learn-seed{v['seed']}")
    train_map = v["map"]
    if not train_map and v["params_file"]:
        with open(v["params_file"]) as f:
            for node in (yaml.safe_load(f) or {}).values():
                train_map = ((node or {}).get("ros__parameters") or {}).get("train_map", train_map)
    v["train_map"] = train_map or ""
    return v


def parameters(scenario: str, node: str, v: dict) -> dict:
    """The ROS parameters of ``node`` for the derived values ``v`` (:func:`values`)."""
    out = {}
    for key, val in TEMPLATES[scenario][node].items():
        if isinstance(val, str):
            val = val.format(**v)
            if val == "":
                continue
            if scenario in _INTEGERS and val.lstrip("-").isdigit():
                val = int(val)
        out[key] = val
    return out


def node_parameters(scenario: str, args: dict) -> dict[str, dict]:
    """node -> ROS parameters, in the launcher's node order, for the launch arguments ``args``."""
    v = values(scenario, args)
    return {n: parameters(scenario, n, v) for n in SCENARIOS[scenario]}


def description(scenario: str):
    """The ``LaunchDescription`` of ``launch/<scenario>.launch.py`` (needs ``launch`` and ``launch_ros``)."""
    from launch.actions import DeclareLaunchArgument, OpaqueFunction
    from launch.substitutions import LaunchConfiguration
    from launch_ros.actions import Node

    from launch import LaunchDescription

    def nodes(context):
        args = {k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS[scenario]}
        files = [args["params_file"]] if args["params_file"] else []
        return [
            Node(
                package="rlga_ros",
                executable=n,
                name=n,
                namespace=args["ns"],
                output="screen",
                parameters=[*files, params],
            )
            for n, params in node_parameters(scenario, args).items()
        ]

    declared = [DeclareLaunchArgument(k, default_value=d) for k, d in ARGUMENTS[scenario].items()]
    return LaunchDescription([*declared, OpaqueFunction(function=nodes)])
