"""Ctrl-C of a running graph is quiet: no FATAL callback exceptions, no tracebacks, clean exit codes.

The lock-step learn graph runs flat out (every process busy publishing most of the time), so SIGINT
almost always lands in the middle of a callback: the case that used to log FATAL "Exception in
'subscriptions' callback" with a traceback from publishing on a context that was shutting down.
"""

from __future__ import annotations

import os
import re
import signal
import sys
import time

import pytest
import ros_helpers

pytest.importorskip("rclpy")


@pytest.mark.parametrize("attempt", range(2))
def test_sigint_of_learn_graph_is_clean(run_node, ros_domain_id, tmp_path, som_file, attempt):
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    som: {som_file}\n    save_every_s: 0.0\n"
        "    convergence:\n      budget_minutes: 60.0\n"
    )
    out = tmp_path / "out"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "launch",
            "learn",
            "--mode",
            "lockstep",
            "--seed",
            "2",
            "--params-file",
            str(params),
            "--out",
            str(out),
            "--domain-id",
            str(ros_domain_id),
        ],
        grace=30,
    )
    assert ros_helpers.wait_for_log(proc, "graph ready: sending the first command", timeout=60), proc.read_log()
    time.sleep(1.0 + 0.37 * attempt)  # learning flat out
    os.killpg(proc.pid, signal.SIGINT)  # as Ctrl-C in a terminal
    rc = proc.wait(timeout=40)
    log = proc.read_log()
    assert rc == 130, log  # interrupted learning, every node stopped cleanly
    assert "FATAL" not in log and "Traceback" not in log and "Error occurred" not in log, log
    assert "still running after" not in log and "did not stop cleanly" not in log, log
    assert re.search(r"\[learner\] \[learner\] saved .* \(shutdown, \d+ robot steps\)", log), log
    assert re.search(r"\[sim\] \[sim\] published \d+ cycles", log), log
    assert re.search(r"\[encoder\] \[encoder\] \d+ cycles encoded", log), log
    assert (out / "policy.npz").is_file(), log
    assert ros_helpers.processes_on_domain(ros_domain_id) == [], log


def test_a_hung_ros_teardown_ends_the_node_with_its_own_code():
    """After close() a node's data is safe; if destroy_node/rclpy shutdown then never returns, the
    teardown guard exits the process with the node's code and says so (no SIGKILL needed)."""
    import subprocess

    code = (
        "import time\n"
        "from rlga_ros.nodes import spinning\n"
        "spinning.TEARDOWN_S = 0.5\n"
        "spinning._guard_teardown('sim', 7)\n"
        "time.sleep(120)  # a teardown that never returns\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100)
    assert p.returncode == 7, p.stderr
    assert "[sim] ROS teardown still running 0.5 s after close(): exiting" in p.stderr
