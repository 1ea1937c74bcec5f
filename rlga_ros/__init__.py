"""rlga_ros: reinforcement learning with genetic algorithms and dynamic states, on ROS 2."""
