"""Experience replay in the compiled learning loop (``replay.*`` with ``learning.backend: compiled``; kernels
``replay_*`` in core/learning_kernels.py, driver core/compiled_replay.py) against the reference
(core/replay.py, core/ttd.replay).

What must agree, and how (docs/LEARNING.md, "Experience replay"):
- the buffer: after the same steps and teleports, the kernel's segments, open segment and counters are the
  reference ReplayBuffer's (the same checkpoint digest), over random trajectories and bounds;
- a burst of given segments: Q equals ``ttd.replay`` of those segments, oldest first, to 1e-12;
- the draws (numba's generator, not the learner's): per-segment inclusion frequencies within 5 standard
  errors of ReplayBuffer.choose, and its fixed parts exactly (the prioritised share, as many failing
  segments as exist, no repeats within a part);
- whole noiseless runs, RL-GA (GA in Python) and TTD (ε = 0), with every segment replayed in each burst
  (so that no draw decides anything): the reference run step for step, stats and buffers included;
- a seeded compiled run with replay on is a function of (config, seed), the checks do not change it,
  and replay off (whatever the other replay keys) is the default run.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from rlga_ros.core import compiled as C

pytestmark = pytest.mark.skipif(not C.HAVE_NUMBA, reason="numba not installed")

from test_compiled_learning import QUIET, _cfg, _learn  # noqa: E402  (the compiled loop's tests' own helpers)

from rlga_ros.core import compiled_replay  # noqa: E402
from rlga_ros.core.config import ConfigError, ReplayParams, TTDParams  # noqa: E402
from rlga_ros.core.learning import build_run  # noqa: E402
from rlga_ros.core.replay import ReplayBuffer  # noqa: E402
from rlga_ros.core.ttd import replay as ttd_replay  # noqa: E402

ON = {
    "replay.learners": "both",
    "replay.buffer_steps": 400,
    "replay.segment_steps": 30,
    "replay.every_steps": 50,
    "replay.segments": 6,
}
#: every held segment replayed in every burst: the set replayed is fixed, whatever the generator draws
EVERY_SEGMENT = {**ON, "replay.segments": 100000, "replay.prioritise_failures": 0.0}


def _k():
    from rlga_ros.core import learning_kernels

    return learning_kernels


def _state(params: ReplayParams, ttd: TTDParams = TTDParams()):
    lp = np.array([ttd.beta, ttd.gamma, ttd.lam, 0.0])
    return compiled_replay.make_state(params, lp, ttd.m, _k().ttd_powers)


def test_the_kernel_buffer_holds_what_the_reference_buffer_holds():
    k = _k()
    rng = np.random.default_rng(8)
    checked = 0
    for _ in range(40):
        seg = int(rng.integers(1, 20))
        p = ReplayParams(buffer_steps=int(rng.integers(seg, 120)), segment_steps=seg)
        ref, rep = ReplayBuffer(p, TTDParams()), _state(p)
        for t in range(int(rng.integers(1, 400))):
            if rng.random() < 0.04:  # a teleport
                ref.close()
                k.replay_close(rep[0], rep[1])
            else:
                s, a, s2 = int(rng.integers(0, 9)), int(rng.integers(0, 5)), int(rng.integers(0, 9))
                r = -1.0 if rng.random() < 0.15 else 0.0
                ref.record(s, a, r, s2)
                k.replay_record(rep[0], rep[1], rep[2], rep[3], rep[4], s, a, r, s2, False)
            if rng.random() < 0.1 or t < 5:
                got = compiled_replay.to_buffer(rep, p, TTDParams())
                assert got.digest() == ref.digest()
                assert [x[5] for x in got.segments] == [x[5] for x in ref.segments]  # holds a negative
                assert got.steps == ref.steps <= p.buffer_steps
                checked += 1
    assert checked > 300


def _filled(params: ReplayParams, ttd: TTDParams, rng, steps: int = 600):
    """A reference buffer and the kernel's, fed the same random steps (teleports included)."""
    k = _k()
    ref, rep = ReplayBuffer(params, ttd), _state(params, ttd)
    for _ in range(steps):
        if rng.random() < 0.03:
            ref.close()
            k.replay_close(rep[0], rep[1])
            continue
        s, a, s2 = int(rng.integers(0, 6)), int(rng.integers(0, 5)), int(rng.integers(0, 6))
        r = -1.0 if rng.random() < 0.1 else 0.0
        ref.record(s, a, r, s2)
        k.replay_record(rep[0], rep[1], rep[2], rep[3], rep[4], s, a, r, s2, False)
    return ref, rep


