"""Cycle assembly (core, no ROS): one stamp per ring (the sim) and per-transducer stamps (real drivers)."""

from __future__ import annotations

import numpy as np
import pytest

from rlga_ros.core.cycles import CycleConfig, StampAssembler, WindowAssembler, make_assembler

MS = 1_000_000
P = 300 * MS


def ring(t0, drop=(), jitter=None, order=None, rng=None):
    """(stamp, index, value) of one driver ring: transducer i fires at t0 + 4 ms * i (± jitter)."""
    out = []
    for i in order if order is not None else range(16):
        if i in drop:
            continue
        j = int(rng.integers(-jitter, jitter + 1)) if jitter else 0
        out.append((t0 + 4 * MS * i + j, i, 1.0 + i + t0 * 1e-9))
    return out


def feed(asm, msgs):
    return [c for m in msgs if (c := asm.add_range(*m)) is not None]


def test_stamp_rule_as_before():
    a = StampAssembler(extras=("bumper",))
    for k in range(3):
        for i in range(16):
            assert a.add_range(k * P, i, 1.0) is None
        c = a.add(k * P, "bumper", False)
        assert c is not None and c.ns == k * P
    assert a.add_range(2 * P, 0, 1.0) is None and a.late == 1  # the lock-step republish
    assert (a.complete, a.dropped, a.resyncs) == (3, 0, 0)


def test_stamp_rule_resyncs_after_restart_and_future_stamp():
    warned = []
    a = StampAssembler(warn=warned.append)
    done = [a.add_range(ns, i, 1.0) for ns in (100 * P, 5000 * P, 101 * P) for i in range(16)]
    assert [c.ns for c in done if c] == [100 * P, 5000 * P, 101 * P]  # future cycle, then back: resync
    done = [a.add_range(ns, i, 1.0) for ns in (0, P) for i in range(16)]  # driver restart
    assert [c.ns for c in done if c] == [0, P]
    assert a.resyncs == 2 and "jumped back" in warned[0]


def test_window_rule_per_transducer_stamps_with_jitter_and_shuffle():
    rng = np.random.default_rng(0)
    a = WindowAssembler(P)
    cycles = []
    for k in range(50):
        order = rng.permutation(16)
        cycles += feed(a, ring(k * P, jitter=2 * MS, order=order, rng=rng))
    assert len(cycles) == 50 and a.dropped == 0
    c = cycles[7]
    assert np.allclose(c.ranges, 1.0 + np.arange(16) + 7 * P * 1e-9)
    assert c.ns - c.oldest_ns <= 64 * MS


