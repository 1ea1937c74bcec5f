"""A seeded learning run in the real simulator whose greedy policy then follows the wall in the test map."""

import json

import numpy as np
import pytest

from rlga_ros.cli import main as rlga
from rlga_ros.core import artifacts
from rlga_ros.core.config import load_learning_config
from rlga_ros.core.learning import build_run

#: certified after 61 robot-minutes with the default experience replay (37 without it); most seeds take longer
SEED = 24
BUDGET_MIN = 90


@pytest.fixture(scope="module")
def learnt(tmp_path_factory):
    cfg = load_learning_config(["manual"], {"algo": "rlga", "convergence.budget_minutes": BUDGET_MIN})
    run = build_run(cfg, SEED)
    res = run.run()
    out = tmp_path_factory.mktemp("rlga") / "run"
    run.save(out)
    return run, res, out


def test_rlga_converges_and_follows_the_wall_in_the_test_map(learnt):
    run, res, _ = learnt
    assert res.converged and res.learning_minutes <= BUDGET_MIN
    assert res.checks[-1].converged and res.checks[-1].proper_steps == 2000
    # replay the successful check (same sensor-noise seed): 2000 proper steps again, and the robot
    # really travels along the walls of the test map rather than circling in one place
    ev = run.check.replay_last(run.learner.greedy())
    assert ev.proper_steps == 2000 and not ev.failed
    xy = ev.poses[:, :2]
    assert np.ptp(xy[:, 0]) > 3.0 and np.ptp(xy[:, 1]) > 3.0
    right = ev.ranges[:, [11, 12, 13]].min(axis=1)  # the right-side sonars keep the wall in the band
    assert np.mean((right > 0.25) & (right < 0.75)) > 0.9


def test_learning_time_counts_only_training_steps(learnt):
    run, res, _ = learnt
    st = run.learner.stats
    assert res.learning_steps == st.robot_steps
    assert res.learning_minutes == pytest.approx(st.robot_steps * 0.3 / 60)
    assert st.local_problems > 0 and st.generations > 0 and 3 <= st.population <= 20


def test_artefact_round_trip_and_rlga_evaluate(learnt, capsys):
    run, _, out = learnt
    art = artifacts.load(out)
    np.testing.assert_array_equal(art.q, run.learner.q)
    np.testing.assert_array_equal(art.policy, run.learner.greedy())
    assert art.meta["algo"] == "rlga" and art.meta["seed"] == SEED and art.meta["n_states"] == 220
    assert abs(art.arrays["steady_vector"].sum() - 1) < 1e-9
    rc = rlga(["evaluate", str(out), "--map", "test", "--steps", "2000", "--seed", "5"])
    printed = capsys.readouterr().out
    assert printed.startswith("test: ") and "proper steps" in printed
    assert rc == (0 if "2000/2000 proper steps" in printed else 1)


def test_cli_learn_writes_artefacts_and_plot(tmp_path, capsys):
    out = tmp_path / "ttd"
    rc = rlga(["learn", "--algo", "ttd", "--seed", "1", "--budget-minutes", "2", "--out", str(out)])
    assert rc == 3  # 2 robot-minutes is too short to converge: 3
    for f in (
        "policy.npz",
        "meta.json",
        "som.npz",
        "metrics.json",
        "negatives.csv",
        "trajectory_test.png",
        "learning_curve.png",
    ):
        assert (out / f).exists(), f
    m = json.loads((out / "metrics.json").read_text())
    assert m["learning_steps"] == 400 and m["converged"] is False
    assert m["timeline"] == []  # TTD: no local problems, no GA generations
    assert "did NOT converge" in capsys.readouterr().err


def test_session_timeline_follows_the_rlga_counters(tmp_path):
    """metrics.json's timeline (the learning curve's third panel) ends at the learner's final counters and
    only grows; the figure is written."""
    out = tmp_path / "rlga"
    assert rlga(["learn", "--seed", "1", "--budget-minutes", "3", "--out", str(out)]) == 3  # not converged
    m = json.loads((out / "metrics.json").read_text())
    tl = m["timeline"]
    assert tl and tl[-1][1:] == [m["stats"]["local_problems"], m["stats"]["generations"]]
    assert all(a[0] <= b[0] and a[1] <= b[1] and a[2] <= b[2] for a, b in zip(tl, tl[1:]))
    assert all(0 < s <= m["learning_steps"] for s, _, _ in tl)
    assert (out / "learning_curve.png").stat().st_size > 10_000


def test_cli_rejects_bad_parameters(capsys):
    assert rlga(["learn", "--set", "ttd.beta=7", "--no-plot"]) == 2
    assert "ttd.beta: must be <= 1.0, got 7" in capsys.readouterr().err
    assert rlga(["learn", "--set", "rlga.nonsense=1", "--no-plot"]) == 2
    assert "unknown key(s) ['nonsense']" in capsys.readouterr().err
    assert rlga(["learn", "--params", "nope", "--no-plot"]) == 2
    assert "parameter set 'nope' not found" in capsys.readouterr().err


def test_rlga_seeds_runs_in_parallel_and_summarises(tmp_path, capsys):
    from rlga_ros.seeds import parse_range

    assert parse_range("3..5") == [3, 4, 5] and parse_range("1,7") == [1, 7]
    out = tmp_path / "seeds"
    assert (
        rlga(
            [
                "seeds",
                "--algo",
                "rlga,ttd",
                "--seeds",
                "1..2",
                "--budget-minutes",
                "1",
                "--rejudge",
                "1",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert summary["rlga"]["runs"] == 2 and summary["ttd"]["runs"] == 2
    assert summary["rlga"]["converged"] == 0  # 1 robot-minute cannot converge
    row = json.loads((out / "ttd-seed2.json").read_text())
    assert row["minutes"] == 1.0 and row["converged"] is False
    assert "| rlga | 0/2 |" in capsys.readouterr().out
    assert (out / "learning_curves.png").stat().st_size > 10_000  # all four runs in one figure
    assert row["curve"]["label"] == "ttd 2" and len(row["curve"]["negatives"]) == 1
