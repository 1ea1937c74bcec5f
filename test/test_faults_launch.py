"""Fault injection into a launched graph: SIGKILL / SIGINT / SIGTERM / SIGSTOP of every node and of the
launcher, each with its promise (README "Exit codes", docs/ARCHITECTURE.md "Faults").

- the launcher killed (SIGKILL, also while stopped): no node survives it (PDEATHSIG + parent watch);
- a node killed: the launcher names it and how it ended, stops the others cleanly, exits 1;
- the learner interrupted (SIGINT/SIGTERM to it alone): it saves, the launcher exits 130;
- a node stopped (SIGSTOP) when the launcher is asked to stop: escalated to SIGKILL, reported, exit 1;
- a final save that fails: exit 1 (never 0 with nothing saved);
- a node stuck in C (``RLGA_TEST_HANG``, nodes/spinning.py): the learner still saves and exits 130 on
  its own; a node stuck holding the GIL is SIGKILLed, with the stack of each of its threads in the log.

Bounds are generous polls (a hang fails the test, slowness does not).
"""

from __future__ import annotations

import json
import os
import re
import signal
import sys

import pytest
import ros_helpers

pytest.importorskip("rclpy")

WAIT = 120.0  # generous: a hang, not a speed check
NODE_MODULE = {
    "sim": "rlga_ros.nodes.sim_node",
    "encoder": "rlga_ros.nodes.encoder_node",
    "learner": "rlga_ros.nodes.learner_node",
    "executor": "rlga_ros.nodes.executor_node",
    "recorder": "rlga_ros.nodes.recorder_node",
}


def _params(tmp_path, som_file, budget=60.0, extra: str = "") -> str:
    """The graph's params file; ``extra``: more ``ros__parameters`` lines (4-space indented)."""
    p = tmp_path / "params.yaml"
    p.write_text(
        "/**:\n  ros__parameters:\n"
        f"    som: {som_file}\n    save_every_s: 0.0\n{extra}"
        f"    convergence:\n      budget_minutes: {budget}\n"
    )
    return str(p)


def _launch_learn(run_node, domain, tmp_path, som_file, *extra, budget=60.0, out=None, params_extra="", env=None):
    out = out or tmp_path / "out"
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "launch",
            "learn",
            "--seed",
            "2",
            "--params-file",
            _params(tmp_path, som_file, budget, params_extra),
            "--out",
            str(out),
            "--domain-id",
            str(domain),
            *extra,
        ],
        env=env,
        grace=30,
    )
    return proc, out


def _launch_execute(run_node, domain, policy_dir):
    return run_node(
        [sys.executable, "-m", "rlga_ros.cli", "launch", "execute", "--policy", policy_dir, "--domain-id", str(domain)],
        grace=30,
    )


def _node_pid(launcher, name: str) -> int:
    """The pid of node ``name`` among the launcher's descendants."""
    want = NODE_MODULE[name]
    found: list[int] = []

    def look() -> bool:
        for pid in ros_helpers.descendants(launcher.pid):
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            except OSError:
                continue
            if want.encode() in cmd:
                found.append(pid)
                return True
        return False

    assert ros_helpers.wait_until(look, WAIT), launcher.read_log()
    return found[0]


def _learning(proc):
    assert ros_helpers.wait_for_log(proc, "graph ready: sending the first command", WAIT), proc.read_log()


def _no_orphans(domain, log=""):
    ok = ros_helpers.wait_until(lambda: ros_helpers.processes_on_domain(domain) == [], WAIT, every=0.25)
    assert ok, (ros_helpers.processes_on_domain(domain), log)


# -- the launcher itself -------------------------------------------------------------------------


@pytest.mark.parametrize("scenario", ["learn", "execute"])
def test_sigkill_of_the_launcher_leaves_no_node(run_node, ros_domain_id, tmp_path, som_file, policy_dir, scenario):
    if scenario == "learn":
        proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file)
        _learning(proc)
    else:
        proc = _launch_execute(run_node, ros_domain_id, policy_dir)
        assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", WAIT), proc.read_log()
    nodes = ros_helpers.processes_on_domain(ros_domain_id)
    assert len([n for n in nodes if "rlga_ros.nodes." in n[1]]) == (3 if scenario == "learn" else 2), nodes
    proc.kill()
    assert proc.wait(timeout=WAIT) == -signal.SIGKILL
    _no_orphans(ros_domain_id, proc.read_log())


def test_sigkill_of_rlga_demo_leaves_no_node(run_node, ros_domain_id, tmp_path, som_file):
    """`rlga demo` runs the launcher in its own process: the same promise."""
    proc = run_node(
        [
            sys.executable,
            "-m",
            "rlga_ros.cli",
            "demo",
            "--budget-minutes",
            "60",
            "--out",
            str(tmp_path / "out"),
            "--domain-id",
            str(ros_domain_id),
            "--set",
            f"som={som_file}",
        ],
        grace=30,
    )
    assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", WAIT), proc.read_log()
    assert ros_helpers.wait_until(lambda: len(ros_helpers.processes_on_domain(ros_domain_id)) >= 3, WAIT)
    proc.kill()
    proc.wait(timeout=WAIT)
    _no_orphans(ros_domain_id, proc.read_log())


