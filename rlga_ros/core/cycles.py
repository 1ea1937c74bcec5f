"""Ring cycles from sonar readings: one place, no ROS, used by the encoder, executor, learner and offline reader.

Why two rules. The simulator stamps the 16 Range messages of a ring cycle with **one** stamp, so a cycle
is exactly one ``header.stamp`` (:class:`StampAssembler`; bit-for-bit what the graph has always done,
the learner's lock-step protocol relies on it). A real sonar driver stamps each transducer when it
fires (sensor_msgs/Range: "the time the ranger returned the distance reading"), e.g. 4 ms apart, so no
two readings share a stamp; there a cycle is **the newest reading of each transducer within a window**
(:class:`WindowAssembler`, default window = one control period).

Window rule, per reading ``(stamp, transducer i, value)`` in arrival order:

- the readings not yet used in a cycle are the *open* cycle; a reading at or before the last emitted
  cycle's stamp is *late* (it only refreshes the transducer's last value) and one of a transducer that
  is already open with a newer stamp is a *duplicate*;
- the open cycle is emitted as soon as all 16 transducers are open and span at most the window: its
  stamp is the newest reading's (when the ring was complete);
- it is *closed* early when a transducer that is already open fires again (the next ring began) or a
  reading would stretch it beyond the window. A closed cycle is dropped (``missing: hold``) or, with
  ``missing: last``, its missing transducers are filled with their last reading if that is at most
  ``max_age`` older than the cycle (counted in ``filled``); otherwise dropped;
- it is also closed by :meth:`WindowAssembler.poll` once its first reading arrived more than ``settle``
  ago by the caller's clock (wall time in the nodes; default half a window): a ring whose last
  transducer was dropped is then used at once, not only when the next ring begins.

Jitter and out-of-order delivery within a ring do not matter (a set, not a sequence); a dropped message
costs one cycle (``hold``) or nothing (``last``).

Clock jumps (both rules). A stamp more than ``resync`` behind the newest completed cycle is not a late
message but a clock that went back (driver or sim restart): the assembler warns, forgets its state and
starts over from that reading (``resyncs``); for the window rule "newest" is the newest reading seen,
also of a cycle that was dropped. A future-stamped cycle is therefore followed by a resync at the next
normal reading, never by a silent stop, even when it was incomplete. A smaller jump back is recognised
by two cycles' worth of readings in a row that are all older than the newest cycle (a republished cycle, with the newest
stamp itself, does not count). Both are large against the usual lateness (1 s vs. a few ms, and two
whole cycles vs. a stray reading), so runs without jumps behave exactly as without the rule.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from .fields import param

N_SONARS = 16

__all__ = ["N_SONARS", "Cycle", "CycleConfig", "StampAssembler", "WindowAssembler", "make_assembler"]


@dataclass(frozen=True)
class CycleConfig:
    """How readings become ring cycles (node parameters ``cycle.*``; docs/TOPICS.md, "Cycle assembly")."""

    assembly: str = param(
        "stamp",
        "stamp: a cycle is one header.stamp (the simulator); window: the newest "
        "reading of each transducer within `window_s` (real drivers stamp each "
        "transducer when it fires)",
        choices=("stamp", "window"),
    )
    window_s: float = param(
        0.0, "window: the longest span of one cycle's stamps [s]; 0 = one control period", 0.0, 3600.0
    )
    missing: str = param(
        "hold",
        "window: a transducer missing when a cycle closes: hold (drop the cycle) or "
        "last (use its last reading if not older than `max_age_s`)",
        choices=("hold", "last"),
    )
    max_age_s: float = param(0.0, "missing: last: oldest reading that may fill a gap [s]; 0 = 1.5 windows", 0.0, 3600.0)
    settle_s: float = param(
        0.0,
        "window: close an incomplete cycle this long (wall) after its first reading arrived [s]; 0 = half a window",
        0.0,
        3600.0,
    )
    resync_s: float = param(
        1.0,
        "a stamp this far behind the newest cycle is a clock jump (driver restart): warn and start over [s]",
        0.0,
        3600.0,
        lo_open=True,
    )


class Cycle:
    """One assembled ring cycle: 16 ranges (NaN where a reading was NaN), its stamp, extras by key."""

    __slots__ = ("ns", "ranges", "have", "n_have", "extras", "filled", "oldest_ns", "arrived")

    def __init__(self, ns: int):
        self.ns = ns
        self.ranges = np.full(N_SONARS, np.nan)
        self.have = np.zeros(N_SONARS, dtype=bool)
        self.n_have = 0  # == have.sum(), kept by StampAssembler (a count is cheaper than have.all())
        self.extras: dict[str, Any] = {}
        self.filled = 0  # transducers filled with their last reading (missing: last)
        self.oldest_ns = ns  # oldest reading used
        self.arrived: float | None = None  # caller's clock when its newest reading arrived (window rule)


class _Counts:
    complete = dropped = late = duplicates = resyncs = filled = 0
    _late_run = 0  # readings in a row older than the newest cycle
    _late_limit = 2 * N_SONARS

    def _warn(self, text: str) -> None:
        if self.warn is not None:
            self.warn(text)

    def _late_jump(self, ns: int, newest: int) -> bool:
        """Count one reading older than ``newest``; True when there were two cycles' worth in a row."""
        if ns < newest:
            self._late_run += 1
        return self._late_run >= self._late_limit