def test_window_rule_missing_hold_and_last():
    hold, last = WindowAssembler(P, "hold"), WindowAssembler(P, "last")
    out = {}
    for a in (hold, last):
        msgs = ring(0) + ring(P, drop=(5,)) + ring(2 * P) + ring(3 * P)
        out[a.missing] = feed(a, msgs)
    assert [c.ns for c in out["hold"]] == [60 * MS, 2 * P + 60 * MS, 3 * P + 60 * MS] and hold.dropped == 1
    got = out["last"]
    assert len(got) == 4 and last.filled == 1 and got[1].filled == 1
    assert got[1].ranges[5] == pytest.approx(6.0)  # ring 0's reading of transducer 5
    # too old to fill: a transducer silent for longer than max_age drops the cycle
    a = WindowAssembler(P, "last", max_age_ns=P // 2)
    assert len(feed(a, ring(0) + ring(P, drop=(5,)) + ring(2 * P))) == 2 and a.dropped == 1


def test_window_rule_late_duplicate_and_driver_restart():
    warned = []
    a = WindowAssembler(P, warn=warned.append)
    assert len(feed(a, ring(10 * P))) == 1
    assert a.add_range(10 * P, 3, 9.0) is None and a.late == 1  # late (at/before the last cycle)
    a.add_range(11 * P, 0, 1.0)
    assert a.add_range(11 * P, 0, 1.0) is None and a.duplicates == 1
    assert len(feed(a, ring(0) + ring(P))) == 2 and a.resyncs == 1  # restart: stamps from 0 again
    assert "resynchronising" in warned[0]
    # one future-stamped ring, then the normal stream resumes
    assert [c.ns for c in feed(a, ring(1000 * P) + ring(2 * P) + ring(3 * P))] == [
        1000 * P + 60 * MS,
        2 * P + 60 * MS,
        3 * P + 60 * MS,
    ]


def test_window_rule_single_stamp_rings_as_the_sim():
    a = WindowAssembler(P)
    got = feed(a, [(k * P, i, 1.0) for k in range(5) for i in range(16)] + [(4 * P, 2, 1.0)])
    assert [c.ns for c in got] == [k * P for k in range(5)] and a.late == 1


def test_make_assembler():
    assert isinstance(make_assembler(CycleConfig(), 0.3, ("bumper",)), StampAssembler)
    w = make_assembler(CycleConfig(assembly="window", missing="last"), 0.3)
    assert w.window_ns == P and w.max_age_ns == int(1.5 * P)
    with pytest.raises(ValueError, match="window assembles sonar only"):
        make_assembler(CycleConfig(assembly="window"), 0.3, ("bumper",))


def test_window_rule_poll_closes_a_ring_whose_last_reading_was_dropped():
    a = WindowAssembler(P, "last", settle_s=0.15)
    assert len(feed(a, ring(0))) == 1
    got = [a.add_range(ns, i, v, now=1.0 + (ns - P) * 1e-9) for ns, i, v in ring(P, drop=(15,))]
    assert not any(got) and a.poll(1.1) is None  # 0.1 s after the first reading: still open
    c = a.poll(1.2)
    assert c is not None and c.filled == 1 and c.ranges[15] == pytest.approx(16.0)
    assert c.arrived == pytest.approx(1.0 + 56e-3)  # its newest reading, not the poll
    assert len(feed(a, ring(2 * P))) == 1 and a.dropped == 0


def test_stamp_rule_for_bags_keeps_older_incomplete_cycles():
    """A recorder may receive a cycle's odometry after the next cycle: reading a bag, both complete."""
    a = StampAssembler(extras=("odom",), max_pending=64, drop_older=False)
    done = [a.add_range(ns, i, 1.0) for ns in (0, P) for i in range(16)]
    done += [a.add(P, "odom", 1), a.add(0, "odom", 0)]
    assert [c.ns for c in done if c] == [P, 0] and a.dropped == 0
    live = StampAssembler(extras=("odom",))
    done = [live.add_range(ns, i, 1.0) for ns in (0, P) for i in range(16)]
    done += [live.add(P, "odom", 1), live.add(0, "odom", 0)]
    assert [c.ns for c in done if c] == [P] and live.dropped == 1 and live.late == 1


def test_watchdog_on_wall_time():
    from rlga_ros.core.execution import Watchdog

    w = Watchdog(0.315, 0.3)
    assert w.check(0.0) == "no complete sonar cycle yet" and w.check(0.1) is None and w.check(0.31)
    w.cycle(1.0)
    assert w.check(1.3) is None
    why = w.check(1.32)
    assert why.startswith("sonar data stale") and w.tripped_after == pytest.approx(0.32)
    assert w.check(1.4) is None and w.check(1.63) == why  # repeated every 0.3 s while holding
    w.cycle(2.0)
    assert w.check(2.1) is None and w.tripped_after is None


def test_check_policy():
    from rlga_ros.core.execution import check_policy

    q = np.zeros((4, 5))
    check_policy(np.array([0, 1, 4, 2]), q, 4, 5)
    with pytest.raises(ValueError, match=r"Q-table has shape \(4, 5\), expected \(4 states, 3 actions"):
        check_policy(np.array([0, 1, 2, 2]), q, 4, 3)
    with pytest.raises(ValueError, match="the policy has 3 states, the state encoder"):
        check_policy(np.array([0, 1, 2]), q, 4, 5)
    with pytest.raises(ValueError, match="policy uses action 5"):
        check_policy(np.array([0, 1, 5, 2]), q, 4, 5)


def test_window_rule_reading_delayed_past_settle():
    """Transducer 15 of ring 1 arrives after the settle time closed its ring: with a window of ring span +
    margin (executor_nomad.yaml: 0.15 s) the next ring gets its own reading again (self-healing)."""
    a = WindowAssembler(150 * MS, "last", max_age_ns=450 * MS, settle_s=0.1)
    out = feed(a, ring(0))
    msgs = ring(P)
    out += [c for ns, i, v in msgs[:15] if (c := a.add_range(ns, i, v, now=(ns - P) * 1e-9)) is not None]
    out += [a.poll(0.2)]  # ring 1 closed, 15 filled from ring 0
    out += [a.add_range(*msgs[15], now=0.25)]  # the delayed reading
    out += feed(a, ring(2 * P) + ring(3 * P))
    got = [c for c in out if c is not None]
    assert got[1].filled == 1
    assert got[-1].ns == 3 * P + 60 * MS and got[-1].filled == 0
    assert got[-1].ranges[15] == pytest.approx(16.0 + 3 * P * 1e-9)  # its own reading, not a ring old
    assert got[-2].ranges[15] == pytest.approx(16.0 + 2 * P * 1e-9)


def test_small_jump_back_is_recognised_by_a_run_of_late_readings():
    warned = []
    for a in (StampAssembler(extras=("bumper",), warn=warned.append), WindowAssembler(P, warn=warned.append)):

        def cycle(ns):
            out = [a.add_range(ns + (4 * MS * i if isinstance(a, WindowAssembler) else 0), i, 1.0) for i in range(16)]
            if a.extras:
                out.append(a.add(ns, "bumper", False))
            return [c for c in out if c]

        assert all(len(cycle(k * P)) == 1 for k in range(4))  # stamps up to 0.9 s
        got = [cycle(k * P + P // 2) for k in range(3)]  # restart: 0.15 s, 0.45 s, ... (< resync)
        assert a.resyncs == 1 and sum(map(len, got)) >= 1, (a.resyncs, got)
        if a.extras:  # a republished cycle is no jump
            for _ in range(4):
                cycle(5 * P)
            assert a.resyncs == 1 and a.complete == 4 + sum(map(len, got)) + 1
    assert len(warned) == 2 and "jumped back" in warned[0]


def test_stamp_rule_forgets_cycles_below_the_callers_floor_uncounted():
    """A listener that joined during the start-up cycle holds half of it: not a dropped cycle once forgotten."""
    a = StampAssembler(extras=("state",))
    for i in range(8):  # the second half of cycle 0 (joined late)
        a.add_range(0, 15 - i, 1.0)
    assert a.forget_through(0) == 1 and not a.pending
    assert a.add(0, "state", 3) is None  # late: ignored
    for i in range(16):
        a.add_range(P, i, 1.0)
    c = a.add(P, "state", 4)
    assert c is not None and c.ns == P
    assert (a.complete, a.dropped, a.late) == (1, 0, 1)
    b = StampAssembler(extras=("state",))  # without forgetting it is counted, as before
    for i in range(8):
        b.add_range(0, 15 - i, 1.0)
    for i in range(16):
        b.add_range(P, i, 1.0)
    assert b.add(P, "state", 4) is not None and b.dropped == 1


def _state(a):
    keys = ("complete", "dropped", "late", "duplicates", "resyncs", "filled", "_late_run", "last_ns")
    st = [getattr(a, k, None) for k in keys]
    if isinstance(a, StampAssembler):
        st.append(
            sorted(
                (ns, tuple(c.have), tuple(np.nan_to_num(c.ranges, nan=-9)), tuple(c.extras))
                for ns, c in a.pending.items()
            )
        )
    return st


def _cycles(cs):
    return [(c.ns, tuple(np.nan_to_num(c.ranges, nan=-9)), dict(c.extras), c.filled) for c in cs]


@pytest.mark.parametrize("kind", ["stamp", "stamp_bag", "stamp_small", "window"])
def test_add_ring_is_add_range_for_transducers_0_to_15(kind):
    """add_ring (one LaserScan) = 16 add_range calls in order: same cycles, same counters, same pending
    cycles, over random streams with republished, late, jumped-back, NaN, partial and extra-first rings."""
    rng = np.random.default_rng(7)
    for _trial in range(40):
        mk = {
            "stamp": lambda: StampAssembler(extras=("bumper", "odom")),
            "stamp_bag": lambda: StampAssembler(extras=("bumper",), drop_older=False, max_pending=3),
            "stamp_small": lambda: StampAssembler(resync_ns=2 * P),
            "window": lambda: WindowAssembler(window_ns=P, missing="last", max_age_ns=3 * P),
        }[kind]
        ring_a, single_a = mk(), mk()
        extras = getattr(ring_a, "extras", ())
        k = 5
        for _ in range(60):
            k = int(max(0, k + rng.choice([1, 1, 1, 0, -1, -2, -10, 20])))
            ns = k * P
            values = list(rng.uniform(0.15, 6.5, 16))
            if rng.random() < 0.1:
                values[int(rng.integers(16))] = float("nan")
            what = rng.random()
            if what < 0.15 and extras:  # an extra (or all) before the ring
                for key in extras[: int(rng.integers(1, len(extras) + 1))]:
                    assert _cycles([c for c in [ring_a.add(ns, key, 1)] if c]) == _cycles(
                        [c for c in [single_a.add(ns, key, 1)] if c]
                    )
            elif what < 0.25:  # a few single readings of this stamp first
                for i in rng.choice(16, int(rng.integers(1, 16)), replace=False):
                    assert _cycles([c for c in [ring_a.add_range(ns, int(i), 2.0, 0.0)] if c]) == _cycles(
                        [c for c in [single_a.add_range(ns, int(i), 2.0, 0.0)] if c]
                    )
            got = ring_a.add_ring(ns, values, 0.0)
            want = [c for i, v in enumerate(values) if (c := single_a.add_range(ns, i, v, 0.0)) is not None]
            assert _cycles(got) == _cycles(want)
            if extras and rng.random() < 0.8:
                for key in extras:
                    assert _cycles([c for c in [ring_a.add(ns, key, 0)] if c]) == _cycles(
                        [c for c in [single_a.add(ns, key, 0)] if c]
                    )
            assert _state(ring_a) == _state(single_a)
        assert ring_a.complete > 0


def test_window_rule_incomplete_future_ring_resyncs_and_does_not_freeze_last_values():
    """A future-stamped ring that loses a reading is closed by ``poll`` and dropped, yet its stamps are the
    newest seen: the next normal ring is a clock jump (warned, resynced), and ``missing: last`` fills from
    the normal stream afterwards, not from the frozen future readings (before the fix: no resync, and every
    later fill used the future ring's values, since no normal reading was newer than them)."""
    warned = []
    a = WindowAssembler(P, "last", warn=warned.append, settle_s=0.15)
    got = []

    def drive(t0, k, drop=()):  # ring k of the real stream at wall time k * 0.3 s, stamped t0
        for ns, i, v in ring(t0, drop=drop):
            got.append(a.add_range(ns, i, v, now=k * 0.3 + (ns - t0) * 1e-9))
        got.append(a.poll(k * 0.3 + 0.2))

    drive(10 * P, 10)
    drive(1000 * P, 11, drop=(4, 5))  # the future ring, incomplete: poll drops it (no fill that old)
    assert a.dropped == 1 and a.resyncs == 0
    for k in (12, 13):
        drive(k * P, k)
    drive(14 * P, 14, drop=(5,))
    done = [c for c in got if c is not None]
    assert a.resyncs == 1 and "jumped back" in warned[0], warned
    assert [c.ns for c in done] == [10 * P + 60 * MS, 12 * P + 60 * MS, 13 * P + 60 * MS, 14 * P + 60 * MS]
    assert done[-1].filled == 1 and done[-1].ranges[5] == pytest.approx(6.0 + 13 * P * 1e-9)