def test_sigkill_of_a_stopped_launcher_leaves_no_node(run_node, ros_domain_id, tmp_path, som_file):
    proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file)
    _learning(proc)
    os.kill(proc.pid, signal.SIGSTOP)
    try:
        assert ros_helpers.wait_until(
            lambda: open(f"/proc/{proc.pid}/stat").read().rsplit(")", 1)[1].split()[0] == "T", WAIT
        )
    finally:
        proc.kill()
    proc.wait(timeout=WAIT)
    _no_orphans(ros_domain_id, proc.read_log())


def test_recorded_graph_dies_with_the_launcher(run_node, ros_domain_id, tmp_path, som_file):
    """With --record the recorder too; and it closes its bag on the way (the parent-death signal is SIGHUP:
    a graceful stop, however often it comes; it comes once per dying launcher thread)."""
    from rlga_ros.bags import bag_info

    bag = tmp_path / "bag"
    proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, "--record", str(bag))
    _learning(proc)
    proc.kill()
    proc.wait(timeout=WAIT)
    _no_orphans(ros_domain_id, proc.read_log())
    info = bag_info(bag)
    assert info["messages"] > 0 and "rlga_ros.recorder" in info["custom_data"], info


# -- one node of the graph -----------------------------------------------------------------------


@pytest.mark.parametrize("name", ["sim", "encoder", "learner"])
def test_sigkill_of_a_learn_node_stops_the_graph(run_node, ros_domain_id, tmp_path, som_file, name):
    proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file)
    _learning(proc)
    os.kill(_node_pid(proc, name), signal.SIGKILL)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1, log
    assert f"[launch] {name} died (exit killed by SIGKILL): stopping the others" in log, log
    assert "still running after" not in log and "did not stop cleanly" not in log, log
    if name != "learner":  # the learner saves what it has learnt when it is stopped
        assert "(shutdown, " in log, log
    _no_orphans(ros_domain_id, log)


@pytest.mark.parametrize("name", ["sim", "executor"])
def test_sigkill_of_an_execute_node_stops_the_graph(run_node, ros_domain_id, policy_dir, name):
    proc = _launch_execute(run_node, ros_domain_id, policy_dir)
    assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", WAIT), proc.read_log()
    os.kill(_node_pid(proc, name), signal.SIGKILL)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1, log
    assert f"[launch] {name} died (exit killed by SIGKILL): stopping the others" in log, log
    _no_orphans(ros_domain_id, log)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_interrupting_the_learner_alone_saves_and_exits_130(run_node, ros_domain_id, tmp_path, som_file, sig):
    proc, out = _launch_learn(run_node, ros_domain_id, tmp_path, som_file)
    _learning(proc)
    os.kill(_node_pid(proc, "learner"), sig)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 130, log
    assert "[launch] learner was interrupted, exit 130 (interrupted): stopping the others" in log, log
    assert "(shutdown, " in log and (out / "policy.npz").is_file(), log
    assert "did not stop cleanly" not in log, log
    _no_orphans(ros_domain_id, log)


def test_sigterm_of_the_sim_alone_is_reported(run_node, ros_domain_id, tmp_path, som_file):
    """A node without a goal that ends on its own (exit 0) still breaks the graph: exit 1, named."""
    proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file)
    _learning(proc)
    os.kill(_node_pid(proc, "sim"), signal.SIGTERM)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1 and "[launch] sim died (exit 0 (ok)): stopping the others" in log, log
    _no_orphans(ros_domain_id, log)


def test_stopped_node_is_killed_and_reported_when_the_launcher_stops(run_node, ros_domain_id, tmp_path, som_file):
    """SIGSTOP of the encoder, then Ctrl-C of the launcher: the encoder cannot answer SIGINT/SIGTERM, is
    SIGKILLed and reported; exit 1 (not 130: the graph did not stop cleanly); nothing left behind."""
    proc, out = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, "--stop-timeout", "3")
    _learning(proc)
    os.kill(_node_pid(proc, "encoder"), signal.SIGSTOP)
    os.kill(proc.pid, signal.SIGINT)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1, log
    assert "encoder still running after SIGINT" in log and "did not stop cleanly: encoder (killed by SIGKILL)" in log, (
        log
    )
    assert (out / "policy.npz").is_file(), log  # the learner still saved
    _no_orphans(ros_domain_id, log)


