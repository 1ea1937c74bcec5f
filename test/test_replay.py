"""Experience replay (``replay.*``, core/replay.py): the buffer's bound and segments, prioritised draws,
what a replay changes in Q on a hand-made case, the config refusals (the compiled backend takes it), off = the run
of before, and checkpoint/resume with the buffer on."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from rlga_ros.core import checkpoint
from rlga_ros.core.config import ConfigError, ReplayParams, TTDParams, load_learning_config
from rlga_ros.core.replay import ReplayBuffer

ON = {
    "replay.learners": "both",
    "replay.buffer_steps": 2000,
    "replay.segment_steps": 40,
    "replay.every_steps": 100,
    "replay.segments": 6,
}


def _buffer(**kw) -> ReplayBuffer:
    return ReplayBuffer(dataclasses.replace(ReplayParams(), **kw), TTDParams())


def test_the_buffer_keeps_segments_and_stays_within_its_bound():
    buf = _buffer(buffer_steps=100, segment_steps=30)
    for t in range(1000):
        buf.record(t, t % 5, -1.0 if t % 97 == 0 else 0.0, t + 1)
        if t % 250 == 249:
            buf.close()  # a teleport: the trajectory ends, a shorter last segment
        assert buf.steps <= 100 and sum(len(seg[1]) for seg in buf.segments) == buf.steps
    assert all(1 <= len(seg[1]) <= 30 for seg in buf.segments)
    # the newest experience is what is kept, and each segment's end state is the state after its last step
    s, a, r, end, terminal, _ = buf.segments[-1]
    assert end == int(s[-1]) + 1 and not terminal
    assert len(buf.segments) >= 4 and buf.segments[0][0][0] >= 1000 - 100 - 30  # the oldest were dropped
    assert [int(seg[0][0]) for seg in buf.segments] == sorted(int(seg[0][0]) for seg in buf.segments)
    with pytest.raises(ValueError, match="replay.buffer_steps"):
        _buffer(buffer_steps=10, segment_steps=30)


def test_a_terminal_step_closes_its_segment():
    buf = _buffer(buffer_steps=100, segment_steps=30)
    buf.record(0, 1, 0.0, 1)
    buf.record(1, 2, 1.0, 2, terminal=True)
    assert len(buf) == 1 and buf.segments[0][3:5] == (2, True) and not buf._a


def _mixed(n_fail: int, n_ok: int) -> ReplayBuffer:
    buf = _buffer(buffer_steps=10000, segment_steps=10, segments=8)
    for k in range(n_fail + n_ok):
        bad = k < n_fail
        for t in range(10):
            buf.record(k, 0, -1.0 if bad and t == 9 else 0.0, k)
    return buf


def test_prioritised_draws_come_from_segments_with_negatives():
    rng = np.random.default_rng(0)
    buf = _mixed(20, 80)  # segments 0..19 hold a negative reinforcement
    buf.p = dataclasses.replace(buf.p, prioritise_failures=1.0)
    for _ in range(200):
        chosen = buf.choose(rng)
        assert len(chosen) == 8 == len(set(chosen)) and max(chosen) < 20
    buf.p = dataclasses.replace(buf.p, prioritise_failures=0.5)
    hits = [sum(i < 20 for i in buf.choose(rng)) for _ in range(500)]
    assert min(hits) >= 4 and 4.6 < np.mean(hits) < 5.2  # 4 prioritised + 4 uniform (0.2 of them failing)
    buf.p = dataclasses.replace(buf.p, prioritise_failures=0.0)
    hits = [sum(i < 20 for i in buf.choose(rng)) for _ in range(500)]
    assert 1.3 < np.mean(hits) < 1.9  # uniform: 8 · 0.2 = 1.6 expected
    few = _mixed(3, 97)
    few.p = dataclasses.replace(few.p, prioritise_failures=1.0)
    assert all({0, 1, 2} <= set(few.choose(rng)) for _ in range(50))  # as many as exist, the rest uniform
    none = _mixed(0, 20)
    assert len(set(none.choose(rng))) == 8  # no negatives anywhere: uniform, without replacement


def test_a_replay_changes_q_as_the_hand_computed_targets_say():
    """Segment s0 -a2-> s1 -a3-> s2 with r = 0, −1. λ = 0: only (s1, a3) moves, to −β; the old policy's later
    reward does not reach (s0, a2). λ = 0.8: (s0, a2) gets β·γλ·(−1) too."""
    p = TTDParams()
    for lam, q02 in ((0.0, 0.0), (0.8, p.beta * p.gamma * 0.8 * -1.0)):
        buf = _buffer(buffer_steps=100, segment_steps=50, segments=1, lam=lam)
        buf.record(0, 2, 0.0, 1)
        buf.record(1, 3, -1.0, 2)
        buf.close()
        q = np.zeros((3, 5))
        assert buf.burst(q, np.random.default_rng(0)) == 2
        want = np.zeros((3, 5))
        want[1, 3], want[0, 2] = -p.beta, q02
        np.testing.assert_allclose(q, want, rtol=0, atol=1e-15)


def test_a_learner_replays_only_every_every_steps():
    from rlga_ros.core.learning import build_run

    run = build_run(load_learning_config([], {**ON, "convergence.budget_minutes": 3}), 2)
    env, lrn = run.make_env(), run.learner
    buf = lrn.replay_buffer
    assert buf is not None
    calls = []
    orig = buf.burst
    buf.burst = lambda q, rng: calls.append(lrn.stats.robot_steps) or orig(q, rng)
    run.session.run(env)
    assert calls and all(b - a >= 100 for a, b in zip(calls, calls[1:]))
    assert buf.steps <= 2000 and lrn.stats.extra["replay_bursts"] == len(calls) == buf.bursts


@pytest.mark.parametrize(
    "sets, key",
    [
        ({"replay.buffer_steps": -1}, "replay.buffer_steps"),
        ({"replay.prioritise_failures": 1.5}, "replay.prioritise_failures"),
        ({"replay.lam": -0.1}, "replay.lam"),
        ({"replay.segments": 0}, "replay.segments"),
        ({"replay.every_steps": "often"}, "replay.every_steps"),
        ({"replay.buffer_steps": 10, "replay.segment_steps": 50}, "replay.buffer_steps"),
        ({"replay.size": 10}, "replay: unknown key(s) ['size']"),
    ],
)
def test_bad_replay_settings_are_refused_naming_the_key(sets, key):
    with pytest.raises(ConfigError) as e:
        load_learning_config([], sets)
    assert key in str(e.value)


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_the_compiled_backend_takes_replay(algo):
    """The compiled loop implements replay (test/test_compiled_replay.py compares it with this module)."""
    from rlga_ros.core.compiled_learning import refuse_unsupported

    refuse_unsupported(load_learning_config([], {**ON, "learning.backend": "compiled", "algo": algo}))


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_off_is_the_run_of_before_and_on_changes_it(algo):
    """buffer_steps 0 (whatever the other replay keys say): no buffer, the same Q-table and run id as the
    default; on: another Q-table."""
    from rlga_ros.core.learning import build_run

    base = {"algo": algo, "convergence.budget_minutes": 2, "replay.buffer_steps": 0}
    runs = [
        build_run(load_learning_config([], {**base, **sets}), 5)
        for sets in ({}, {"replay.segments": 3, "replay.lam": 0.5}, ON)
    ]
    for r in runs:
        r.run()
    default, off, on = runs
    assert off.learner.replay_buffer is None and off.run_id == default.run_id
    assert np.array_equal(off.learner.q, default.learner.q)
    assert on.run_id != default.run_id and not np.array_equal(on.learner.q, default.learner.q)
    from rlga_ros.compare import _config_digest  # rlga compare's row cache: off rows are the rows of before

    assert (
        _config_digest(algo, [], {"replay.buffer_steps": 0})
        == _config_digest(algo, [], {"replay.buffer_steps": 0, "replay.segments": 3})
        != _config_digest(algo, [], ON)
    )


def test_resume_with_replay_rebuilds_the_buffer_bit_for_bit(tmp_path):
    """Design: a checkpoint re-executes the run (core/checkpoint.py), so the buffer is rebuilt exactly; its
    digest is checked like every other piece of state, and the resumed run ends with the Q-table of the
    run never interrupted."""
    from rlga_ros.core.learning import build_run

    cfg = load_learning_config([], {**ON, "convergence.budget_minutes": 8})
    ref = build_run(cfg, 3)
    ref.run()

    run = build_run(cfg, 3)
    env = run.make_env()
    ck = checkpoint.Checkpointer(run, tmp_path, every=1000, sim=env.sim)
    cmd = run.session.pending
    for _ in range(1000):
        obs = env.apply(cmd)
        cmd = run.session.observe(obs)
        ck.observed(obs)
    doc = checkpoint.read(tmp_path)
    assert doc["commands"] == 1000 and "learner.replay_buffer" in doc["digest"]
    assert run.learner.replay_buffer.bursts > 0 and len(run.learner.replay_buffer) > 0

    r = checkpoint.resume(tmp_path)
    assert r.run.learner.replay_buffer.digest() == run.learner.replay_buffer.digest()
    r.run.session.run(r.env)
    assert np.array_equal(r.run.learner.q, ref.learner.q)

    doc["digest"]["learner.replay_buffer"] = "0" * 64
    (tmp_path / checkpoint.NAME).write_text(json.dumps(doc))
    with pytest.raises(checkpoint.CheckpointError, match="learner.replay_buffer"):
        checkpoint.resume(tmp_path)


def test_the_default_replays_for_the_rlga_and_not_for_ttd():
    """The measured default (docs/LEARNING.md, "Experience replay"): the RL-GA replays 6000 steps with λ 0.8,
    the TTD baseline does not (it learnt no better with it); ``replay.learners`` says who replays."""
    from rlga_ros.compare import _config_digest
    from rlga_ros.core.learning import build_run

    def run(algo, **sets):
        r = build_run(load_learning_config([], {"algo": algo, "convergence.budget_minutes": 2, **sets}), 5)
        r.run()
        return r

    rlga, rlga_explicit, rlga_off = (
        run("rlga"),
        run("rlga", **{"replay.buffer_steps": 6000, "replay.lam": 0.8}),
        run("rlga", **{"replay.learners": "ttd"}),
    )
    assert rlga.learner.replay_buffer is not None and rlga.learner.replay_buffer.bursts > 0
    assert np.array_equal(rlga.learner.q, rlga_explicit.learner.q) and rlga.run_id == rlga_explicit.run_id
    assert rlga_off.learner.replay_buffer is None and not np.array_equal(rlga.learner.q, rlga_off.learner.q)
    assert rlga_off.run_id == run("rlga", **{"replay.buffer_steps": 0}).run_id

    ttd, ttd_off, ttd_on = (
        run("ttd"),
        run("ttd", **{"replay.buffer_steps": 0}),
        run("ttd", **{"replay.learners": "both"}),
    )
    assert ttd.learner.replay_buffer is None and ttd.run_id == ttd_off.run_id
    assert np.array_equal(ttd.learner.q, ttd_off.learner.q)
    assert ttd_on.learner.replay_buffer is not None and not np.array_equal(ttd.learner.q, ttd_on.learner.q)
    assert _config_digest("ttd", [], {}) == _config_digest("ttd", [], {"replay.buffer_steps": 0})
    assert _config_digest("rlga", [], {}) != _config_digest("rlga", [], {"replay.buffer_steps": 0})
