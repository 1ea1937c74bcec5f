"""The scripting API of ``rlga_ros`` (README "Scripting"): cheap to import, every name real, and a script
built on it learns exactly what ``rlga learn`` learns."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

import rlga_ros as rg


def test_import_rlga_ros_loads_neither_numpy_nor_rclpy_nor_the_core():
    code = (
        "import sys, rlga_ros; heavy = [m for m in ('numpy', 'rclpy', 'yaml', 'pymunk') if m in sys.modules]; "
        "own = [m for m in sys.modules if m.startswith('rlga_ros.')]; print(heavy, own)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[] []", out


def test_every_public_name_is_the_object_of_its_module():
    import importlib

    assert sorted(dir(rg)) == sorted(set(dir(rg)))
    for name in rg.__all__:
        module = importlib.import_module(f"rlga_ros.{rg._API[name]}")
        assert getattr(rg, name) is getattr(module, name), name
    with pytest.raises(AttributeError, match="no_such_thing"):
        rg.no_such_thing  # noqa: B018


def test_a_script_on_the_api_learns_what_rlga_learn_learns(tmp_path, capsys):
    """Config -> run -> save -> load -> greedy run, all through ``rlga_ros.*``; the policy equals the one
    ``rlga learn`` saves for the same task, parameters, seed and budget."""
    from rlga_ros.cli import main

    cfg = rg.load_task_config(
        "wall_following", ["manual"], rg.parse_overrides(["convergence.budget_minutes=1", "algo=ttd"])
    )
    assert isinstance(cfg, rg.LearningConfig)
    run = rg.build_run(cfg, seed=5)
    result = run.run()
    assert isinstance(result, rg.SessionResult) and result.learning_minutes >= 1.0
    run.save(tmp_path / "api")
    saved = rg.SavedPolicy.load(tmp_path / "api")

    assert main(
        [
            "learn",
            "--algo",
            "ttd",
            "--seed",
            "5",
            "--budget-minutes",
            "1",
            "--no-plot",
            "--checkpoint-every",
            "0",
            "--out",
            str(tmp_path / "cli"),
        ]
    ) in (0, 3)
    np.testing.assert_array_equal(saved.policy, rg.SavedPolicy.load(tmp_path / "cli").policy)

    # the pieces on their own: map, simulator, encoder, actions, task, environment, a greedy run
    world = rg.load_map(saved.cfg.convergence.test_map)
    sim = rg.Simulator(world, saved.cfg.robot, saved.cfg.sonar, seed=1)
    frame = sim.reset(world.starts[0])
    assert 0 <= saved.encoder.encode(frame.ranges) < saved.encoder.n_states
    task = rg.make_task(saved.cfg.task, world, saved.cfg)
    env = rg.ControlEnv(
        rg.Simulator(world, saved.cfg.robot, saved.cfg.sonar, seed=1), saved.encoder, task, saved.actions
    )
    ev = rg.run_policy(saved.policy, env, task, 50, world.starts[0], np.random.default_rng(1))
    assert ev.steps <= 50 and ev.proper_steps <= ev.steps
