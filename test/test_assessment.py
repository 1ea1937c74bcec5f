"""Evaluation-only maps, the reactive wall follower, and the many-run assessment (issue 8, items 1, 3, 4)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rlga_ros import cli
from rlga_ros.core.assessment import (
    Proportion,
    assess,
    assess_reactive,
    expand_maps,
    parse_starts,
    reactive_config,
    run_seed,
    wilson,
)
from rlga_ros.core.config import ConfigError, load_learning_config
from rlga_ros.core.eval_maps import evaluation_maps, is_evaluation_only
from rlga_ros.core.geometry import point_segment_distance
from rlga_ros.core.learning import build_run, seeds
from rlga_ros.core.maps import load_map
from rlga_ros.core.paths import config_dir
from rlga_ros.core.reactive import ReactiveParams, ReactiveWallFollower, reactive_policy
from rlga_ros.core.simulator import SensorFrame
from rlga_ros.core.sonar import SonarRing
from rlga_ros.core.tasks import make_task

EVAL_MAPS = ["eval_corners", "eval_corridors", "eval_curved", "eval_office"]


def test_eval_maps_shipped_and_marked():
    assert evaluation_maps() == EVAL_MAPS
    for name in EVAL_MAPS:
        w = load_map(name)
        assert w.name == name and is_evaluation_only(w) and "EVALUATION ONLY" in w.description
    assert not any(is_evaluation_only(load_map(m)) for m in ("training", "test"))


@pytest.mark.parametrize("name", EVAL_MAPS)
def test_eval_map_starts_inside_clear_and_in_the_band(name):
    """Every start: inside the walls' outline, >= 0.7 m from every wall (the body 0.46 m clear), and
    the noiseless readings there give the task's reinforcement 0 (a wall on the right inside the band,
    nothing too close) with the front free for at least 0.65 m."""
    w = load_map(name)
    assert len(w.starts) >= 6
    ring, task = SonarRing(w.segments), make_task("wall_following", w, reactive_config())
    xmin, ymin, xmax, ymax = w.bounds
    for i, p in enumerate(w.starts):
        assert xmin < p.x < xmax and ymin < p.y < ymax, (name, i)
        clearance = float(point_segment_distance([[p.x, p.y]], w.segments)[0])
        assert clearance >= 0.7, (name, i, clearance)
        r = ring.measure(p)
        assert task.reinforcement(SensorFrame(0, 0.0, p, r, False, (0.0, 0.0))) == 0.0, (name, i, r)
        assert 0.4 <= r[12] <= 0.6 and min(r[15], r[0], r[1]) > 0.65, (name, i, r)


@pytest.mark.parametrize("key", ["train_map", "convergence.test_map"])
def test_learning_refuses_eval_maps(key):
    cfg = load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], {key: "eval_office"})
    with pytest.raises(ConfigError, match=rf"{key}: map 'eval_office' .* is evaluation-only"):
        build_run(cfg, 1)


def test_cli_learn_refuses_eval_map(capsys, tmp_path):
    code = cli.main(
        ["learn", "--seed", "1", "--set", "train_map=eval_curved", "--out", str(tmp_path / "x"), "--no-plot"]
    )
    assert code == 2
    assert "evaluation-only" in capsys.readouterr().err
    assert not (tmp_path / "x").exists()


def test_wilson_against_published_values():
    """Newcombe (1998), Stat. Med. 17:857, Table II, method 3 (score interval without continuity correction)."""
    for (k, n), (lo, hi) in {
        (81, 263): (0.2553, 0.3662),
        (15, 148): (0.0624, 0.1605),
        (0, 20): (0.0, 0.1611),
        (1, 29): (0.0061, 0.1718),
        (29, 29): (0.8830, 1.0),
    }.items():
        got = wilson(k, n)
        assert got[0] == pytest.approx(lo, abs=5e-5) and got[1] == pytest.approx(hi, abs=5e-5), (k, n, got)
    assert wilson(5, 10) == pytest.approx((1 - wilson(5, 10)[1], 1 - wilson(5, 10)[0]))  # symmetric at 1/2
    assert str(Proportion(9, 10)).split()[0] == "9/10"
    with pytest.raises(ValueError):
        wilson(11, 10)


def test_run_seeds_fresh_and_disjoint_from_learning():
    s = {run_seed(m, i, k) for m in EVAL_MAPS + ["test"] for i in range(7) for k in range(20)}
    assert len(s) == 5 * 7 * 20 and min(s) >= 2**63 and max(s) < 2**64
    assert run_seed("test", 0, 0) == run_seed("test", 0, 0) != run_seed("test", 0, 0, salt=1)
    # learning's streams (learner, simulator, checks) come from 32-bit states, far below 2**63
    assert max(max(seeds(k)) for k in range(1, 200)) < 2**32


def test_reactive_follows_the_test_map_and_a_mirrored_one_fails():
    """Start 0 of the test map, one fixed fresh seed, 10 robot-minutes: proper. The same controller
    with every turn mirrored (a left-wall follower) loses the right wall at once."""
    good = assess_reactive(["test"], starts=[0], seeds=1)
    assert good.total().k == 1 and good.runs[0].proper_steps == 2000
    bad = assess_reactive(["test"], ReactiveParams(side=-1.0), starts=[0], seeds=1)
    assert bad.total().k == 0 and bad.runs[0].proper_steps < 200


def test_reactive_policy_is_a_run_policy_callable():
    pol = reactive_policy()
    assert isinstance(pol, ReactiveWallFollower) and pol.p.target == ReactiveParams().target
    w = pol.angular_speed(np.full(16, 6.5))  # nothing seen: turn right to find a wall
    assert w < 0
    r = np.full(16, 6.5)
    r[0] = 0.3  # a wall ahead: turn left hard
    assert pol.angular_speed(r) == pytest.approx(0.6)
    with pytest.raises(ValueError, match="16-sonar"):
        ReactiveWallFollower(n_sonars=8)


def test_assess_resets_callables_and_checks_inputs():
    class Straight:
        resets = 0

        def reset(self):
            self.resets += 1

        def __call__(self, obs):
            return 2

    pol = Straight()
    cfg = reactive_config()
    from rlga_ros.core.learning import resolve_som
    from rlga_ros.core.som import StateEncoder

    enc = StateEncoder.load(resolve_som(cfg.som))
    res = assess(pol, ["test"], encoder=enc, cfg=cfg, starts=[0, 1], seeds=3, steps=20)
    assert pol.resets == 6 and len(res.runs) == 6
    assert [(r.start, r.k) for r in res.runs] == [(i, k) for i in (0, 1) for k in range(3)]
    with pytest.raises(ValueError, match=r"starts: \[9\] outside the 6 starts"):
        assess(pol, ["test"], encoder=enc, cfg=cfg, starts=[9], seeds=1)
    assert expand_maps("test,eval,test") == ["test"] + EVAL_MAPS
    assert parse_starts("all") == "all" and parse_starts("0,2") == [0, 2]
    with pytest.raises(ValueError, match="--starts"):
        parse_starts("zero")


def test_assessment_reports_the_configured_control_period():
    """The report's robot-minutes and "at X s" come from ``robot.control_period``, not a fixed 0.3 s."""
    from rlga_ros.core.config import load_task_config
    from rlga_ros.core.learning import resolve_som
    from rlga_ros.core.som import StateEncoder

    cfg = load_task_config("wall_following", ["manual"], {"robot.control_period": 0.5})
    enc = StateEncoder.load(resolve_som(cfg.som))
    res = assess(lambda obs: 2, ["test"], encoder=enc, cfg=cfg, starts=[0], seeds=1, steps=120)
    head = res.table().splitlines()[0]
    assert "120-step runs (1 robot-min at 0.5 s)" in head, head
    assert res.to_dict()["control_period"] == 0.5


