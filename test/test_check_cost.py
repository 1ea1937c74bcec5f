"""The cheap convergence check of the compiled path (docs/PERFORMANCE.md, "Checks as cheap as learning").

A check of the compiled judge makes its runs without the per-run Python of :meth:`Rollouts.run`: the run
seeds by a compiled SeedSequence, the starts through the wire once, numba's generator saved and restored
by copying its state words. What a check decides must not change: these tests hold each piece to the
reference it replaces (numpy's ``SeedSequence``, ``kernel_seed``, numba's ``rnd_get_state`` /
``rnd_set_state``, a loop of single runs over ``iter_plan``).
"""

from __future__ import annotations

import numpy as np
import pytest

from rlga_ros.core import compiled as C

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")
if C.HAVE_NUMBA:
    from rlga_ros.core import kernels as K

from rlga_ros.core.actions import ActionSet  # noqa: E402
from rlga_ros.core.config import LearningConfig  # noqa: E402
from rlga_ros.core.evaluation import ConvergenceCheck  # noqa: E402
from rlga_ros.core.learning import resolve_som  # noqa: E402
from rlga_ros.core.maps import load_map  # noqa: E402
from rlga_ros.core.som import StateEncoder  # noqa: E402
from rlga_ros.core.tasks import make_task  # noqa: E402


def test_seed_state_is_numpys_seedsequence():
    """Entropy of 1-6 ints, 0, one word, several words: SeedSequence(...).generate_state(1)[0] and
    kernel_seed of it, exactly."""
    rng = np.random.default_rng(7)
    cases = [[0], [1], [2**32 - 1], [2**32], [2**62 + 3], [5, 7, 0, 0], [2**40 + 1, 7, 3, 11, 2**33]]
    for _ in range(2000):
        cases.append(
            [int(rng.integers(0, 2**62)) >> int(rng.choice([61, 40, 31, 30, 0])) for _ in range(rng.integers(1, 7))]
        )
    for ents in cases:
        w = np.array([x for e in ents for x in C.int_words(e)], np.int64)
        ref = int(np.random.SeedSequence(ents).generate_state(1)[0])
        assert K.seed_state(w, len(w), np.zeros(4, np.int64)) == ref, ents
        assert K.run_kernel_seed(w, len(w), True) == C.kernel_seed(ref), ents
        w0 = np.array(C.int_words(ents[0]), np.int64)
        assert K.run_kernel_seed(w0, len(w0), False) == C.kernel_seed(ents[0]), ents


def test_int_words():
    assert C.int_words(0) == [0]
    assert C.int_words(2**32 + 5) == [5, 1]
    with pytest.raises(ValueError):
        C.int_words(-1)


@pytest.fixture(scope="module")
def judge_setup():
    from rlga_ros.bench import _judge_policy

    policy, cfg, enc, world, task, acts = _judge_policy()
    return policy, cfg, enc, world, task, acts


def _reference(check: ConvergenceCheck, policy, call: int):
    """A check's test-map runs as one single run per plan entry, seeds by numpy (the loop it replaces)."""
    judge = check.rollouts.judge()
    pol = judge.prepare(policy)
    passed, last = 0, None
    for start, seed in check.iter_plan(call):
        last = judge.run_prepared(pol, judge.start_pose(start), C.kernel_seed(seed), True, check.steps)
        if last[2]:
            break
        passed += 1
    return last, passed, judge.end_pose()


