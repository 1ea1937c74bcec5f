"""Node parameters: declared from the core dataclasses, typed, ranged, validated; bad values refuse to start."""

from __future__ import annotations

import pytest
import ros_helpers

pytest.importorskip("rclpy")


@pytest.mark.parametrize(
    "node, args, needle",
    [
        ("learner", ["-p", "ttd.beta:=7.0"], "ttd.beta"),
        ("learner", ["-p", "ttd.beta:=0.0"], "ttd.beta"),  # lo_open: only the core can say "> 0"
        ("learner", ["-p", "algo:=sarsa"], "algo"),
        ("learner", ["-p", "learning.backend:=compiled"], "learning.backend"),  # the graph learns over topics
        ("sim", ["-p", "map:=nope"], "map"),
        ("sim", ["-p", "sonar.max_range:=0.1"], "sonar.max_range"),
        ("encoder", ["-p", "som:=/nonexistent/som.npz"], "som"),
        ("executor", ["-p", "policy_dir:=/nonexistent"], "policy_dir"),
        ("executor", [], "policy_dir"),
    ],
)
def test_bad_parameter_refuses_to_start(run_node, node, args, needle):
    proc = run_node(ros_helpers.node_args(node, *args))
    assert proc.wait(timeout=ros_helpers.HANG_S) == 2, proc.read_log()
    log = proc.read_log()
    assert f"{node}: error:" in log and needle in log, log
    assert "Traceback" not in log, log


def test_sim_starts_with_defaults(run_node):
    proc = run_node(ros_helpers.node_args("sim"))
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", timeout=ros_helpers.HANG_S), proc.read_log()
    assert ros_helpers.stop_process(proc) == 0, proc.read_log()


def test_learner_parameters_from_learning_config(rclpy_context, som_file):
    from rclpy.parameter import Parameter

    from rlga_ros.nodes.learner_node import LearnerNode

    node = LearnerNode(context=rclpy_context, parameter_overrides=[Parameter("som", value=som_file)])
    try:
        names = set(node._parameters)
        assert {
            "ttd.beta",
            "ttd.m",
            "rlga.replays",
            "convergence.budget_minutes",
            "wall_following.close_sonars",
            "seed",
            "out_dir",
            "save_every_s",
            "mode",
            "task",
            "algo",
        } <= names
        d = node.describe_parameter("ttd.beta")
        assert d.floating_point_range[0].from_value == 0.0 and d.floating_point_range[0].to_value == 1.0
        assert "learning rate" in d.description
        assert node.describe_parameter("rlga.replays").integer_range[0].to_value == 100
        assert "rlga" in node.describe_parameter("algo").additional_constraints
        # a running learning run keeps its configuration: every learner parameter is read-only at runtime
        assert node.describe_parameter("ttd.beta").read_only and node.describe_parameter("mode").read_only
        bad = node.set_parameters([Parameter("ttd.beta", value=0.5)])[0]
        assert not bad.successful and "ttd.beta" in bad.reason and "read-only" in bad.reason
    finally:
        node.destroy_node()


def test_robot_and_sonar_parameters_carry_description_and_range(rclpy_context):
    """robot.* and sonar.* are declared from the same param() metadata as the learning parameters: the sim,
    encoder and executor describe robot.control_period alike, with its range."""
    from rlga_ros.nodes.sim_node import SimNode

    node = SimNode(context=rclpy_context)
    try:
        for name, lo, hi, words in [
            ("robot.control_period", 0.01, 10.0, "control period"),
            ("robot.radius", 0.05, 2.0, "radius"),
            ("sonar.max_range", 0.01, 50.0, "longest reading"),
        ]:
            d = node.describe_parameter(name)
            assert words in d.description, (name, d.description)
            assert (d.floating_point_range[0].from_value, d.floating_point_range[0].to_value) == (lo, hi), name
        assert node.describe_parameter("sonar.rays_per_cone").integer_range[0].to_value == 100
        assert not node.has_parameter("control_period") or node.describe_parameter("control_period").read_only
    finally:
        node.destroy_node()
    from rlga_ros.core.simulator import RobotConfig
    from rlga_ros.nodes import parameters

    [spec] = parameters.config_specs(parameters.RobotPeriod(), "robot.")
    d = parameters.config_specs(RobotConfig(), "robot.")[3].descriptor
    assert spec.name == "robot.control_period" and spec.descriptor.description == d.description
    assert spec.descriptor.floating_point_range == d.floating_point_range


def test_executor_and_encoder_start(rclpy_context, som_file, policy_dir):
    from rclpy.parameter import Parameter

    from rlga_ros.nodes.encoder_node import EncoderNode
    from rlga_ros.nodes.executor_node import ExecutorNode

    enc = EncoderNode(context=rclpy_context, parameter_overrides=[Parameter("som", value=som_file)])
    ex = ExecutorNode(context=rclpy_context, parameter_overrides=[Parameter("policy_dir", value=policy_dir)])
    try:
        assert enc.encoder.n_states == 220
        assert ex.describe_parameter("bumper_type").additional_constraints == "one of range, bool"
        assert ex.set_parameters([Parameter("max_linear_speed", value=0.1)])[0].successful
        assert ex.max_v == 0.1
        assert not ex.set_parameters([Parameter("max_linear_speed", value=-1.0)])[0].successful
        # restart-only parameters are refused at runtime instead of silently ignored
        bad = ex.set_parameters([Parameter("mode", value="lockstep")])[0]
        assert not bad.successful and "read-only" in bad.reason and ex.lockstep is False
        assert (
            not ex.describe_parameter("max_angular_speed").read_only and ex.describe_parameter("policy_dir").read_only
        )
        assert enc.describe_parameter("som").read_only
    finally:
        enc.destroy_node()
        ex.destroy_node()