def test_cli_evaluate_maps_starts_seeds_prints_the_table(tmp_path, capsys):
    """A saved (unlearnt) artefact, judged on two maps × all starts × 2 seeds of short runs."""
    cfg = load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], {})
    art = build_run(cfg, 3).save(tmp_path / "art")
    out = tmp_path / "a.json"
    code = cli.main(
        [
            "evaluate",
            str(art),
            "--maps",
            "test,eval_corridors",
            "--starts",
            "all",
            "--seeds",
            "2",
            "--steps",
            "30",
            "--json",
            str(out),
        ]
    )
    text = capsys.readouterr().out
    assert code == 0
    lines = text.splitlines()
    assert lines[0].startswith(f"{art} (rlga seed 3): 30-step runs") and "2 fresh noise seeds per start" in lines[0]
    rows = {ln.split()[0] if not ln.startswith("  start") else None for ln in lines}
    assert {"test", "eval_corridors", "all"} <= rows
    assert sum(ln.startswith("  start ") for ln in lines) == 6 + 7
    d = json.loads(out.read_text())
    assert d["maps"]["test"]["runs"] == 12 and d["maps"]["eval_corridors"]["runs"] == 14
    assert len(d["maps"]["eval_corridors"]["starts"]) == 7 and len(d["runs"]) == 26
    k, n = d["total"]["proper"], d["total"]["runs"]
    assert d["total"]["wilson95"] == pytest.approx(list(wilson(k, n)))
    assert "all maps" in text and f"{k}/{n}" in text.replace(" ", "")


def test_cli_baseline_reactive_rejects_bad_input(capsys):
    assert cli.main(["baseline-reactive", "--maps", "test", "--set", "gain=2"]) == 2
    assert "not a reactive controller parameter" in capsys.readouterr().err
    assert cli.main(["baseline-reactive", "--maps", "test", "--starts", "7", "--seeds", "1"]) == 2
    assert "outside the 6 starts" in capsys.readouterr().err


def test_office_columns_are_followable():
    """The reactive controller's weak spot (eval_office's 0.5 m columns) is the controller's, not the
    map's: a constant turn of radius 1.0 m round the column is proper for 10 minutes; 0.9 m is not."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "scripts" / "eval_columns_circle.py"
    spec = importlib.util.spec_from_file_location("eval_columns_circle", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    cfg = reactive_config()
    from rlga_ros.core.learning import resolve_som
    from rlga_ros.core.som import StateEncoder

    enc = StateEncoder.load(resolve_som(cfg.som))
    ok = assess(mod.ConstantTurn(-0.1524 / 1.0), ["eval_office"], encoder=enc, cfg=cfg, starts=[5], seeds=1)
    tight = assess(mod.ConstantTurn(-0.1524 / 0.9), ["eval_office"], encoder=enc, cfg=cfg, starts=[5], seeds=1)
    assert ok.total().k == 1 and tight.total().k == 0


def test_cli_evaluate_assessment_refuses_single_run_options(tmp_path, capsys):
    cfg = load_learning_config([config_dir() / "tasks" / "wall_following.yaml", "manual"], {})
    art = build_run(cfg, 3).save(tmp_path / "art")
    assert cli.main(["evaluate", str(art), "--maps", "test", "--start", "1"]) == 2
    assert "--start: for a single run" in capsys.readouterr().err
    assert cli.main(["evaluate", str(art), "--map", "test", "--start", "1", "--steps", "5"]) in (0, 1)  # single run