def test_a_burst_of_given_segments_updates_q_as_ttd_replay():
    k = _k()
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(60):
        ttd = TTDParams(
            beta=float(rng.uniform(0.05, 1.0)), gamma=float(rng.uniform(0.5, 1.0)), m=int(rng.integers(1, 12))
        )
        p = ReplayParams(
            buffer_steps=int(rng.integers(40, 300)),
            segment_steps=int(rng.integers(1, 40)),
            segments=40,
            lam=float(rng.choice([0.0, 0.8, rng.uniform()])),
        )
        p = dataclasses.replace(p, buffer_steps=max(p.buffer_steps, p.segment_steps))
        ref, rep = _filled(p, ttd, rng)
        assert compiled_replay.to_buffer(rep, p, ttd).digest() == ref.digest() and len(ref) > 0
        n = len(ref)
        chosen = np.sort(rng.integers(0, n, int(rng.integers(1, min(n, 40) + 1))))  # repeats allowed
        q0 = rng.uniform(-1.0, 0.0, (6, 5))
        qa, qb = q0.copy(), q0.copy()
        rt = dataclasses.replace(ttd, lam=p.lam)
        for i in chosen:
            s, a, r, end, terminal, _ = ref.segments[int(i)]
            ttd_replay(qa, rt, s, a, r, end, terminal, times=1)
        rep[6][: len(chosen)] = chosen
        steps = k.replay_test_burst(qb, ttd.m, rep, len(chosen))
        assert steps == sum(len(ref.segments[int(i)][1]) for i in chosen)
        worst = max(worst, float(np.abs(qa - qb).max()))
    assert worst <= 1e-12, worst


def _features(draw, n_fail: int, n_seg: int, times: int) -> np.ndarray:
    """Per burst: picks among failing segments, among the others, distinct segments, and picks of the
    oldest and the newest segment of each kind."""
    rows = []
    for _ in range(times):
        out = draw()
        ends = (out.count(0), out.count(n_fail - 1), out.count(n_fail), out.count(n_seg - 1))
        rows.append((sum(i < n_fail for i in out), sum(i >= n_fail for i in out), len(set(out)), *ends))
    return np.array(rows, dtype=float)


@pytest.mark.parametrize("n_fail, share", [(20, 0.5), (3, 1.0), (0, 0.5), (20, 0.0), (20, 0.3)])
def test_the_kernel_draws_segments_as_the_reference_does(n_fail, share):
    """What numba's draws pick against ReplayBuffer.choose's (picks among failing and other segments,
    distinct segments, picks of the oldest and newest of each kind): means within 5 standard errors; the
    fixed parts exactly. (Checked to fail for a prioritised share one segment too large and for a draw
    that never picks the newest segment.)"""
    from rlga_ros.core.kernels import seed_noise

    k = _k()
    p = ReplayParams(buffer_steps=10000, segment_steps=10, segments=8, prioritise_failures=share)
    ref, rep = ReplayBuffer(p, TTDParams()), _state(p)
    n_seg = 100
    for j in range(n_seg):
        for t in range(10):
            r = -1.0 if j < n_fail and t == 9 else 0.0
            ref.record(j, 0, r, j)
            k.replay_record(rep[0], rep[1], rep[2], rep[3], rep[4], j, 0, r, j, False)
    assert compiled_replay.to_buffer(rep, p, TTDParams()).digest() == ref.digest()
    want_k = min(int(round(8 * share)), n_fail)
    seed_noise(11)

    def kernel():
        c = k.replay_choose(rep[0], rep[1], rep[5], rep[6])
        out = rep[6][:c].tolist()
        assert c == 8 and out == sorted(out)
        assert sum(i < n_fail for i in out) >= want_k  # the prioritised part comes from failing segments
        return out

    rng = np.random.default_rng(11)
    times = 4000
    a = _features(kernel, n_fail, n_seg, times)
    b = _features(lambda: sorted(ref.choose(rng)), n_fail, n_seg, times)
    se = np.sqrt((a.var(axis=0) + b.var(axis=0)) / times)
    diff = np.abs(a.mean(axis=0) - b.mean(axis=0))
    assert np.all((diff < 5 * se) | (diff == 0)), (a.mean(axis=0), b.mean(axis=0), se)
    if n_fail and want_k == n_fail:  # as many as exist: every failing segment in every burst
        assert a[:, 0].min() >= n_fail and b[:, 0].min() >= n_fail


