"""Real-DDS smoke tests: two processes talk over rclpy, on localhost only, per-test domains."""

from __future__ import annotations

import json
import uuid

import pytest
import ros_helpers

from rlga_ros import dds_env

pytest.importorskip("rclpy")

PUBLISHER = r"""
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
"""

PRINT_ENV = r"""
import json, os
keys = ('ROS_AUTOMATIC_DISCOVERY_RANGE', 'ROS_DOMAIN_ID', 'ROS_STATIC_PEERS', 'ROS_LOCALHOST_ONLY',
        'FASTRTPS_DEFAULT_PROFILES_FILE', 'FASTDDS_DEFAULT_PROFILES_FILE')
print(json.dumps({k: os.environ.get(k) for k in keys}))
"""


def _receive(context, topic: str, timeout: float):
    from rclpy.node import Node
    from rclpy.wait_for_message import wait_for_message
    from std_msgs.msg import String

    node = Node("smoke_listener_" + uuid.uuid4().hex[:8], context=context)
    try:
        return wait_for_message(String, node, topic, time_to_wait=timeout)
    finally:
        node.destroy_node()


def test_two_processes_talk(rclpy_context, ros_env, run_node):
    topic, payload = "/rlga_smoke_" + uuid.uuid4().hex[:8], uuid.uuid4().hex
    proc = run_node(ros_helpers.python_args(PUBLISHER, topic, payload), env=ros_env)
    assert ros_helpers.wait_for_log(proc, "publishing", timeout=30), proc.read_log()

    ok, msg = _receive(rclpy_context, topic, timeout=60.0)  # generous: a hang, not a speed check
    assert ok, f"no message on {topic} within 60 s; publisher log:\n{proc.read_log()}"
    assert msg.data == payload
    assert proc.poll() is None, "publisher died early"


def test_other_domain_is_isolated(rclpy_context, ros_env, ros_domain_id, run_node, domain_allocator):
    """A publisher on another domain id (of the suite's range) must not reach us: domains really separate."""
    other = domain_allocator.other(ros_domain_id)
    if other is None:
        pytest.skip("RLGA_TEST_DOMAINS has a single id")
    env = ros_helpers.subprocess_env(other, base=ros_env)
    topic, payload = "/rlga_iso_" + uuid.uuid4().hex[:8], uuid.uuid4().hex
    proc = run_node(ros_helpers.python_args(PUBLISHER, topic, payload), env=env)
    assert ros_helpers.wait_for_log(proc, "publishing", timeout=30), proc.read_log()
    ok, _ = _receive(rclpy_context, topic, timeout=3.0)
    assert not ok, f"received a message from domain {other} on domain {ros_domain_id}"


def test_subprocess_env_is_localhost_only(ros_env, ros_domain_id, run_node):
    proc = run_node(ros_helpers.python_args(PRINT_ENV), env=ros_env)
    assert proc.wait(timeout=60) == 0, proc.read_log()
    seen = json.loads(proc.read_log().strip().splitlines()[-1])
    assert dds_env.is_local(seen), seen
    assert seen["ROS_DOMAIN_ID"] == str(ros_domain_id)
    assert ros_domain_id in ros_helpers.suite_domains(), ros_domain_id
    assert seen["ROS_STATIC_PEERS"] == ""
    assert seen["ROS_LOCALHOST_ONLY"] is None


def test_this_process_is_localhost_only():
    import os

    assert dds_env.is_local(os.environ)
    assert os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SYSTEM_DEFAULT"  # the profile decides: loopback
    assert int(os.environ["ROS_DOMAIN_ID"]) in ros_helpers.suite_domains()


def test_domain_allocator_stays_in_the_suite_range():
    alloc = ros_helpers.DomainAllocator(range(40, 44))
    ids = [alloc.next() for _ in range(150)]
    assert set(ids) == {40, 41, 42, 43} and ids[:5] == [40, 41, 42, 43, 40]
    assert alloc.other(40) == 41
    assert ros_helpers.DomainAllocator(range(40, 44), "gw1", 2).domains == [41, 43]
    assert ros_helpers.suite_domains({"ROS_DOMAIN_ID": "22"}) == range(22, 26)
    assert ros_helpers.suite_domains({"ROS_DOMAIN_ID": "101"}) == range(98, 102)
    assert ros_helpers.suite_domains({"RLGA_TEST_DOMAINS": "7..9"}) == range(7, 10)
    with pytest.raises(ValueError, match="RLGA_TEST_DOMAINS"):
        ros_helpers.suite_domains({"RLGA_TEST_DOMAINS": "0..200"})
