# sim node (rlga_ros.nodes.sim_node). ROS parameter file: --ros-args --params-file config/nodes/sim.yaml
# Defaults = the headless core's Simulator defaults; robot.* / sonar.* mirror core RobotConfig / SonarConfig.
/**:
  ros__parameters:
    map: training
    seed: 0                 # `rlga launch learn` passes core.learning.seeds(run seed)[1]
    mode: realtime          # realtime | lockstep
    start_index: 0
    sonar_layout: single_topic   # single_topic | per_topic
    sensor_qos: auto        # auto | sensor_data | reliable
    republish_s: 1.0
    robot:                  # the one control period: robot.control_period (sim, encoder, learner, executor)
      control_period: 0.3
      radius: 0.24
      linear_speed: 0.1524
      max_angular_speed: 0.8
      substeps: 6
    sonar:
      min_range: 0.15
      max_range: 6.5
      field_of_view_deg: 25.0
      noise_sigma_m: 0.01
      noise_sigma_rel: 0.01
      p_specular_miss: 0.02