@pytest.mark.parametrize("rule,runs", [("certified", 1), ("paper", 3)])
@pytest.mark.parametrize("seed", [3, 2**40 + 17])
def test_compiled_check_makes_the_reference_runs(judge_setup, rule, runs, seed):
    """The distilled policy passes some runs of 120 steps and fails others: every call's verdict, runs
    passed, steps, proper steps, negatives and end pose equal the per-run loop's (multi-word seeds too)."""
    policy, cfg, enc, world, task, acts = judge_setup
    check = ConvergenceCheck(
        world, enc, task, acts, 120, 0, seed, runs=runs, rule=rule, rounds=2,
        sim_kwargs={"robot": cfg.robot, "sonar": cfg.sonar}, rollouts="compiled",
    )  # fmt: skip
    passes = fails = 0
    for call in range(40):
        res = check(policy)
        (done, proper, failed, neg), passed, end = _reference(check, policy, call)
        assert (res.steps, res.proper_steps, res.failed, res.negatives) == (done, proper, failed, neg), call
        assert res.extra["passed"] == passed and res.extra["runs"] == passed + int(failed)
        assert res.extra["end"] == end and res.extra["backend"] == "compiled"
        passes += passed
        fails += failed
    assert passes > 0 and fails > 0  # both outcomes were exercised


def test_replay_last_records_the_same_run(judge_setup):
    """``replay_last`` (recorded, the per-run path) replays what the cheap path judged."""
    policy, cfg, enc, world, task, acts = judge_setup
    check = ConvergenceCheck(
        world, enc, task, acts, 120, 0, 5, rule="certified", sim_kwargs={"robot": cfg.robot, "sonar": cfg.sonar},
        rollouts="compiled",
    )  # fmt: skip
    for _ in range(5):
        res = check(policy)
        again = check.replay_last(policy, record=True)
        assert (again.steps, again.proper_steps, again.failed, again.extra["passed"]) == (
            res.steps, res.proper_steps, res.failed, res.extra["passed"],
        )  # fmt: skip
        assert len(again.states) == again.steps + 1


def test_rng_snapshot_restores_like_rnd_set_state():
    """Saving and restoring numba's generator by its state words gives the draws rnd_get_state /
    rnd_set_state give (a cached Gaussian dropped), checked by the snapshot itself and here again."""
    from rlga_ros.core.compiled_learning import _RNG, _get_rng, _RngSnapshot, _set_rng

    snap = _RngSnapshot()
    assert snap._setup(), "numba's rnd_state_t is not the struct the snapshot copies"
    snap._ok = True
    out = np.zeros((2, 5))
    for k, (save, restore) in enumerate(((_get_rng, _set_rng), (snap.save, snap.restore))):
        K.seed_noise(99)
        K.draw_normals(out[k, :3])  # an odd count: a Gaussian left cached
        saved = save()
        K.seed_noise(1)
        K.draw_normals(out[k, 3:4])
        restore(saved)
        K.draw_normals(out[k, 4:])
    assert np.array_equal(out[0], out[1])
    assert _RNG.save() is not None


def test_learning_loop_unchanged_by_check_interval_with_snapshot():
    """What is learnt does not depend on the checks (their rollouts re-seed numba's generator): the same
    Q-table with checks every 100 steps and with none, through the snapshot's save and restore."""
    import dataclasses

    from rlga_ros.core.learning import build_run

    qs = []
    for every in (100, 10**9):
        cfg = LearningConfig(algo="ttd")
        cfg = dataclasses.replace(
            cfg,
            learning=dataclasses.replace(cfg.learning, backend="compiled"),
            convergence=dataclasses.replace(
                cfg.convergence, rollouts="compiled", budget_minutes=1500 * 0.3 / 60, check_every_steps=every
            ),
        )
        run = build_run(cfg, 4)
        run.run()
        qs.append(np.array(run.learner.q))
    assert np.array_equal(qs[0], qs[1])


def test_setup_of_judge_policy_map():
    """(the fixture's world is the test map, the judge's start poses are its starts through the wire)"""
    cfg = LearningConfig()
    world = load_map(cfg.convergence.test_map)
    enc = StateEncoder.load(resolve_som(cfg.som))
    j = C.CompiledJudge(world, enc, make_task(cfg.task, world, cfg), ActionSet(), cfg.robot, cfg.sonar)
    x, y, th = j.start_pose(world.starts[0])
    assert abs(x - world.starts[0].x) < 1e-6 and abs(y - world.starts[0].y) < 1e-6 and -np.pi <= th <= np.pi
