"""Real-DDS smoke tests: two processes talk over rclpy, on localhost only, per-test domains."""
from __future__ import annotations

import json
import time
import uuid

import pytest

import ros_helpers

pytest.importorskip('rclpy')

PUBLISHER = r'''
import sys, time
import rclpy
from rclpy.executors import ExternalShutdownException
from std_msgs.msg import String

topic, payload = sys.argv[1], sys.argv[2]
rclpy.init()
node = rclpy.create_node('smoke_publisher')
pub = node.create_publisher(String, topic, 10)
node.create_timer(0.1, lambda: pub.publish(String(data=payload)))
print('publishing', flush=True)
deadline = time.monotonic() + 60.0
try:
    while rclpy.ok() and time.monotonic() < deadline:
        rclpy.spin_once(node, timeout_sec=0.1)
except (KeyboardInterrupt, ExternalShutdownException):
    pass
finally:
    node.destroy_node()
    rclpy.try_shutdown()
'''

PRINT_ENV = r'''
import json, os
keys = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY')
print(json.dumps({k: os.environ.get(k) for k in keys}))
'''


def _receive(context, topic: str, timeout: float):
    from rclpy.node import Node
    from rclpy.wait_for_message import wait_for_message
    from std_msgs.msg import String

    node = Node('smoke_listener_' + uuid.uuid4().hex[:8], context=context)
    try:
        return wait_for_message(String, node, topic, time_to_wait=timeout)
    finally:
        node.destroy_node()


def test_two_processes_talk(rclpy_context, ros_env, run_node):
    topic, payload = '/rlga_smoke_' + uuid.uuid4().hex[:8], uuid.uuid4().hex
    proc = run_node(ros_helpers.python_args(PUBLISHER, topic, payload), env=ros_env)
    assert ros_helpers.wait_for_log(proc, 'publishing', timeout=30), proc.read_log()

    t0 = time.monotonic()
    ok, msg = _receive(rclpy_context, topic, timeout=10.0)
    assert ok, f'no message on {topic} within 10 s; publisher log:\n{proc.read_log()}'
    assert msg.data == payload
    assert time.monotonic() - t0 < 10.5
    assert proc.poll() is None, 'publisher died early'


def test_other_domain_is_isolated(rclpy_context, ros_env, ros_domain_id, run_node):
    """A publisher on another domain id must not reach us: per-test domains really separate."""
    other = ros_domain_id % ros_helpers.DOMAIN_MAX + 1
    env = ros_helpers.subprocess_env(other, base=ros_env)
    topic, payload = '/rlga_iso_' + uuid.uuid4().hex[:8], uuid.uuid4().hex
    proc = run_node(ros_helpers.python_args(PUBLISHER, topic, payload), env=env)
    assert ros_helpers.wait_for_log(proc, 'publishing', timeout=30), proc.read_log()
    ok, _ = _receive(rclpy_context, topic, timeout=3.0)
    assert not ok, f'received a message from domain {other} on domain {ros_domain_id}'


def test_subprocess_env_is_localhost_only(ros_env, ros_domain_id, run_node):
    proc = run_node(ros_helpers.python_args(PRINT_ENV), env=ros_env)
    assert proc.wait(timeout=60) == 0, proc.read_log()
    seen = json.loads(proc.read_log().strip().splitlines()[-1])
    assert seen['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert seen['ROS_DOMAIN_ID'] == str(ros_domain_id)
    assert 1 <= ros_domain_id <= 101
    assert seen['ROS_STATIC_PEERS'] == ''
    assert seen['ROS_LOCALHOST_ONLY'] is None


def test_this_process_is_localhost_only():
    import os
    assert os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert 1 <= int(os.environ['ROS_DOMAIN_ID']) <= 101


def test_domain_allocator_gives_fresh_ids():
    alloc = ros_helpers.DomainAllocator(base=100)
    ids = [alloc.next() for _ in range(150)]
    assert all(1 <= i <= 101 for i in ids)
    assert 100 not in ids
    assert len(set(ids[:100])) == 100
    assert ros_helpers.DomainAllocator(5, 'gw1').next() != ros_helpers.DomainAllocator(5, 'gw0').next()