def test_sigstop_of_the_sim_only_pauses_lockstep_learning(run_node, ros_domain_id, tmp_path, som_file):
    """Lock-step: a stalled sim (SIGSTOP, then SIGCONT) delays the learner but loses nothing: the run
    ends by its budget, exit 3, every step learnt."""
    import time

    proc, out = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, budget=2.0)
    _learning(proc)
    sim = _node_pid(proc, "sim")
    os.kill(sim, signal.SIGSTOP)
    time.sleep(1.5)
    os.kill(sim, signal.SIGCONT)
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 3, log
    m = json.loads((out / "metrics.json").read_text())
    assert m["converged"] is False and m["learning_steps"] == 400, m
    _no_orphans(ros_domain_id, log)


# -- a node stuck in C ---------------------------------------------------------------------------


def _stuck_then_ctrl_c(proc) -> tuple[int, str]:
    """Wait until the injected fault has a node stuck, then SIGINT the launcher: its exit code and log."""
    assert ros_helpers.wait_for_log(proc, "blocking forever in pthread_mutex_lock", WAIT), proc.read_log()
    os.kill(proc.pid, signal.SIGINT)
    rc = proc.wait(timeout=WAIT)
    return rc, proc.read_log()


def test_a_learner_stuck_in_c_still_saves_and_the_graph_exits_130(run_node, ros_domain_id, ros_env, tmp_path, som_file):
    """Once it has learnt, a learner callback blocks forever in C (the GIL released); Ctrl-C of the launcher:
    the learner's signal thread waits 3 s for the loop, dumps its stacks, saves and exits 130 by itself, so
    the graph stops cleanly (130). Before, the learner ignored SIGINT and SIGTERM and was SIGKILLed
    unsaved (exit 1)."""
    trigger = tmp_path / "hang-now"
    env = dict(ros_env, RLGA_TEST_HANG=f"learner:callback:{trigger}")
    proc, out = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, env=env)
    _learning(proc)
    learnt = re.compile(r"\] +(0\.[1-9]|[1-9]\d*\.\d)/60 robot-min")  # a progress line past 0.0 robot-minutes
    assert ros_helpers.wait_until(lambda: learnt.search(proc.read_log()), WAIT), proc.read_log()
    trigger.touch()
    rc, log = _stuck_then_ctrl_c(proc)
    assert rc == 130, log
    assert "[learner] [learner] SIGINT: the spin loop has not ended" in log and "in block" in log, log
    assert re.search(r"saved .* \(shutdown, [1-9]\d* robot steps\)", log) and (out / "policy.npz").is_file(), log
    assert "still running after" not in log and "did not stop cleanly" not in log, log
    _no_orphans(ros_domain_id, log)


def test_a_node_stuck_holding_the_gil_is_killed_with_its_stacks_in_the_log(
    run_node, ros_domain_id, ros_env, tmp_path, som_file
):
    """The one case a node cannot end by itself: its main thread stuck in C holding the GIL (no Python
    thread runs). The launcher's escalation ends it, and SIGUSR1 before SIGKILL puts the stack of each of
    its threads into the log (faulthandler's C handler needs no GIL). Before: SIGKILL and no clue."""
    env = dict(ros_env, RLGA_TEST_HANG="sim:callback-gil")
    proc, out = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, "--stop-timeout", "2", env=env)
    assert ros_helpers.wait_for_log(proc, "[launch] all nodes ready", WAIT), proc.read_log()
    rc, log = _stuck_then_ctrl_c(proc)
    assert rc == 1, log
    assert "[launch] sim still running after SIGTERM" in log and "[launch] sim: SIGUSR1 for the stack" in log, log
    assert re.search(r"\[sim\] +File .*spinning\.py\S*, line \d+ in block", log), log  # the stuck main thread
    assert "did not stop cleanly: sim (killed by SIGKILL)" in log, log
    _no_orphans(ros_domain_id, log)


# -- saves ---------------------------------------------------------------------------------------


def test_failed_final_save_is_a_failure(run_node, ros_domain_id, tmp_path, som_file):
    """--out below a regular file cannot be created: the learner says so and the launch exits 1 (was 0)."""
    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    proc, _ = _launch_learn(run_node, ros_domain_id, tmp_path, som_file, budget=1.0, out=blocker / "out")
    rc = proc.wait(timeout=WAIT)
    log = proc.read_log()
    assert rc == 1, log
    assert "could not save artefacts" in log and "[launch] learner died (exit 1 (failure))" in log, log
    _no_orphans(ros_domain_id, log)


def test_rlga_learn_failed_save_is_a_failure(tmp_path, capsys):
    from rlga_ros.cli import main

    blocker = tmp_path / "file"
    blocker.write_text("not a directory")
    assert main(["learn", "--budget-minutes", "0.5", "--no-plot", "--out", str(blocker / "out")]) == 1
    assert "could not save the artefacts" in capsys.readouterr().err
