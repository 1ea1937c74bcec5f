# encoder node (rlga_ros.nodes.encoder_node)
/**:
  ros__parameters:
    som: wall_following     # name in config/som or a path to a .npz
    mode: realtime
    sonar_layout: single_topic
    sonar_topic: sonar
    sonar_frame_format: sonar_%02d
    sensor_qos: auto
    report_every_s: 10.0