class StampAssembler(_Counts):
    """A cycle is one stamp: complete when all 16 ranges and every ``extras`` key of that stamp arrived.

    When a cycle completes, older incomplete ones are dropped (counted in ``dropped``); messages for a
    stamp at or before the newest completed one are late (``late``) and ignored, unless they are more
    than ``resync_ns`` behind it (a clock jump: state forgotten, ``resyncs``). ``drop_older=False``
    (reading a bag, whose topics a recorder may have received a cycle apart) keeps older incomplete
    cycles pending until they complete or ``max_pending`` pushes them out.
    """

    def __init__(
        self,
        extras: Iterable[str] = (),
        max_pending: int = 16,
        resync_ns: int = 1_000_000_000,
        warn: Callable[[str], None] | None = None,
        drop_older: bool = True,
    ):
        self.extras = tuple(extras)
        self._late_limit = 2 * (N_SONARS + len(self.extras))
        self.drop_older = drop_older
        self.max_pending = max_pending
        self.resync_ns = int(resync_ns)
        self.warn = warn
        self.pending: dict[int, Cycle] = {}
        self.last_ns = -1

    def _resync(self, ns: int) -> None:
        self.resyncs += 1
        self._late_run = 0
        self._warn(
            f"sonar stamps jumped back {(self.last_ns - ns) * 1e-9:.3f} s (from {self.last_ns * 1e-9:.3f} "
            f"to {ns * 1e-9:.3f} s: driver restart or clock jump): resynchronising"
        )
        self.dropped += len(self.pending)
        self.pending.clear()
        self.last_ns = -1

    def _get(self, ns: int) -> Cycle | None:
        c = self.pending.get(ns)
        if c is not None:
            self._late_run = 0
            return c
        if ns <= self.last_ns:
            if self.last_ns - ns <= self.resync_ns and not self._late_jump(ns, self.last_ns):
                self.late += 1
                return None
            self._resync(ns)
        self._late_run = 0
        if len(self.pending) >= self.max_pending:
            del self.pending[min(self.pending)]
            self.dropped += 1
        c = self.pending[ns] = Cycle(ns)
        return c

    def poll(self, now: float) -> Cycle | None:
        """Nothing to do: a stamp's cycle is complete or not (the window rule's time-out)."""
        return None

    def forget_through(self, ns: int) -> int:
        """The caller will never use a cycle stamped ``<= ns``: forget the incomplete ones, uncounted.

        Why: ``dropped`` counts cycles that were *needed* and arrived incomplete. A learner that starts
        listening while the simulator publishes its start-up cycle may hold part of it; that cycle is
        below its floor, so losing its other half is no loss and must not read as one. Later messages of
        such stamps count as ``late``. Returns how many pending cycles were forgotten.
        """
        gone = [k for k in self.pending if k <= ns]
        for k in gone:
            del self.pending[k]
        self.last_ns = max(self.last_ns, int(ns))
        return len(gone)

    def add_range(self, ns: int, index: int, value: float, now: float | None = None) -> Cycle | None:
        c = self._get(ns)
        if c is None:
            return None
        if c.have[index]:
            self.duplicates += 1
        else:
            c.n_have += 1
        c.have[index] = True
        c.ranges[index] = value
        return self._check(c)

    def add_ring(self, ns: int, values, now: float | None = None) -> list[Cycle]:
        """The 16 readings of one stamp (a ring LaserScan) at once: exactly what :meth:`add_range` for
        transducers 0..15 in order would do, and the cycles those calls would return.

        Why: one call instead of 16 per cycle (the graph's lock-step rate). The fast path is a cycle
        with no reading yet (a new stamp, or one that has only extras); anything else (late, a clock
        jump, readings already there) goes reading by reading."""
        c = self.pending.get(ns)
        if (c is None and ns <= self.last_ns) or (c is not None and c.have.any()):
            return _one_by_one(self, ns, values, now)
        c = self._get(ns)
        c.have[:] = True
        c.n_have = N_SONARS
        c.ranges[:] = values
        c = self._check(c)
        return [] if c is None else [c]

    def add(self, ns: int, key: str, value: Any) -> Cycle | None:
        c = self._get(ns)
        if c is None:
            return None
        if key in c.extras:
            self.duplicates += 1
        c.extras[key] = value
        return self._check(c)

    def _check(self, c: Cycle) -> Cycle | None:
        if c.n_have < N_SONARS or len(c.extras) < len(self.extras):
            return None
        del self.pending[c.ns]
        for ns in [k for k in self.pending if (k < c.ns and self.drop_older) or k - c.ns > self.resync_ns]:
            del self.pending[ns]  # older incomplete ones, and far-future garbage
            self.dropped += 1
        self.last_ns = max(self.last_ns, c.ns)
        self.complete += 1
        return c


