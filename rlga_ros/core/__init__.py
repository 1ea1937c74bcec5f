"""Pure core of rlga_ros: simulation, state encoding and learning, with no ROS dependency."""
