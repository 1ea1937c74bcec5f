# executor against a real Nomad200 driver (example): per-transducer topics, each transducer stamped when it
# fires (e.g. 4 ms apart), Bool bumper, best effort. Checked against rlga_ros/nodes/fake_nomad.py
# (test/test_faults_executor.py, rlga bench-graph --only nomad).
#   rlga launch execute-external --policy runs/demo --params-file config/nodes/executor_nomad.yaml \
#       --remap cmd_vel:=/nomad/cmd_vel
/**:
  ros__parameters:
    mode: realtime
    robot:
      control_period: 0.3
    watchdog_s: 0.0                    # 0 = 1.05 control periods (steady wall clock): zero Twist on sensor loss
    sonar_layout: per_topic
    sonar_topic: /nomad/sonar          # /nomad/sonar_00 .. /nomad/sonar_15
    bumper_topic: /nomad/bumper
    bumper_type: bool
    bumper_sync: latest
    sensor_qos: sensor_data
    cycle:
      assembly: window                 # a ring = the newest reading of each transducer within the window
      window_s: 0.15                   # the ring's span (16 x 4 ms) + margin (0 = one control period); a
                                       # reading delayed into the next ring then cannot stay a ring behind
      settle_s: 0.1                    # an incomplete ring is closed 0.1 s (wall) after its first reading
      missing: last                    # a dropped reading: use the transducer's last one ...
      max_age_s: 0.45                  # ... if not older than this (1.5 ring periods), else drop the cycle
      resync_s: 1.0                    # stamps jumping back more than this: driver restart, resynchronise
    max_linear_speed: 0.1524
    max_angular_speed: 0.6
