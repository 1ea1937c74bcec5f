"""scripts/parameter_sweep.py: its argument parsing and summary logic on hand-made rows (no learning)."""

import pytest
from script_modules import script_module


@pytest.fixture(scope="module")
def ps():
    with script_module("parameter_sweep") as mod:
        yield mod


def _row(label, seed, converged, minutes, fresh):
    return {
        "label": label,
        "seed": seed,
        "converged": converged,
        "minutes": minutes,
        "fresh": {"test": fresh},
        "cpu_seconds": 1.0,
    }


def test_parse_sweep_items_and_grid(ps):
    assert ps.parse_sweep(["rlga.replays=0, 10", "baseline.epsilon=0.2"], "rlga") == [
        ("rlga.replays", ["0", "10"]),
        ("baseline.epsilon", ["0.2"]),
    ]
    assert ps.parse_sweep(["none"], "rlga") == []
    grid = ps.parse_sweep(None, "rlga")
    assert ("rlga.markov_filter", ["false"]) in grid  # a bool as YAML text, not 'False'
    for bad in (["replays=1"], ["rlga.replays="], ["rlga.replays"], ["rlga.replays=1", "rlga.replays=2"]):
        with pytest.raises(SystemExit):
            ps.parse_sweep(bad, "rlga")


def test_variants_default_first_base_everywhere(ps):
    v = ps.build_variants([("rlga.replays", ["0", "10"])], "learning.backend=compiled", ["both:rlga.replays=0,x.y=1"])
    assert [x[0] for x in v] == ["default", "replays=0", "replays=10", "both"]
    assert v[0][1] == "default:learning.backend=compiled"
    assert v[1][1] == "replays=0:learning.backend=compiled,rlga.replays=0"
    assert v[3][1] == "both:learning.backend=compiled,rlga.replays=0,x.y=1"
    assert v[1][2:] == ("rlga.replays", "0") and v[3][2:] == (None, None)
    assert ps.build_variants([], "", [])[0][1] == "default"
    with pytest.raises(SystemExit):  # two variants of one name would share cached rows
        ps.build_variants([("rlga.replays", ["0"])], "", ["replays=0:rlga.replays=1"])


def test_compiled_refusal_named_before_any_run(ps):
    v = ps.build_variants([("rlga.selection", ["q_biased"])], "learning.backend=compiled", [])
    with pytest.raises(SystemExit, match="rlga.selection"):
        ps.check_variants(v, "rlga", "wall_following", ["manual"])
    with pytest.raises(SystemExit, match="no_such_key"):
        ps.check_variants(ps.build_variants([("rlga.no_such_key", ["1"])], "", []), "rlga", "wall_following", [])


def test_budget_curve_counts_runs_certified_within_each_budget(ps):
    rows = [
        _row("default", 1, True, 35.0, []),
        _row("default", 2, True, 120.0, []),
        _row("default", 3, True, 300.0, []),
    ]
    rows.append(_row("default", 4, False, 480.0, []))
    c = ps.budget_curve(rows, [60, 120, 240, 480], 480)
    assert [x["converged"] for x in c] == [1, 2, 2, 3]
    assert [x["runs"] for x in c] == [4] * 4
    assert c[1]["mean_min"] == pytest.approx(77.5) and c[0]["median_min"] == 35.0
    with pytest.raises(SystemExit):  # a longer budget than the runs had cannot be read off them
        ps.budget_curve(rows, [600], 480)


def test_sweep_table_rows_and_p_values(ps):
    from rlga_ros.compare import summarise

    rows = []
    for s in range(1, 7):  # default: 1 of 6 certified; replays=10: 6 of 6
        rows.append(_row("default", s, s == 1, 100.0 if s == 1 else 120.0, [[s == 1, False]]))
        rows.append(_row("replays=10", s, True, 30.0 + s, [[True, True]]))
    variants = ps.build_variants([("rlga.replays", ["10"])], "", [])
    summary = summarise(rows, [v[0] for v in variants], 120.0, ["test"])
    table = ps.sweep_table(summary, variants, ["test"]).splitlines()
    assert table[2].startswith("| (default) |  | 1/6 | 100.0 | 1/2 |")
    cells = [c.strip() for c in table[3].split("|")[1:-1]]
    assert cells[:5] == ["rlga.replays", "10", "6/6", "33.5 ± 1.9", "12/12"]
    assert float(cells[5]) == pytest.approx(0.0152, abs=1e-3)  # Fisher 6/6 against 1/6
    assert float(cells[6]) < 0.01 and float(cells[7]) < 0.01


def test_versus_same_seeds_only(ps):
    a = [_row("default", s, True, 20.0 + s, []) for s in range(1, 9)]
    b = [_row("default", s, s <= 2, 100.0 if s <= 2 else 120.0, []) for s in range(1, 9)]
    v = ps.versus(a, b, 120.0)
    assert v["converged"] == [8, 2] and v["runs"] == 8
    assert v["fisher_p"] == pytest.approx(0.00699, abs=1e-4) and v["logrank_p"] < 0.01 and v["mwu_p"] < 0.01
    assert ps.versus(a, a, 120.0)["fisher_p"] == 1.0
    with pytest.raises(SystemExit):
        ps.versus(a, b[:-1], 120.0)


def test_fisher_power_grows_with_effect_and_seeds(ps):
    assert ps.fisher_power(0.1, 0.1, 30, trials=400) < 0.1  # no effect: about alpha or less
    small, big = ps.fisher_power(0.1, 0.5, 30, trials=400), ps.fisher_power(0.1, 0.5, 60, trials=400)
    assert 0.5 < small < big and big > 0.95
