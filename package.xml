<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>rlga_ros</name>
  <version>0.1.0</version>
  <description>
    RL-GA for sonar-based mobile robot control: a deterministic pymunk simulator, Kohonen state
    encoding, TTD(lambda, m) and a genetic stage, as a pure Python core with thin rclpy nodes.
  </description>
  <maintainer email="rlga_ros@example.com">rlga_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <!-- optional: the sim publishes /tf and /tf_static live when it is importable -->
  <exec_depend>tf2_msgs</exec_depend>
  <!-- launch/*.launch.py (ros2 launch rlga_ros ...): rlga_ros/launch_files.py builds their description -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