class WindowAssembler(_Counts):
    """A cycle is the newest reading of each transducer within ``window_ns`` (module docstring)."""

    extras: tuple = ()

    def __init__(
        self,
        window_ns: int,
        missing: str = "hold",
        max_age_ns: int | None = None,
        resync_ns: int = 1_000_000_000,
        warn: Callable[[str], None] | None = None,
        settle_s: float | None = None,
    ):
        if missing not in ("hold", "last"):
            raise ValueError(f"missing: must be hold or last, got {missing!r}")
        self.window_ns = int(window_ns)
        self.missing = missing
        self.max_age_ns = int(1.5 * window_ns if max_age_ns is None else max_age_ns)
        self.resync_ns = int(resync_ns)
        self.warn = warn
        self.settle_s = 0.5 * window_ns * 1e-9 if settle_s is None else float(settle_s)
        self.opened_at: float | None = None  # caller's clock when the open cycle got its first reading
        self._reset()

    def _reset(self) -> None:
        self.open = np.zeros(N_SONARS, dtype=bool)
        self.open_ns = np.zeros(N_SONARS, dtype=np.int64)
        self.open_val = np.full(N_SONARS, np.nan)
        self.open_at = np.full(N_SONARS, np.nan)  # arrival (caller's clock) of open readings
        self.last_ns_of = np.full(N_SONARS, -1, dtype=np.int64)  # newest reading per transducer
        self.last_val = np.full(N_SONARS, np.nan)
        self.last_ns = -1  # stamp of the last emitted cycle

    @property
    def pending(self) -> dict:
        """Open (not yet emitted) readings by stamp, for status lines (the stamp rule's ``pending``)."""
        return {int(ns): None for ns in self.open_ns[self.open]}

    def _resync(self, ns: int, ref: int) -> None:
        self.resyncs += 1
        self._late_run = 0
        self._warn(
            f"sonar stamps jumped back {(ref - ns) * 1e-9:.3f} s (from {ref * 1e-9:.3f} to {ns * 1e-9:.3f} s: "
            f"driver restart or clock jump): resynchronising"
        )
        if self.open.any():
            self.dropped += 1
        self._reset()

    def _remember(self, ns: int, index: int, value: float) -> None:
        if ns > self.last_ns_of[index]:
            self.last_ns_of[index], self.last_val[index] = ns, value

    def poll(self, now: float) -> Cycle | None:
        """Close the open cycle (fill or drop) if its first reading arrived more than ``settle_s`` before
        ``now`` (the clock passed as ``now`` to :meth:`add_range`)."""
        if self.opened_at is None or not self.open.any() or now - self.opened_at <= self.settle_s:
            return None
        return self._close()

    def add_range(self, ns: int, index: int, value: float, now: float | None = None) -> Cycle | None:
        ns = int(ns)
        # the newest reading seen, used or not: a dropped future-stamped ring must still count as the
        # clock's present, or its readings would shadow every later one in the last values
        newest = max(self.last_ns, int(self.last_ns_of.max()))
        if newest - ns > self.resync_ns or (ns <= self.last_ns and self._late_jump(ns, self.last_ns)):
            self._resync(ns, max(newest, self.last_ns))
        if ns <= self.last_ns:
            self.late += 1
            self._remember(ns, index, value)
            return None
        self._late_run = 0
        out = None
        if self.open.any():
            lo, hi = int(self.open_ns[self.open].min()), int(self.open_ns[self.open].max())
            if self.open[index] and ns <= self.open_ns[index]:
                self.duplicates += 1  # an older or repeated reading of an open transducer
                return None
            if hi - ns > self.window_ns:  # too old for the open cycle
                self.late += 1
                self._remember(ns, index, value)
                return None
            if self.open[index] or ns - lo > self.window_ns:
                out = self._close()  # the next ring began / the window is full
                if ns <= self.last_ns:
                    self.late += 1
                    self._remember(ns, index, value)
                    return out
        if not self.open.any():
            self.opened_at = now
        self.open[index] = True
        self.open_ns[index], self.open_val[index] = ns, value
        self.open_at[index] = np.nan if now is None else now
        self._remember(ns, index, value)
        if self.open.all():
            return self._emit(0)
        return out

    def _close(self) -> Cycle | None:
        """The open cycle is incomplete: fill it (missing: last, within max_age) or drop it."""
        ns = int(self.open_ns[self.open].max())
        miss = ~self.open
        if self.missing == "last":
            ok = miss & (self.last_ns_of >= 0) & (ns - self.last_ns_of <= self.max_age_ns)
            if (ok == miss).all():
                self.open_ns[miss], self.open_val[miss] = self.last_ns_of[miss], self.last_val[miss]
                self.filled += int(miss.sum())
                return self._emit(int(miss.sum()))
        self.dropped += 1
        self.open[:] = False
        return None

    def _emit(self, filled: int) -> Cycle:
        cyc = Cycle(int(self.open_ns.max()))
        cyc.ranges[:] = self.open_val
        cyc.have[:] = True
        cyc.n_have = N_SONARS
        cyc.filled = filled
        cyc.oldest_ns = int(self.open_ns.min())
        at = self.open_at[self.open]
        cyc.arrived = None if np.isnan(at).all() else float(np.nanmax(at))
        self.last_ns = cyc.ns
        self.open[:] = False
        self.complete += 1
        return cyc

    def add_ring(self, ns: int, values, now: float | None = None) -> list[Cycle]:
        """The 16 readings of one stamp, as :meth:`add_range` for transducers 0..15 in order."""
        return _one_by_one(self, ns, values, now)

    def add(self, ns: int, key: str, value: Any) -> Cycle | None:
        raise ValueError("the window rule assembles sonar only (bumper and odometry: their newest value)")


