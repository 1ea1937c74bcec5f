"""``rlga experiment``: files written, aggregation, censoring, statistics, sphere radius, determinism."""

import json
import math
import statistics

import numpy as np
import pytest

from rlga_ros import experiments as ex
from rlga_ros.cli import main as rlga

TINY = ["--seeds", "1..1", "--budget-minutes", "1.5", "--rejudge", "1", "--chi-steps", "100", "--jobs", "2"]


def _row(label, seed, minutes, converged, proper=1, judged=2):
    return {
        "label": label,
        "seed": seed,
        "minutes": minutes,
        "converged": converged,
        "rejudged_proper": proper,
        "rejudged": judged,
    }


def test_summary_of_hand_made_rows_mean_sd_median_censoring():
    rows = [
        _row("a", 1, 10.0, True),
        _row("a", 2, 20.0, True),
        _row("a", 3, 60.0, True),
        _row("a", 4, 120.0, False, 0),
        _row("a", 5, 120.0, False, 0),
    ]
    s = ex.summarise_strategy(rows, 120.0)
    assert (s["n"], s["converged"], s["not_converged"]) == (5, 3, 2)
    assert s["mean_min"] == pytest.approx(30.0)
    assert s["sd_min"] == pytest.approx(statistics.stdev([10, 20, 60]))  # sample σ (n − 1)
    assert s["median_min"] == 20.0
    assert s["median_censored_min"] == 60.0  # 10, 20, 60, >120, >120
    assert (s["rejudged_proper"], s["rejudged"]) == (3, 6)  # converged policies only
    rows.append(_row("a", 6, 120.0, False))
    rows.append(_row("a", 7, 120.0, False))
    assert ex.summarise_strategy(rows, 120.0)["median_censored_min"] is None  # the median itself is censored
    assert ex.censored_times([_row("a", 1, 77.0, False)], 50.0) == [50.0]


def test_mann_whitney_and_log_rank_on_known_samples():
    # complete separation, n = 5 + 5: U = 0; normal approximation with continuity correction
    mw = ex.mann_whitney([1, 2, 3, 4, 5], [6, 7, 8, 9, 10])
    assert mw["U"] == 0
    z = (12.5 - 0.5) / math.sqrt(25 * 11 / 12)
    assert mw["z"] == pytest.approx(-z) and mw["p"] == pytest.approx(math.erfc(z / math.sqrt(2)))
    # identical samples: no difference
    assert ex.mann_whitney([1, 2, 3], [1, 2, 3])["p"] == pytest.approx(1.0)
    # censored runs tie at the budget: U counts ties as 1/2
    assert ex.mann_whitney([120, 120], [120, 10])["U"] == pytest.approx(3.0)
    lr = ex.log_rank([(1, True), (2, True), (3, True)], [(4, True), (5, True), (9, False)])
    assert lr["chi2"] > 3.0 and lr["p"] < 0.1
    assert ex.log_rank([(1, True), (2, True)], [(1, True), (2, True)])["chi2"] == pytest.approx(0.0)


def test_sphere_radius_on_known_vectors():
    r, mean = ex.sphere_radius([[1, 0, 0], [0, 1, 0]])
    assert np.allclose(mean, [0.5, 0.5, 0]) and r == pytest.approx(math.sqrt(0.5))
    assert ex.sphere_radius([[0.2, 0.8]] * 3)[0] == pytest.approx(0.0, abs=1e-12)
    # the farthest vector sets the radius: mean (0.25, 0.75); distances 0.25·√2 and 0.75·√2
    r, _ = ex.sphere_radius([[0, 1], [0, 1], [0, 1], [1, 0]])
    assert r == pytest.approx(0.75 * math.sqrt(2))


def test_aggregate_has_every_pair_of_strategies():
    rows = [_row(k, s, 10.0 * s + i, s < 3) for i, k in enumerate(ex.STRATEGIES) for s in (1, 2, 3)]
    agg = ex.aggregate_table1(rows, 120.0)
    assert list(agg["strategies"]) == list(ex.STRATEGIES)
    n = len(ex.STRATEGIES)
    assert len(agg["tests"]) == n * (n - 1) // 2
    md = ex.table1_markdown(agg)
    assert "rlga-optimised" in md and "Mann–Whitney" in md


