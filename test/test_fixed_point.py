"""scripts/fixed_point.py: learning started on a good table (docs/LEARNING.md "Does learning keep a good table?")."""

import numpy as np
import pytest
from script_modules import script_module

from rlga_ros.core import compiled as C

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")


@pytest.fixture(scope="module")
def fp():
    with script_module("fixed_point") as mod:
        yield mod


@pytest.fixture(scope="module")
def table(fp):
    return fp.load_table(fp.DEFAULT_TABLE)


def test_margin_q_makes_the_table_greedy(fp, table):
    for m in (0.01, 0.5):
        q = fp.margin_q(table, 5, m)
        assert np.array_equal(q.argmax(axis=1), table)
        gap = q[np.arange(len(table)), table][:, None] - q
        assert np.allclose(np.sort(gap, axis=1)[:, 1:], m)  # every other action exactly m below
    with pytest.raises(ValueError, match="margin"):
        fp.margin_q(table, 5, 0.0)


def test_force_argmax_moves_values_onto_the_table(fp, table):
    rng = np.random.default_rng(3)
    q = rng.uniform(-3, 0, (len(table), 5))
    q[:20] = -1.0  # ties everywhere
    q[20:40, :2] = 0.0  # a tie at the top
    f = fp.force_argmax(q, table)
    assert np.array_equal(f.argmax(axis=1), table)
    assert (f == f.max(axis=1, keepdims=True)).sum(axis=1).max() == 1  # a unique greedy action
    assert np.allclose(np.sort(f, axis=1), np.sort(q, axis=1), atol=1e-8)  # the same values, moved
    assert fp.agreement(q, table) < 0.5 < fp.agreement(f, table) == 1.0


def test_agreement_counts_only_the_masked_states(fp):
    q = np.array([[0.0, -1], [0.0, -1], [-1, 0.0]])
    t = np.array([0, 1, 1])
    assert fp.agreement(q, t) == pytest.approx(2 / 3)
    assert fp.agreement(q, t, mask=[True, False, True]) == 1.0
    assert fp.agreement(q, t, weights=[0.0, 3.0, 1.0]) == pytest.approx(0.25)


def test_judge_is_assess_compiled(fp, table):
    """The snapshot judge runs core/assessment's seeds: the same proper runs as assess(compiled)."""
    from rlga_ros.core.assessment import assess

    run = fp.build_run(fp.config("ttd", 1.0, 200), 1)
    judge = fp.Judge(run.cfg, run.encoder, run.actions, maps=("test",), seeds=1, salt=fp.JUDGE_SALT)
    bad = np.zeros_like(table)  # one action everywhere: fails from some starts
    for pol in (table, bad):
        a = assess(pol, ["test"], encoder=run.encoder, cfg=run.cfg, seeds=1, salt=fp.JUDGE_SALT, rollouts="compiled")
        j = judge(pol)
        assert j["test"] == [sum(r.proper for r in a.runs), len(a.runs)]
    assert judge(bad)["test"][0] < judge(table)["test"][0]


def test_short_run_starts_on_the_table_and_reports_agreement(fp, table):
    """Q0 is the learner's Q (unvisited states keep it exactly), the first snapshot is the table."""
    q0 = fp.margin_q(table, 5, 0.01)
    run, snaps, cert = fp.learn_from("ttd", 1001, q0, minutes=3.0, every_minutes=1.0)
    assert cert is None
    period = run.cfg.robot.control_period
    assert [round(s * period / 60, 6) for s, _, _ in snaps.qs] == [0.0, 1.0, 2.0, 3.0]
    agree = [fp.agreement(q, table, mask=v) for _, q, v in snaps.qs[1:]]
    assert all(0.0 <= a <= 1.0 for a in agree)
    assert fp.agreement(snaps.qs[0][1], table) == 1.0
    _, q_end, visited = snaps.qs[-1]
    assert visited.any() and not visited.all()
    assert np.array_equal(q_end[~visited], q0[~visited])
    assert not np.array_equal(q_end[visited], q0[visited])  # it did learn (TTD explores: ε-greedy)


def test_control_without_certificate_keeps_one_snapshot(fp):
    run, snaps, cert = fp.learn_from("ttd", 1, None, minutes=2.0, every_minutes=1.0, certify_budget=2.0)
    assert cert is None and len(snaps.qs) == 1
    assert run.session.robot_steps == 400  # stopped at its certify budget


def test_behaviour_table_drives_the_robot(fp, table):
    """Acting by another table (all action 0) while Q starts on the good one: the updates land on the
    behaviour's actions, which the greedy policy alone would never take."""
    q0 = fp.margin_q(table, 5, 0.5)
    bad = np.zeros_like(table)
    run, snaps, _ = fp.learn_from(
        "ttd", 1001, q0, minutes=2.0, every_minutes=1.0, sets={"baseline.epsilon": 0.0}, behaviour=bad
    )
    _, q_end, visited = snaps.qs[-1]
    moved = visited & (table != 0)
    assert moved.any()
    assert not np.allclose(q_end[moved, 0], q0[moved, 0])  # action 0 was taken and learnt from there
    assert np.allclose(q_end[~visited], q0[~visited])
    with pytest.raises(ValueError, match="behaviour"):
        fp.learn_from("rlga", 1, q0, minutes=1.0, behaviour=bad)
