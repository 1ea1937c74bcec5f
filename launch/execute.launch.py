"""ros2 launch rlga_ros execute.launch.py policy:=DIR [mode:=lockstep] [map:=NAME] [params_file:=F] [ns:=NS]

The execution graph of ``rlga launch execute`` (sim + executor driving a saved policy) for colcon users:
the same nodes with the same parameters, defined once in ``rlga_ros.launch_files`` (``test/test_launch_files.py``
compares them with ``rlga_ros.launcher``). Against a real robot start only the executor (``ros2 run rlga_ros
executor`` with ``config/nodes/executor_nomad.yaml``), as ``rlga launch execute-external`` does.
"""

from rlga_ros.launch_files import description


def generate_launch_description():
    return description("execute")