def test_the_papers_rows_learn_without_replay_and_the_defaults_row_with_it():
    """Table I reproduces the paper's algorithms (no experience replay) and shows rlga learn's default beside
    them; a --set of the command still reaches every row."""
    from rlga_ros.core.config import load_task_config

    specs = {sp["label"]: sp for sp in ex.make_specs(list(ex.STRATEGIES), [1], 120.0, 0, 0, {"ttd.m": 25})}

    def replay(label):
        sp = specs[label]
        cfg = load_task_config("wall_following", sp["params"], {**sp["sets"], "algo": sp["algo"]})
        assert cfg.ttd.m == 25
        return cfg.replay.used_by(cfg.algo).buffer_steps

    assert [replay(k) for k in ("ttd-manual", "ttd-optimised", "rlga-manual", "rlga-optimised")] == [0, 0, 0, 0]
    assert replay("rlga-manual-replay") == 6000
    assert specs["rlga-manual"]["config"] != specs["rlga-manual-replay"]["config"]


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    a, b = tmp_path_factory.mktemp("exp_a"), tmp_path_factory.mktemp("exp_b")
    for out in (a, b):
        assert rlga(["experiment", "table1", *TINY, "--out", str(out)]) == 0
    return a, b


def test_table1_writes_raw_runs_table_and_figure(tiny_runs):
    a, _ = tiny_runs
    for f in ("table1.json", "table1.md", "fig4_learning_times.png", "table1_timing.json"):
        assert (a / f).stat().st_size > 0, f
    runs = sorted(p.name for p in (a / "runs").glob("*.json"))
    assert runs == sorted(f"{k}-seed1.json" for k in ex.STRATEGIES)
    row = json.loads((a / "runs" / "rlga-manual-seed1.json").read_text())
    assert len(row["policy"]) == len(row["chi"]) and sum(row["chi"]) == pytest.approx(1.0)
    assert row["negatives_per_window"] and row["spec"]["budget"] == 1.5
    agg = json.loads((a / "table1.json").read_text())
    assert agg["strategies"]["ttd-manual"]["n"] == 1


def test_same_seeds_give_the_same_json(tiny_runs):
    a, b = tiny_runs
    assert (a / "table1.json").read_text() == (b / "table1.json").read_text()
    for p in (a / "runs").glob("*.json"):
        ra, rb = json.loads(p.read_text()), json.loads((b / "runs" / p.name).read_text())
        ra.pop("wall_seconds"), rb.pop("wall_seconds")
        assert ra == rb, p.name


def test_fig7_and_stability_reuse_the_cached_runs(tiny_runs):
    a, _ = tiny_runs
    assert rlga(["experiment", "stability", *TINY, "--out", str(a)]) == 0
    assert json.loads((a / "stability_timing.json").read_text())["learnt"] == 0
    st = json.loads((a / "stability.json").read_text())
    assert set(ex.STRATEGIES) <= set(st["strategies"])
    for name, v in st["strategies"].items():  # both readings of "steady vector of a solution"
        assert "radius" in v and "radius_learning_chain" in v, name
        if v["converged"]:
            assert 0.0 <= v["radius_learning_chain"] <= 2**0.5, (name, v)
    row = json.loads(next((a / "runs").glob("*.json")).read_text())
    assert abs(sum(row["chi_learning"]) - 1.0) < 1e-9 and min(row["chi_learning"]) >= 0.0
    assert (a / "stability_chi.png").stat().st_size > 0
    assert rlga(["experiment", "fig7", *TINY, "--out", str(a)]) == 0
    csv = (a / "fig7_negatives.csv").read_text().splitlines()
    assert csv[0] == "window_end_min,ttd-manual seed 1,rlga-manual seed 1"
    assert (a / "fig7_negatives.png").stat().st_size > 0


def test_cached_runs_are_keyed_on_the_preset_params_and_encoder():
    """A cached run is reused only when the task preset, the parameter file and the encoder are the same."""
    from rlga_ros.experiments import config_fingerprint, make_specs

    door = config_fingerprint("door_traversal", "manual")
    assert door == config_fingerprint("door_traversal", "manual")
    assert door != config_fingerprint("door_traversal", "manual", {"som": "wall_following"})
    assert door != config_fingerprint("door_traversal", "optimised")
    assert door != config_fingerprint("wall_following", "manual")
    a, b = make_specs(["ttd-manual", "ttd-optimised"], [1], 60, 0, 0)
    assert a["config"] != b["config"]


def test_cached_runs_are_keyed_on_the_resolved_defaults(monkeypatch):
    """A changed default (``convergence.rollouts`` became ``compiled``) is a changed key: rows learnt under
    the old default must not be reused as if they were the new one's."""
    import dataclasses

    from rlga_ros.core import config as config_module
    from rlga_ros.experiments import config_fingerprint

    before = config_fingerprint("wall_following", "manual")
    real = config_module.load_task_config

    def other_default(*a, **kw):
        cfg = real(*a, **kw)
        return dataclasses.replace(cfg, convergence=dataclasses.replace(cfg.convergence, rollouts="pymunk"))

    monkeypatch.setattr(config_module, "load_task_config", other_default)
    assert config_fingerprint("wall_following", "manual") != before
