"""The executor: greedy commands from a saved policy, zero Twist on stale data or bumper contact,
driven by a driver-like fake (other topic names, per-transducer topics, std_msgs/Bool bumper)."""
from __future__ import annotations

import uuid

import pytest

import ros_helpers

pytest.importorskip('rclpy')


def test_executor_with_driver_like_fake(rclpy_context, run_node, policy_dir):
    from geometry_msgs.msg import Twist
    from rclpy.node import Node
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import Range
    from std_msgs.msg import Bool

    proc = run_node(ros_helpers.node_args(
        'executor', '-p', f'policy_dir:={policy_dir}', '-p', 'sonar_layout:=per_topic',
        '-p', 'sonar_topic:=/nomad/sonar', '-p', 'sonar_frame_format:=nomad_sonar_%d',
        '-p', 'bumper_topic:=/nomad/bumper_pressed', '-p', 'bumper_type:=bool', '-p', 'control_period:=0.1',
        '-r', 'cmd_vel:=/nomad/cmd_vel'))
    assert ros_helpers.wait_for_log(proc, 'RLGA_READY executor', timeout=30), proc.read_log()
    node = Node('fake_nomad_' + uuid.uuid4().hex[:6], context=rclpy_context)
    sonar = [node.create_publisher(Range, f'/nomad/sonar_{i:02d}', qos_profile_sensor_data) for i in range(16)]
    bumper = node.create_publisher(Bool, '/nomad/bumper_pressed', 10)
    cmds = []
    node.create_subscription(Twist, '/nomad/cmd_vel', cmds.append, 10)
    state = {'sonar': True, 'pressed': False}

    def tick():
        if state['sonar']:
            stamp = node.get_clock().now().to_msg()
            for i, pub in enumerate(sonar):
                m = Range()
                m.header.stamp, m.header.frame_id = stamp, f'nomad_sonar_{i}'
                m.min_range, m.max_range = 0.15, 6.5
                m.range = float('inf') if i in (4, 5, 6) else 0.5   # REP 117 +inf: nothing detected
                pub.publish(m)
        bumper.publish(Bool(data=state['pressed']))

    node.create_timer(0.05, tick)
    moving = lambda: cmds and cmds[-1].linear.x > 0.0   # noqa: E731
    stopped = lambda: len(cmds) >= 2 and cmds[-1].linear.x == cmds[-2].linear.x == 0.0 \
        and cmds[-1].angular.z == 0.0   # noqa: E731
    try:
        assert ros_helpers.spin_until(node, moving, 15), (cmds[-3:], proc.read_log())
        state['pressed'] = True
        assert ros_helpers.spin_until(node, stopped, 5), proc.read_log()
        state['pressed'] = False
        cmds.clear()
        assert ros_helpers.spin_until(node, moving, 5), proc.read_log()
        state['sonar'] = False            # the driver stops publishing: data goes stale
        cmds.clear()
        assert ros_helpers.spin_until(node, stopped, 5), proc.read_log()
    finally:
        node.destroy_node()
    log = proc.read_log()
    assert 'bumper pressed' in log and 'sonar data stale' in log, log
