"""Ctrl-C of a running graph is quiet: no FATAL callback exceptions, no tracebacks, clean exit codes.

The lock-step learn graph runs flat out (every process busy publishing most of the time), so SIGINT
almost always lands in the middle of a callback: the case that used to log FATAL "Exception in
'subscriptions' callback" with a traceback from publishing on a context that was shutting down.

A node whose main thread is stuck in C still ends on a signal (nodes/spinning.py, ``SignalThread``): the
faults are injected with ``RLGA_TEST_HANG`` (a callback or the teardown blocks forever in
``pthread_mutex_lock``, with or without the GIL). Waits are hang guards (120 s), never speed checks.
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


@pytest.mark.parametrize(
    "hang, says",
    [
        ("time.sleep(120)", "[sim] ROS teardown still running 0.5 s after close(): exiting"),
        # C code that keeps the GIL: no Python thread runs, so only the native guard can act
        ("ctypes.PyDLL(None).sleep(120)", "Timeout (0:00:01)!\nThread 0x"),
    ],
    ids=["python", "c-holding-the-gil"],
)
def test_a_hung_ros_teardown_ends_the_node_with_its_own_code(hang, says):
    """After close() a node's data is safe; if destroy_node/rclpy shutdown then never returns, the
    teardown guard exits the process with the node's code and says so (no SIGKILL needed); also when the
    teardown holds the GIL (faulthandler's watchdog writes the stacks, a POSIX timer calls _exit). Before,
    the guard was a Python timer only, and a teardown holding the GIL ran until SIGKILL."""
    import subprocess

    code = (
        "import ctypes, time\n"
        "from rlga_ros.nodes import spinning\n"
        "spinning.TEARDOWN_S = 0.5\n"
        "spinning._guard_teardown('sim', 7)\n"
        f"{hang}  # a teardown that never returns\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=100)
    assert p.returncode == 7, p.stderr
    assert says in p.stderr and 'File "<string>", line 5' in p.stderr, p.stderr


WAIT = 120.0  # hang guards


def _hung_node(run_node, ros_env, node, hang, *ros_args):
    """Start ``node`` with ``RLGA_TEST_HANG=node:hang`` and wait until it is stuck."""
    env = dict(ros_env, RLGA_TEST_HANG=f"{node}:{hang}")
    proc = run_node(ros_helpers.node_args(node, *ros_args), env=env, grace=30)
    assert ros_helpers.wait_for_log(proc, "blocking forever in pthread_mutex_lock", WAIT), proc.read_log()
    return proc


def _sig_mask(pid: int, tid: str) -> int | None:
    try:
        for line in open(f"/proc/{pid}/task/{tid}/status"):
            if line.startswith("SigBlk:"):
                return int(line.split()[1], 16)
    except OSError:
        return None
    return None


def test_every_thread_of_a_node_but_one_blocks_the_stop_signals(run_node, ros_env):
    """SIGINT/SIGTERM/SIGHUP are blocked in the main thread before any other starts, so that rcl's and
    Fast DDS's threads inherit the mask; only the signal thread (waiting in sigtimedwait, which unblocks
    them while it waits) takes them. Before, every thread could be handed a signal, and only the main
    thread could act on it."""
    proc = run_node(ros_helpers.node_args("sim"), grace=30)
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", WAIT), proc.read_log()
    want = sum(1 << (s - 1) for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP))
    masks = {t: _sig_mask(proc.pid, t) for t in os.listdir(f"/proc/{proc.pid}/task")}
    masks = {t: m for t, m in masks.items() if m is not None}
    open_ = [t for t, m in masks.items() if m & want != want]
    assert len(masks) > 5, masks  # the main thread, the signal thread, the parent watch, DDS's threads
    assert len(open_) <= 1 and str(proc.pid) not in open_, {t: hex(m) for t, m in masks.items()}


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_node_stuck_in_c_ends_on_a_signal_and_closes(run_node, ros_env, sig):
    """A sim whose callback never returns from C (the GIL released, as a publish blocked in Fast DDS): on
    SIGTERM or SIGINT the signal thread waits STOP_GRACE_S for the loop, then dumps every thread's stack,
    runs close() (the summary line) and exits with the sim's code 0. Before, the node ignored both
    signals until SIGKILL (a Python handler runs only when the main thread returns to Python)."""
    proc = _hung_node(run_node, ros_env, "sim", "callback")
    proc.send_signal(sig)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 0, log
    assert f"[sim] {sig.name}: the spin loop has not ended" in log, log
    assert "Thread 0x" in log and "in block" in log and "in _spin" in log, log  # the stuck main thread's stack
    assert re.search(r"\[sim\] published \d+ cycles", log), log  # close() ran
    assert "[sim] closed by the signal thread: exiting with code 0" in log, log


def test_a_second_signal_does_not_wait_for_the_grace_period(run_node, ros_env):
    """SIGINT then SIGTERM (what a user's second Ctrl-C, or the launcher, sends): the second one ends the
    wait at once (the log says how long it waited; it is not compared with a clock)."""
    proc = _hung_node(run_node, ros_env, "sim", "callback")
    proc.send_signal(signal.SIGINT)
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 0 and "[sim] SIGINT: the spin loop has not ended" in log, log
    assert log.count("[sim] published ") == 1, log  # close() once


def test_a_teardown_stuck_holding_the_gil_still_exits_with_the_nodes_code(run_node, ros_env):
    """SIGTERM: the loop ends, close() runs, then the ROS teardown blocks in C *holding the GIL* (no Python
    thread can run): the native guard dumps the stacks and exits 0 (the sim's code), TEARDOWN_S + 1 s
    after close(). Before, such a node (as the sim of the suite's one failure) waited for SIGKILL."""
    env = dict(ros_env, RLGA_TEST_HANG="sim:teardown-gil")
    proc = run_node(ros_helpers.node_args("sim"), env=env, grace=30)
    assert ros_helpers.wait_for_log(proc, "RLGA_READY sim", WAIT), proc.read_log()
    proc.send_signal(signal.SIGTERM)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 0, log
    assert re.search(r"\[sim\] published \d+ cycles", log), log  # close() ran first
    assert "blocking forever in pthread_mutex_lock" in log, log  # the fault was injected
    assert "Timeout (" in log and "in injected_hang" in log, log  # faulthandler's native dump
