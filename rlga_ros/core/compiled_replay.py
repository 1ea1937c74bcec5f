"""Experience replay in the compiled learning loop: the driver's side of the buffer kernels (``replay_*`` in
:mod:`.learning_kernels`; layout ``B_*``/``SG_*`` in :mod:`.learning_layout`).

The kernels keep the reference's buffer (:class:`.replay.ReplayBuffer`) in flat rings: the same segments
(cut at ``segment_steps`` and at every teleport, dropped oldest first beyond ``buffer_steps``), the same
bursts every ``every_steps`` robot steps, the same update (:func:`.ttd.replay` with λ = ``replay.lam``,
chosen segments oldest first). Only the draws of which segments a burst replays differ: numba's generator
(the loop's own stream, as the compiled GA draws) instead of the learner's numpy generator, with the same
distribution. :func:`to_buffer` turns the kernel's state back into a :class:`~.replay.ReplayBuffer`, so the
tests compare the two buffers (and their checkpoint digests) directly.

No numba import here (the driver imports this module whether or not replay is on).
"""

from __future__ import annotations

import numpy as np

from .config import ReplayParams, TTDParams
from .learning_layout import (
    B_BUFFER_STEPS,
    B_BURSTS,
    B_CAP,
    B_EVERY,
    B_FIRST,
    B_NSEG,
    B_ON,
    B_OPEN_END,
    B_OPEN_N,
    B_OPEN_START,
    B_OPEN_TERM,
    B_PRIORITISED,
    B_REPLAYED,
    B_REPLAYED_STEPS,
    B_SEG_CAP,
    B_SEGMENT_STEPS,
    B_SEGMENTS,
    B_SINCE,
    B_STEPS,
    L_LAM,
    N_RB,
    SG_END,
    SG_LEN,
    SG_NEG,
    SG_START,
    SG_TERM,
)
from .replay import ReplayBuffer


def make_state(params: ReplayParams, lp: np.ndarray, m: int, powers) -> tuple:
    """The kernels' ``rep`` tuple for ``params`` (a one-slot dummy of the same types when replay is off, so
    one compiled loop serves both); ``lp`` = the loop's float parameters, ``powers`` =
    :func:`.learning_kernels.ttd_powers`."""
    rb = np.zeros(N_RB, np.int64)
    on = params.buffer_steps > 0
    cap = params.buffer_steps + params.segment_steps if on else 1
    scap = params.buffer_steps + 1 if on else 1
    if on:
        rb[B_ON] = 1
        rb[B_BUFFER_STEPS], rb[B_SEGMENT_STEPS] = params.buffer_steps, params.segment_steps
        rb[B_EVERY], rb[B_SEGMENTS] = params.every_steps, params.segments
        rb[B_PRIORITISED] = int(round(params.segments * params.prioritise_failures))  # as ReplayBuffer.choose
    rb[B_CAP], rb[B_SEG_CAP], rb[B_OPEN_END] = cap, scap, -1
    lpr = np.array(lp, dtype=np.float64)
    lpr[L_LAM] = params.lam
    out = max(1, min(params.segments, 2 * scap)) if on else 1  # a burst replays ≤ segments, ≤ 2 per held one
    return (
        rb,
        np.zeros((scap, 5), np.int64),
        np.zeros(cap, np.int64),
        np.zeros(cap, np.int64),
        np.zeros(cap),
        np.zeros(scap, np.int64),
        np.zeros(out, np.int64),
        lpr,
        powers(lpr, m),
        np.zeros(m, np.int64),
        np.zeros(m, np.int64),
        np.zeros(m),
        np.zeros(2, np.int64),
    )


def _steps(rep, start: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cap = int(rep[0][B_CAP])
    idx = (start + np.arange(n)) % cap
    return rep[2][idx].astype(np.int64), rep[3][idx].astype(np.int64), rep[4][idx].astype(np.float64)


def positions(rep) -> np.ndarray:
    """Segment ring indices of the closed segments, oldest first."""
    rb = rep[0]
    return (int(rb[B_FIRST]) + np.arange(int(rb[B_NSEG]))) % int(rb[B_SEG_CAP])


def to_buffer(rep, params: ReplayParams, ttd: TTDParams) -> ReplayBuffer | None:
    """The kernel's buffer as a :class:`~.replay.ReplayBuffer` (segments, open segment, counters); None when
    replay is off."""
    rb, segs = rep[0], rep[1]
    if not rb[B_ON]:
        return None
    buf = ReplayBuffer(params, ttd)
    for j in positions(rep):
        start, n, end, term, neg = (int(v) for v in segs[j, [SG_START, SG_LEN, SG_END, SG_TERM, SG_NEG]])
        s, a, r = _steps(rep, start, n)
        buf.segments.append((s, a, r, end, bool(term), bool(neg)))
    buf.steps = int(rb[B_STEPS])
    n = int(rb[B_OPEN_N])
    if n:
        s, a, r = _steps(rep, int(rb[B_OPEN_START]), n)
        buf._s, buf._a, buf._r = s.tolist(), a.tolist(), r.tolist()
        buf._end, buf._terminal = int(rb[B_OPEN_END]), bool(rb[B_OPEN_TERM])
    buf.since_burst = int(rb[B_SINCE])
    buf.bursts, buf.replayed, buf.replayed_steps = int(rb[B_BURSTS]), int(rb[B_REPLAYED]), int(rb[B_REPLAYED_STEPS])
    return buf


def stats(rep) -> dict:
    """What :meth:`Learner.act` puts in ``stats.extra`` (only once a burst happened, as there)."""
    rb = rep[0]
    if not rb[B_ON] or not rb[B_BURSTS]:
        return {}
    return dict(
        replay_bursts=int(rb[B_BURSTS]), replayed_segments=int(rb[B_REPLAYED]), replayed_steps=int(rb[B_REPLAYED_STEPS])
    )


__all__ = ["make_state", "positions", "stats", "to_buffer"]
