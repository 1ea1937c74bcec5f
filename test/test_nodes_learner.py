"""The learner node saves what it learnt on SIGINT, and publishes its status."""

from __future__ import annotations

import numpy as np
import pytest
import ros_helpers

pytest.importorskip("rclpy")


def test_learner_saves_on_sigint(tmp_path, run_node, rclpy_context, som_file):
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node

    from rlga_ros.core import artifacts
    from rlga_ros.core.config import load_learning_config
    from rlga_ros.core.learning import build_run, seeds

    seed, out = 2, tmp_path / "out"
    sim = run_node(
        ros_helpers.node_args(
            "sim", "-p", "mode:=lockstep", "-p", f"seed:={seeds(seed)[1]}", "-p", "use_sim_time:=true"
        )
    )
    enc = run_node(
        ros_helpers.node_args("encoder", "-p", "mode:=lockstep", "-p", f"som:={som_file}", "-p", "use_sim_time:=true")
    )
    learner = run_node(
        ros_helpers.node_args(
            "learner",
            "-p",
            f"som:={som_file}",
            "-p",
            f"seed:={seed}",
            "-p",
            f"out_dir:={out}",
            "-p",
            "use_sim_time:=true",
            "-p",
            "save_every_s:=0.0",
        ),
        grace=20,
    )
    for p in (sim, enc, learner):
        assert ros_helpers.wait_for_log(p, "RLGA_READY", timeout=ros_helpers.HANG_S), p.read_log()
    probe = Node("status_probe", context=rclpy_context)
    status = []
    probe.create_subscription(DiagnosticArray, "learner/status", status.append, 10)
    try:
        assert ros_helpers.wait_for_log(learner, "graph ready", timeout=ros_helpers.HANG_S), learner.read_log()
        assert ros_helpers.spin_until(
            probe,
            lambda: any(int(dict((kv.key, kv.value) for kv in s.status[0].values)["robot_steps"]) > 50 for s in status),
            ros_helpers.HANG_S,
        )
    finally:
        probe.destroy_node()
    keys = {kv.key for kv in status[-1].status[0].values}
    assert {
        "phase",
        "robot_minutes",
        "negatives",
        "local_problems",
        "generations",
        "population",
        "locked",
        "active",
        "last_check",
    } <= keys
    from rlga_ros.core import exit_codes as ec  # interrupted while learning: saves, exits 130 (docs/ARCHITECTURE.md)

    assert ros_helpers.stop_process(learner, grace=20) == ec.INTERRUPTED == 130, learner.read_log()
    assert "saved" in learner.read_log() and "shutdown" in learner.read_log(), learner.read_log()
    art = artifacts.load(out)
    initial = build_run(load_learning_config([], {"som": som_file}), seed).learner.q
    assert art.q.shape == initial.shape
    assert not np.array_equal(art.q, initial)
    assert art.meta["result"]["learning_steps"] > 50
