# executor against a real Nomad200 driver (example): per-transducer topics, Bool bumper, best effort.
#   rlga launch execute-external --policy runs/demo --params-file config/nodes/executor_nomad.yaml \
#       --remap cmd_vel:=/nomad/cmd_vel
/**:
  ros__parameters:
    mode: realtime
    control_period: 0.3
    sonar_layout: per_topic
    sonar_topic: /nomad/sonar          # /nomad/sonar_00 .. /nomad/sonar_15
    bumper_topic: /nomad/bumper
    bumper_type: bool
    sensor_qos: sensor_data
    max_linear_speed: 0.1524
    max_angular_speed: 0.6
