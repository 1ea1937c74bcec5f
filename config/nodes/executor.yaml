# executor node (rlga_ros.nodes.executor_node) on the simulator's topics.
/**:
  ros__parameters:
    policy_dir: ""          # required: an artefact directory (rlga launch --policy DIR sets it)
    mode: realtime
    robot:
      control_period: 0.3
    stale_after_s: 0.0      # 0 = 1.5 control periods
    sonar_layout: single_topic
    sonar_topic: sonar
    sonar_frame_format: sonar_%02d
    bumper_topic: bumper
    bumper_type: range
    bumper_sync: auto       # auto: stamp for range (bumper reading part of the cycle), latest for bool
    sensor_qos: auto
    max_linear_speed: 0.3
    max_angular_speed: 0.8
    report_every_s: 5.0     # status line (wall seconds; 0 = never)
