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

from . import learning_layout as L
from .config import ReplayParams, TTDParams
from .replay import ReplayBuffer


def make_state(params: ReplayParams, lp: np.ndarray, m: int, powers) -> tuple:
    """The kernels' ``rep`` tuple for ``params`` (a one-slot dummy of the same types when replay is off, so
    one compiled loop serves both); ``lp`` = the loop's float parameters, ``powers`` =
    :func:`.learning_kernels.ttd_powers`."""
    rb = np.zeros(L.N_RB, np.int64)
    on = params.buffer_steps > 0
    cap = params.buffer_steps + params.segment_steps if on else 1
    scap = params.buffer_steps + 1 if on else 1
    if on:
        rb[L.B_ON] = 1
        rb[L.B_BUFFER_STEPS], rb[L.B_SEGMENT_STEPS] = params.buffer_steps, params.segment_steps
        rb[L.B_EVERY], rb[L.B_SEGMENTS] = params.every_steps, params.segments
        rb[L.B_PRIORITISED] = int(round(params.segments * params.prioritise_failures))  # as ReplayBuffer.choose
    rb[L.B_CAP], rb[L.B_SEG_CAP], rb[L.B_OPEN_END] = cap, scap, -1
    lpr = np.array(lp, dtype=np.float64)
    lpr[L.L_LAM] = params.lam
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
        np.zeros(1),  # the reinforcement of a step interrupted by a burst (R_REPLAY)
    )


def _steps(rep, start: int, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    cap = int(rep[0][L.B_CAP])
    idx = (start + np.arange(n)) % cap
    return rep[2][idx].astype(np.int64), rep[3][idx].astype(np.int64), rep[4][idx].astype(np.float64)


def positions(rep) -> np.ndarray:
    """Segment ring indices of the closed segments, oldest first."""
    rb = rep[0]
    return (int(rb[L.B_FIRST]) + np.arange(int(rb[L.B_NSEG]))) % int(rb[L.B_SEG_CAP])


def to_buffer(rep, params: ReplayParams, ttd: TTDParams) -> ReplayBuffer | None:
    """The kernel's buffer as a :class:`~.replay.ReplayBuffer` (segments, open segment, counters); None when
    replay is off."""
    rb, segs = rep[0], rep[1]
    if not rb[L.B_ON]:
        return None
    buf = ReplayBuffer(params, ttd)
    for j in positions(rep):
        start, n, end, term, neg = (int(v) for v in segs[j, [L.SG_START, L.SG_LEN, L.SG_END, L.SG_TERM, L.SG_NEG]])
        s, a, r = _steps(rep, start, n)
        buf.segments.append((s, a, r, end, bool(term), bool(neg)))
    buf.steps = int(rb[L.B_STEPS])
    n = int(rb[L.B_OPEN_N])
    if n:
        s, a, r = _steps(rep, int(rb[L.B_OPEN_START]), n)
        buf._s, buf._a, buf._r = s.tolist(), a.tolist(), r.tolist()
        buf._end, buf._terminal = int(rb[L.B_OPEN_END]), bool(rb[L.B_OPEN_TERM])
    buf.since_burst = int(rb[L.B_SINCE])
    buf.bursts, buf.replayed, buf.replayed_steps = (
        int(rb[L.B_BURSTS]),
        int(rb[L.B_REPLAYED]),
        int(rb[L.B_REPLAYED_STEPS]),
    )
    return buf


def stats(rep) -> dict:
    """What :meth:`Learner.act` puts in ``stats.extra`` (only once a burst happened, as there)."""
    rb = rep[0]
    if not rb[L.B_ON] or not rb[L.B_BURSTS]:
        return {}
    return dict(
        replay_bursts=int(rb[L.B_BURSTS]),
        replayed_segments=int(rb[L.B_REPLAYED]),
        replayed_steps=int(rb[L.B_REPLAYED_STEPS]),
    )


__all__ = ["make_state", "positions", "stats", "to_buffer"]
