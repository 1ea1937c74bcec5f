"""The key test: the lock-step node graph learns the SAME Q-table as the headless core, bit for bit.

`rlga launch learn` (sim + encoder + learner as three processes over real DDS) against
``build_run(cfg, seed).run()`` with the same config and seed; also reports the graph's cycles/s.
"""

from __future__ import annotations

import re
import sys

import numpy as np
import pytest

pytest.importorskip("rclpy")

SEED = 4
BUDGET_MIN = 3.0  # 600 robot steps (plus teleports)


def _launch_learn(run_node, out, *params_files) -> str:
    """`rlga launch learn --mode lockstep` with ``params_files``; the budget must end it (exit 3). Its log."""
    args = [sys.executable, "-m", "rlga_ros.cli", "launch", "learn", "--mode", "lockstep", "--seed", str(SEED)]
    for f in params_files:
        args += ["--params-file", str(f)]
    proc = run_node([*args, "--out", str(out)], grace=20)
    assert proc.wait(timeout=120) == 3, proc.read_log()  # the budget ends it: not converged
    return proc.read_log()


def _headless_twin(out, files, overrides):
    """The headless run of the same config and seed, and the graph's artefact: same steps, same Q."""
    from rlga_ros.core import artifacts
    from rlga_ros.core.config import load_learning_config
    from rlga_ros.core.learning import build_run

    run = build_run(load_learning_config(files, overrides), SEED)
    res = run.run()
    art = artifacts.load(out)
    assert art.meta["result"]["learning_steps"] == res.learning_steps == 600
    assert np.array_equal(art.q, run.learner.q), f"max |dQ| = {np.abs(art.q - run.learner.q).max()}"
    return art, run


REPLAY_OFF = {"buffer_steps": 0, "segments": 6}  # replay is on by default for the RL-GA: this turns it off


@pytest.mark.parametrize("layout, replay", [("single_topic", True), ("scan", True), ("single_topic", False)])
def test_lockstep_graph_matches_headless(tmp_path, run_node, som_file, layout, replay):
    """Also with the ring as one LaserScan per cycle (sonar_layout scan), with experience replay (the RL-GA's
    default, ``replay.*``: off-line bursts between commands) and without it: the same Q-table."""
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    som: {som_file}\n    sonar_layout: {layout}\n"
        f"    convergence:\n      budget_minutes: {BUDGET_MIN}\n      check_every_steps: 200\n"
        + ("" if replay else "    replay:\n" + "".join(f"      {k}: {v}\n" for k, v in REPLAY_OFF.items()))
    )
    out = tmp_path / "out"
    log = _launch_learn(run_node, out, params)
    rate = re.search(r"(\d+) cycles at (\d+) cycles/s", log)
    assert rate, log
    sys.stdout.write(f"\nlock-step graph ({layout}): {rate.group(1)} cycles at {rate.group(2)} cycles/s\n")

    sets = {"som": som_file, "convergence.budget_minutes": BUDGET_MIN, "convergence.check_every_steps": 200}
    if not replay:
        sets.update({f"replay.{k}": v for k, v in REPLAY_OFF.items()})
    art, run = _headless_twin(out, [], sets)
    # the default replays every 200 steps: 3 bursts in these 600
    assert (run.learner.replay_buffer is not None and run.learner.replay_buffer.bursts >= 2) == replay
    assert np.array_equal(art.arrays["transition_counts"], run.learner.transitions.counts)
    assert art.arrays["negative_flags"].tolist() == list(run.session.negative_flags)


def test_door_task_through_the_graph_matches_headless(tmp_path, run_node):
    """The shipped config/nodes/door_traversal.yaml drives the door task through the graph: the sim in
    door_100, encoder and learner on the door encoder, and the same Q-table as the headless door run."""
    from rlga_ros.core.config import task_preset
    from rlga_ros.core.paths import config_dir

    budget = tmp_path / "budget.yaml"
    budget.write_text(f"/**:\n  ros__parameters:\n    convergence:\n      budget_minutes: {BUDGET_MIN}\n")
    out = tmp_path / "out"
    log = _launch_learn(run_node, out, config_dir() / "nodes" / "door_traversal.yaml", budget)
    assert "door_traversal.npz" in log and "door_100" in log, log

    art, _ = _headless_twin(
        out,
        [str(task_preset("door_traversal"))],
        {"convergence.budget_minutes": BUDGET_MIN, "convergence.test_map": "door_90"},
    )
    assert art.meta["config"]["task"] == "door_traversal" and art.meta["config"]["som"] == "door_traversal"


def test_a_non_default_control_period_reaches_sim_and_learner(tmp_path, run_node, som_file):
    """``robot.control_period: 0.2`` in the parameter file: the sim steps 0.2 s per command, the learner counts
    0.2 s per step, and the graph still learns the headless run's Q-table at 0.2 s (before, the sim had its
    own top-level ``control_period`` and stayed at 0.3 s while the learner counted 0.2 s)."""
    budget = 2.0  # 600 steps of 0.2 s
    params = tmp_path / "params.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n"
        f"    som: {som_file}\n    robot:\n      control_period: 0.2\n"
        f"    convergence:\n      budget_minutes: {budget}\n      check_every_steps: 200\n"
    )
    out = tmp_path / "out"
    log = _launch_learn(run_node, out, params)
    assert "period 0.2 s" in log, log  # the sim's start-up line

    art, run = _headless_twin(
        out,
        [],
        {
            "som": som_file,
            "robot.control_period": 0.2,
            "convergence.budget_minutes": budget,
            "convergence.check_every_steps": 200,
        },
    )
    assert art.meta["config"]["robot"]["control_period"] == 0.2
    assert art.arrays["negative_flags"].tolist() == list(run.session.negative_flags)
