"""ros2 launch rlga_ros learn.launch.py [seed:=1] [mode:=lockstep] [map:=NAME] [out:=DIR] [params_file:=F] [ns:=NS]

The learning graph of ``rlga launch learn`` (sim + encoder + learner) for colcon users: the same nodes with
the same parameters (``test/test_launch_files.py`` compares ``NODES`` with ``rlga_ros.launcher``). What
``rlga launch`` adds and this file does not: readiness waits, clean staged shutdown, exit codes and
``--record`` (run ``python3 -m rlga_ros.nodes.recorder_node`` beside it).
"""

import yaml
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = {"seed": "1", "mode": "lockstep", "map": "", "out": "", "params_file": "", "ns": ""}
# node -> ROS parameters; "{x}" = a launch argument or a derived value; an empty value is left out
NODES = {
    "sim": {"mode": "{mode}", "seed": "{sim_seed}", "map": "{train_map}"},
    "encoder": {"mode": "{mode}"},
    "learner": {"mode": "{mode}", "seed": "{seed}", "out_dir": "{out}", "train_map": "{map}"},
}


def values(args: dict) -> dict:
    """The launch arguments plus what ``rlga launch learn`` derives: the sim's seed, the training map."""
    import os

    from rlga_ros.core.learning import seeds

    v = dict(args)
    v["sim_seed"] = str(seeds(int(v["seed"]))[1])
    v["out"] = os.path.abspath(v["out"] or f"runs/ros-learn-seed{v['seed']}")
    train_map = v["map"]
    if not train_map and v["params_file"]:
        for node in (yaml.safe_load(open(v["params_file"])) or {}).values():
            train_map = ((node or {}).get("ros__parameters") or {}).get("train_map", train_map)
    v["train_map"] = train_map or ""
    return v


def parameters(node: str, v: dict) -> dict:
    out = {}
    for key, val in NODES[node].items():
        if isinstance(val, str):
            val = val.format(**v)
            if val == "":
                continue
            if val.lstrip("-").isdigit():
                val = int(val)
        out[key] = val
    return out


def _nodes(context):
    v = values({k: LaunchConfiguration(k).perform(context) for k in ARGUMENTS})
    files = [v["params_file"]] if v["params_file"] else []
    return [
        Node(
            package="rlga_ros",
            executable=n,
            name=n,
            namespace=v["ns"],
            output="screen",
            parameters=[*files, parameters(n, v)],
        )
        for n in NODES
    ]


def generate_launch_description():
    return LaunchDescription(
        [*(DeclareLaunchArgument(k, default_value=d) for k, d in ARGUMENTS.items()), OpaqueFunction(function=_nodes)]
    )
