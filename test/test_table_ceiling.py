"""scripts/table_ceiling.py: the direct table search behind docs/LEARNING.md "The ceiling of a state table"."""

import numpy as np
import pytest
from script_modules import script_module

from rlga_ros.core import compiled as C
from rlga_ros.core.actions import ActionSet
from rlga_ros.core.assessment import reactive_config, run_seed
from rlga_ros.core.learning import resolve_som
from rlga_ros.core.som import StateEncoder

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")


@pytest.fixture(scope="module")
def tc():
    with script_module("table_ceiling") as mod:
        yield mod


@pytest.fixture(scope="module")
def toy(tc):
    """Test map, starts 0 and 3, 400-step runs: a bench small enough for a toy budget."""
    cfg = reactive_config()
    enc = StateEncoder.load(resolve_som(cfg.som))
    actions = ActionSet(linear_speed=cfg.robot.linear_speed)
    return tc.Bench.build(["test"], enc, cfg, actions, starts=[0, 3], steps=400), enc


def test_search_improves_a_broken_table(tc, toy):
    """An all-straight table runs into the first wall; on a toy budget the search must find a table
    that drives longer on noise seeds neither the search nor its selection used."""
    bench, enc = toy
    broken = np.full(enc.n_states, 2, dtype=np.int64)  # action 2 = straight ahead
    res = tc.search(broken, bench, budget_steps=60_000, lam=4, rounds=2, select_rounds=2, seed=3, salt=5)
    assert res.accepted >= 1
    fresh = tc.seed_set(99, 0, 0, len(bench.entries), 4)
    before, after = tc.evaluate(broken, bench, fresh), tc.evaluate(res.best, bench, fresh)
    assert after.proper_steps > 2 * before.proper_steps, (before.proper_steps, after.proper_steps)
    assert res.selection[0][0] == 0 and res.steps >= 60_000


def test_evaluate_stops_when_a_candidate_cannot_win(tc, toy):
    bench, enc = toy
    broken = np.full(enc.n_states, 2, dtype=np.int64)
    seeds = tc.seed_set(7, 0, 0, len(bench.entries), 3)
    full = tc.evaluate(broken, bench, seeds, record=True)
    assert full.runs == 6 and full.fails == 6 and len(full.windows) == 6 and not full.aborted
    cut = tc.evaluate(broken, bench, seeds, max_fails=1)
    assert cut.aborted and cut.runs == 2 and not cut.beats(full)


def test_mutation_changes_few_visited_genes(tc, toy):
    bench, enc = toy
    table = np.full(enc.n_states, 2, dtype=np.int64)
    par = tc.evaluate(table, bench, tc.seed_set(7, 0, 0, len(bench.entries), 1), record=True)
    rng = np.random.default_rng(0)
    for _ in range(50):
        child, genes = tc.mutate(table, par, rng, 5)
        changed = np.flatnonzero(child != table)
        assert 1 <= len(changed) <= 4 and sorted(changed) == sorted(genes)
        assert set(changed) <= set(par.visited)


def test_search_seeds_never_meet_assessment_seeds(tc):
    s = tc.seed_set(1, 12, 0, 12, 3)
    assert s.shape == (3, 12) and s.min() >= 0 and s.max() < 2**32
    assert run_seed("test", 0, 0) >= 2**63  # the final judging's seeds
