"""ros2 launch rlga_ros execute.launch.py policy:=DIR [mode:=lockstep] [map:=NAME] [params_file:=F] [ns:=NS]

The execution graph of ``rlga launch execute`` (sim + executor driving a saved policy) for colcon users:
the same nodes with the same parameters (``test/test_launch_files.py`` compares ``NODES`` with
``rlga_ros.launcher``). Against a real robot start only the executor (``ros2 run rlga_ros executor``
with ``config/nodes/executor_nomad.yaml``), as ``rlga launch execute-external`` does.
"""

from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

ARGUMENTS = {"policy": "", "mode": "lockstep", "map": "", "params_file": "", "ns": ""}
# node -> ROS parameters; "{x}" = a launch argument; an empty value is left out
NODES = {
    "sim": {"mode": "{mode}", "map": "{map}"},
    "executor": {"use_sim_time": True, "policy_dir": "{policy}", "mode": "{mode}"},
}


def values(args: dict) -> dict:
    import os

    if not args["policy"]:
        raise RuntimeError("execute.launch.py: policy:=DIR is required (an artefact directory from a learner)")
    return dict(args, policy=os.path.abspath(args["policy"]))


def parameters(node: str, v: dict) -> dict:
    out = {}
    for key, val in NODES[node].items():
        if isinstance(val, str):
            val = val.format(**v)
            if val == "":
                continue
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
