"""ros2 launch rlga_ros learn.launch.py [seed:=1] [mode:=lockstep] [map:=NAME] [out:=DIR] [params_file:=F] [ns:=NS]

The learning graph of ``rlga launch learn`` (sim + encoder + learner) for colcon users: the same nodes with
the same parameters, defined once in ``rlga_ros.launch_files`` (``test/test_launch_files.py`` compares them
with ``rlga_ros.launcher``). What ``rlga launch`` adds and this file does not: readiness waits, clean staged
shutdown, exit codes and ``--record`` (run ``python3 -m rlga_ros.nodes.recorder_node`` beside it).
"""

from rlga_ros.launch_files import description


def generate_launch_description():
    return description("learn")
