"""SB3 DQN baseline and the Optuna search, on tiny budgets (experiments extra: skipped without it)."""

from __future__ import annotations

import pytest

from rlga_ros.core.paths import config_dir

PARAMS = [str(config_dir() / "tasks" / "wall_following.yaml"), "manual"]


@pytest.mark.parametrize("obs", ["state", "sonar"])
def test_dqn_baseline_one_run(obs):
    pytest.importorskip("stable_baselines3")
    from rlga_ros.sb3_baseline import one_run

    sets = {"convergence.budget_minutes": 2.0}  # 400 steps, 2 convergence checks
    r = one_run((3, obs, PARAMS, sets, {"learning_starts": 100}, 1))
    assert r["algo"] == f"dqn-{obs}" and r["checks"] >= 1 and 0 <= r["best_check"] <= 2000
    assert r["learning_steps"] <= 400 and r["minutes"] == pytest.approx(r["learning_steps"] * 0.3 / 60)


def test_dqn_greedy_table_matches_predict():
    pytest.importorskip("stable_baselines3")
    import numpy as np
    from stable_baselines3 import DQN

    from rlga_ros.gym_env import RlgaWallFollowingEnv
    from rlga_ros.sb3_baseline import greedy_table

    model = DQN("MlpPolicy", RlgaWallFollowingEnv(), seed=0, device="cpu", learning_starts=10)
    table = greedy_table(model, 220)
    assert table.shape == (220,) and set(np.unique(table)) <= set(range(5))
    assert all(int(model.predict(np.array(s), deterministic=True)[0]) == table[s] for s in (0, 57, 219))


def test_objective_counts_failures_at_budget():
    from rlga_ros.search import objective

    rows = [{"converged": True, "minutes": 30.0}, {"converged": False, "minutes": 120.0}]
    assert objective(rows, 90.0) == 60.0


def _tiny_search(backend):
    from rlga_ros.search import SPACE, run_search

    res = run_search("ttd", 3, [3], 1.0, backend, PARAMS, startup=2, log=lambda s: None)
    assert len(res["trials"]) == 3
    for t in res["trials"]:
        for k, (lo, hi, _) in SPACE.items():
            assert lo <= t["params"][k] <= hi
        assert t["value"] == pytest.approx(t["rows"][0]["minutes"] if t["converged"] else 1.0)
    assert res["best"]["value"] == min(t["value"] for t in res["trials"])
    return res


def test_search_local_pool():
    pytest.importorskip("optuna")
    from rlga_ros.search import LocalBackend

    be = LocalBackend(2)
    try:
        _tiny_search(be)
    finally:
        be.close()


def test_search_ray_local_instance():
    pytest.importorskip("optuna")
    ray = pytest.importorskip("ray")
    from rlga_ros.search import RayBackend

    if ray.is_initialized():
        pytest.skip("a Ray instance is already running in this process")
    be = RayBackend(2)
    try:
        assert be.workers == 2
        _tiny_search(be)
    finally:
        be.close()


def test_cli_search_and_baseline_write_their_files(tmp_path):
    pytest.importorskip("optuna")
    pytest.importorskip("stable_baselines3")
    import json

    from rlga_ros.cli import main

    out = tmp_path / "search"
    assert (
        main(
            [
                "search",
                "--algo",
                "rlga",
                "--trials",
                "2",
                "--seeds",
                "3",
                "--budget-minutes",
                "1",
                "--jobs",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    res = json.loads((out / "trials.json").read_text())
    assert len(res["trials"]) == 2 and res["backend"] == "local"
    from rlga_ros.core.config import load_learning_config

    cfg = load_learning_config([out / "best.yaml"])  # best.yaml is a valid parameter file
    assert cfg.ttd.m == res["best"]["params"]["m"]
    # held-out validation: best and base parameters on unseen seeds, the same objective
    out2 = tmp_path / "search-validated"
    assert (
        main(
            [
                "search",
                "--algo",
                "rlga",
                "--trials",
                "1",
                "--seeds",
                "3",
                "--budget-minutes",
                "1",
                "--jobs",
                "1",
                "--validate-seeds",
                "4..5",
                "--out",
                str(out2),
            ]
        )
        == 0
    )
    v = json.loads((out2 / "summary.json").read_text())["validation"]
    assert v["seeds"] == [4, 5] and v["best"]["runs"] == v["base"]["runs"] == 2
    assert v["best_holds"] == (v["best"]["objective"] < v["base"]["objective"])
    assert main(["search", "--trials", "1", "--seeds", "3..4", "--validate-seeds", "4..5", "--out", str(out2)]) == 2
    out = tmp_path / "dqn"
    assert (
        main(
            [
                "baseline-dqn",
                "--seeds",
                "3",
                "--budget-minutes",
                "1",
                "--jobs",
                "1",
                "--rejudge",
                "0",
                "--dqn",
                "learning_starts=50",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["dqn-state"]["runs"] == 1


def test_dqn_baseline_saves_a_loadable_model(tmp_path):
    pytest.importorskip("stable_baselines3")
    import numpy as np
    from stable_baselines3 import DQN

    from rlga_ros.sb3_baseline import greedy_table, one_run

    sets = {"convergence.budget_minutes": 1.0}
    r = one_run((3, "state", PARAMS, sets, {"learning_starts": 50}, 0, str(tmp_path / "models"), None))
    path = tmp_path / "models" / "dqn-state-seed3.zip"
    assert r["model"] == str(path) and path.is_file()
    model = DQN.load(path, device="cpu")
    assert greedy_table(model, 220).shape == (220,) and np.isfinite(model.exploration_rate)


def test_dqn_baseline_tensorboard_is_optional(tmp_path, capsys):
    """--tensorboard without the package is refused before any run; with it, event files are written."""
    pytest.importorskip("stable_baselines3")
    from rlga_ros.cli import main

    argv = [
        "baseline-dqn",
        "--seeds",
        "3",
        "--budget-minutes",
        "1",
        "--jobs",
        "1",
        "--rejudge",
        "0",
        "--dqn",
        "learning_starts=50",
        "--out",
        str(tmp_path / "dqn"),
        "--tensorboard",
        str(tmp_path / "tb"),
    ]
    try:
        import tensorboard  # noqa: F401
    except ImportError:
        assert main(argv) == 2
        assert "tensorboard package is not installed" in capsys.readouterr().err
        assert not (tmp_path / "dqn").exists()
        return
    assert main(argv) == 0
    assert list((tmp_path / "tb").rglob("events.out.tfevents.*"))
