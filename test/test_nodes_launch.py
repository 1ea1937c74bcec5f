"""config/nodes/*.yaml parameter files and the `rlga launch` process supervisor."""

from __future__ import annotations

import os
import re
import signal
import sys
from pathlib import Path

import pytest
import ros_helpers
import yaml

pytest.importorskip("rclpy")

ROOT = Path(__file__).resolve().parents[1]


def _flatten(d, prefix=""):
    for k, v in d.items():
        if isinstance(v, dict):
            yield from _flatten(v, f"{prefix}{k}.")
        else:
            yield f"{prefix}{k}", v


@pytest.mark.parametrize(
    "name, node_cls, extra",
    [
        ("sim.yaml", "sim_node.SimNode", {}),
        ("encoder.yaml", "encoder_node.EncoderNode", {"som": "SOM"}),
        ("learner.yaml", "learner_node.LearnerNode", {"som": "SOM"}),
        ("executor.yaml", "executor_node.ExecutorNode", {"policy_dir": "POLICY"}),
        ("executor_nomad.yaml", "executor_node.ExecutorNode", {"policy_dir": "POLICY"}),
    ],
)
def test_params_files_match_declared_parameters(rclpy_context, som_file, policy_dir, name, node_cls, extra):
    import importlib

    from rclpy.parameter import Parameter

    path = ROOT / "config" / "nodes" / name
    values = dict(_flatten(yaml.safe_load(path.read_text())["/**"]["ros__parameters"]))
    mod, cls = node_cls.split(".")
    Node = getattr(importlib.import_module(f"rlga_ros.nodes.{mod}"), cls)
    subst = {"SOM": som_file, "POLICY": policy_dir}
    overrides = [Parameter(k, value=subst[v]) for k, v in extra.items()]
    node = Node(
        context=rclpy_context, cli_args=["--ros-args", "--params-file", str(path)], parameter_overrides=overrides
    )
    try:
        for key, v in values.items():
            assert node.has_parameter(key), f"{name}: {key} is not a parameter of {cls}"
            if key not in extra:
                got = node.get_parameter(key).value
                assert (list(got) if isinstance(v, list) else got) == v, key
    finally:
        node.destroy_node()


def _clock_ticks(context, n: int, timeout: float = 120.0) -> bool:
    """Wait (generously) until ``n`` /clock messages of the graph arrived: the sim is cycling."""
    import uuid

    from rclpy.node import Node
    from rosgraph_msgs.msg import Clock

    from rlga_ros.nodes.messages import command_qos

    seen = []
    node = Node("clock_probe_" + uuid.uuid4().hex[:8], context=context)
    node.create_subscription(Clock, "/clock", seen.append, command_qos("lockstep"))
    try:
        return ros_helpers.spin_until(node, lambda: len(seen) >= n, timeout)
    finally:
        node.destroy_node()


def _launch(*args):
    return [sys.executable, "-m", "rlga_ros.cli", "launch", *args]


def test_launch_execute_stops_cleanly_on_sigint(run_node, ros_domain_id, policy_dir, rclpy_context):
    proc = run_node(_launch("execute", "--policy", policy_dir, "--domain-id", str(ros_domain_id)), grace=20)
    assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", timeout=ros_helpers.HANG_S), proc.read_log()
    assert _clock_ticks(rclpy_context, 20), proc.read_log()  # > 10 cycles before Ctrl-C (no speed bound)
    os.killpg(proc.pid, signal.SIGINT)
    assert proc.wait(timeout=ros_helpers.HANG_S) == 0, proc.read_log()
    log = proc.read_log()
    cycles = re.search(r"\[sim\] \[sim\] published (\d+) cycles", log)
    assert cycles and int(cycles.group(1)) > 10, log  # lock-step: the executor answered every cycle
    assert "[executor] [executor]" in log, log


def test_launch_fails_when_a_node_dies(run_node, ros_domain_id, tmp_path):
    proc = run_node(
        _launch("execute-external", "--policy", str(tmp_path / "missing"), "--domain-id", str(ros_domain_id))
    )
    assert proc.wait(timeout=ros_helpers.HANG_S) == 2, proc.read_log()  # bad input: the node refused its parameters
    assert "executor exited with 2 before it was ready" in proc.read_log()