def test_a_noiseless_rlga_run_with_replay_equals_the_reference_step_for_step(monkeypatch):
    """Every segment replayed in every burst: the reference's draws then decide nothing, so it may skip them
    (they would move the learner's generator, which the GA shares); the compiled GA runs in Python."""
    monkeypatch.setattr(ReplayBuffer, "choose", lambda self, rng: list(range(len(self.segments))))
    out = {}
    for b in ("reference", "compiled"):
        run = build_run(_cfg(b, steps=3000, **QUIET, **EVERY_SEGMENT), 3)
        if b == "compiled":
            run.session.ga = "python"
        out[b] = run, run.run()
    (ra, a), (rb, b) = out["reference"], out["compiled"]
    assert a.stats["generations"] > 5 and a.stats["extra"]["replay_bursts"] > 30
    assert bytes(ra.session.negative_flags) == bytes(rb.session.negative_flags)
    assert a.timeline == b.timeline and a.stats == b.stats
    assert np.array_equal(ra.learner.population, rb.learner.population)
    got, want = rb.session.replay_buffer(), ra.learner.replay_buffer
    assert got.digest() == want.digest() and len(want) > 20
    assert rb.learner.replay_buffer.digest() == want.digest()  # the learner's buffer object shows the kernel's
    assert np.abs(ra.learner.q - rb.learner.q).max() <= 1e-9
    # and replay mattered: without it the same run learns another table
    plain = build_run(_cfg("compiled", steps=3000, **QUIET), 3)
    plain.session.ga = "python"
    plain.run()
    assert np.abs(plain.learner.q - rb.learner.q).max() > 1e-3


def test_a_noiseless_ttd_run_with_replay_equals_the_reference_up_to_its_first_restart(monkeypatch):
    monkeypatch.setattr(ReplayBuffer, "choose", lambda self, rng: list(range(len(self.segments))))
    over = dict(QUIET, **EVERY_SEGMENT, **{"baseline.epsilon": 0.0})
    (ra, a), (rb, b) = (_learn(_cfg(x, algo="ttd", steps=250, **over), 1) for x in ("reference", "compiled"))
    assert bytes(ra.session.negative_flags) == bytes(rb.session.negative_flags)
    assert a.stats == b.stats and a.stats["extra"]["replay_bursts"] >= 4
    assert rb.session.replay_buffer().digest() == ra.learner.replay_buffer.digest()
    assert np.abs(ra.learner.q - rb.learner.q).max() <= 1e-12


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_a_compiled_run_with_replay_is_a_function_of_config_and_seed(algo):
    on = {**ON, "replay.lam": 0.8}
    (r1, a), (r2, b), (r3, _) = (
        _learn(_cfg("compiled", algo=algo, steps=1500, every=e, **on), 4) for e in (100, 100, 10**7)
    )
    assert a.stats["extra"]["replay_bursts"] == 1500 // 50 and a.stats["extra"]["replayed_segments"] > 100
    assert np.array_equal(r1.learner.q, r2.learner.q) and a.checks == b.checks and a.timeline == b.timeline
    assert r1.session.replay_buffer().digest() == r2.session.replay_buffer().digest()
    assert np.array_equal(r1.learner.q, r3.learner.q), "the checks' rollouts changed the replay draws"
    r4, _ = _learn(_cfg("compiled", algo=algo, steps=1500), 4)  # replay off
    assert not np.array_equal(r1.learner.q, r4.learner.q)
    assert r4.session.replay_buffer() is None and "replay_bursts" not in r4.learner.stats.extra


@pytest.mark.parametrize("algo", ["rlga", "ttd"])
def test_replay_off_in_the_compiled_loop_is_the_run_of_before(algo):
    """buffer_steps 0, whatever the other replay keys: the default compiled run (the kernel never draws)."""
    (ra, _), (rb, _) = (
        _learn(_cfg("compiled", algo=algo, steps=1200, **extra), 6)
        for extra in ({}, {"replay.buffer_steps": 0, "replay.segments": 3, "replay.lam": 0.0, "replay.every_steps": 7})
    )
    assert np.array_equal(ra.learner.q, rb.learner.q) and ra.run_id == rb.run_id


def test_the_compiled_loop_takes_replay_and_still_keeps_no_checkpoints(tmp_path, capsys):
    """Replay no longer refused; the compiled loop's other refusals stand with it on (it keeps no checkpoints,
    so its directory does not resume: rlga learn --resume refuses it)."""
    from rlga_ros.cli import main
    from rlga_ros.core.compiled_learning import refuse_unsupported

    for algo in ("rlga", "ttd"):
        refuse_unsupported(_cfg("compiled", algo=algo, **ON))
    sets = ["--set", "learning.backend=compiled", "--set", "replay.buffer_steps=600", "--set", "replay.learners=both"]
    out = tmp_path / "c"
    base = ["learn", "--budget-minutes", "2", "--no-plot", "--seed", "2", "--out", str(out), *sets]
    assert main([*base, "--checkpoint-every", "100"]) == 2
    assert "keeps no checkpoints" in capsys.readouterr().err
    assert main(base) == 3
    assert not (out / "checkpoint.json").exists()
    assert main(["learn", "--resume", str(out)]) == 2
    assert "learning.backend=compiled" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="replay.buffer_steps"):
        _cfg("compiled", **{"replay.buffer_steps": 10, "replay.segment_steps": 50})