def _one_by_one(assembler, ns: int, values, now: float | None) -> list[Cycle]:
    out = []
    for i, v in enumerate(values):
        c = assembler.add_range(ns, i, v, now)
        if c is not None:
            out.append(c)
    return out


def make_assembler(
    cfg: CycleConfig,
    control_period: float,
    extras: Iterable[str] = (),
    warn: Callable[[str], None] | None = None,
    bag: bool = False,
):
    """The assembler ``cfg`` asks for; ``extras`` (keys completed by stamp) only with ``assembly: stamp``;
    ``bag``: reading a recording (older incomplete cycles stay pending, see :class:`StampAssembler`)."""
    resync = int(round(cfg.resync_s * 1e9))
    if cfg.assembly == "stamp":
        if bag:
            return StampAssembler(extras, max_pending=64, resync_ns=resync, warn=warn, drop_older=False)
        return StampAssembler(extras, resync_ns=resync, warn=warn)
    extras = tuple(extras)
    if extras:
        raise ValueError(
            f"cycle.assembly: window assembles sonar only; {', '.join(extras)} cannot be part of "
            f"the cycle by stamp (use their newest value)"
        )
    window = cfg.window_s or control_period
    max_age = cfg.max_age_s or 1.5 * window
    return WindowAssembler(
        int(round(window * 1e9)), cfg.missing, int(round(max_age * 1e9)), resync, warn, cfg.settle_s or 0.5 * window
    )
