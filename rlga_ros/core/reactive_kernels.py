"""The hand-coded reactive wall follower (:mod:`.reactive`) in a compiled greedy rollout.

Why: ``rlga experiment table1`` judges it like a learnt policy on every seed (a certified check of 12
ten-minute runs, plus fresh runs); as a callable policy it ran on pymunk, ~50 s CPU of the table's ~100
with the compiled learning loop. Used only when asked (``ReactiveWallFollower.compiled_rollouts``, set
by the experiments for ``learning.backend: compiled``): its own noise stream, like the judge's rollouts.

The controller is :meth:`ReactiveWallFollower.angular_speed` and ``__call__`` with the same arithmetic
(its cosines and sines passed in from numpy); its state (the quantisation carry and the corner latch)
comes in and goes back out through ``ctl``, because the reference carries it from one run of a check to
the next.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .kernel_layout import F_LIN, I_LIMIT, I_N
from .kernels import _wall_reward, _wire, motion_step, sonar_at, sonar_scratch

# slots of the controller's parameter vector ``rp`` (ReactiveParams, then the action set's top speed)
(
    P_TARGET,
    P_K_DIST,
    P_MAX_APPROACH,
    P_K_HEADING,
    P_FRONT,
    P_FRONT_LEFT,
    P_FRONT_RIGHT,
    P_SPAN,
    P_CORNER_TARGET,
    P_CORNER_RADIUS,
    P_CLIP,
    P_MOUNT,
    P_SIDE,
    P_W_MAX,
) = range(14)
N_RP = 14


@njit(cache=True, no_cfunc_wrapper=True)
def angular_speed(ranges, rp, cs, sn, lin, ctl):
    """:meth:`ReactiveWallFollower.angular_speed` (``ctl[1]``: the corner latch, updated)."""
    clip, mount = rp[P_CLIP], rp[P_MOUNT]
    r = np.empty(16)
    for i in range(16):
        r[i] = min(ranges[i], clip)
    if rp[P_SIDE] < 0:
        m = r.copy()
        for i in range(16):
            r[i] = m[(16 - i) % 16]
    if min(r[15], r[0]) < rp[P_FRONT] or r[1] < rp[P_FRONT_LEFT] or r[14] < rp[P_FRONT_RIGHT]:
        return rp[P_W_MAX]
    corner = ctl[1] != 0.0
    if corner and r[13] < clip and r[14] < clip:
        corner = False
    elif r[13] >= clip and r[12] < clip:
        corner = True
    ctl[1] = 1.0 if corner else 0.0
    ma = rp[P_MAX_APPROACH]
    if not corner and r[11] < clip and r[13] < clip:
        d1, d2 = mount + r[11], mount + r[13]
        x1, y1, x2, y2 = d1 * cs[11], d1 * sn[11], d2 * cs[13], d2 * sn[13]
        span = math.hypot(x2 - x1, y2 - y1)
        if span >= rp[P_SPAN]:
            phi = math.atan2(y2 - y1, x2 - x1)
            d = abs(x1 * y2 - x2 * y1) / span - mount
            want = -max(-ma, min(ma, rp[P_K_DIST] * (d - rp[P_TARGET])))
            return rp[P_K_HEADING] * (want + phi)
    i = 9
    for k in range(10, 14):
        if r[k] < r[i]:
            i = k
    if r[i] >= clip:
        return -lin / rp[P_CORNER_RADIUS]
    rho, beta = r[i] + mount, (i - 16) * (2.0 * math.pi / 16)
    err = rho - mount - rp[P_CORNER_TARGET]
    want = -0.5 * math.pi + max(-ma, min(ma, rp[P_K_DIST] * err))
    return lin * math.sin(beta) / rho + rp[P_K_HEADING] * (beta - want)


@njit(cache=True, no_cfunc_wrapper=True)
def action(ranges, rp, cs, sn, speeds, lin, ctl):
    """``ReactiveWallFollower.__call__``: the wanted speed plus the carry, the nearest action, the new carry."""
    w = rp[P_SIDE] * angular_speed(ranges, rp, cs, sn, lin, ctl) + ctl[0]
    a, best = 0, abs(speeds[0] - w)
    for k in range(1, speeds.shape[0]):
        e = abs(speeds[k] - w)
        if e < best:
            a, best = k, e
    wm = rp[P_W_MAX]
    ctl[0] = max(-wm, min(wm, w - speeds[a]))
    return a


@njit(cache=True, no_cfunc_wrapper=True)
def rollout_reactive(
    rp, cs, sn, ctl, angular, seg, rays, fp, ip, close, side, x0, y0, th0, steps, seed, noise, end
):  # fmt: skip
    """:func:`.kernels.rollout` with the reactive controller choosing each action from the wired readings;
    returns (steps run, proper steps, failed, negatives), ``end`` gets the final pose."""
    if noise:
        np.random.seed(seed)
    n = ip[I_N]
    raw, r = np.empty(n), np.empty(n)
    st = np.zeros(6)
    st[0], st[1], st[2] = x0, y0, th0
    nrm, pen = np.zeros((8, 2)), np.zeros(8)
    scr = sonar_scratch(seg, ip)
    sonar_at(seg, rays, fp, ip, x0, y0, th0, noise, raw, scr)
    _wire(raw, r)
    lin, limit = fp[F_LIN], ip[I_LIMIT]
    run = negatives = 0
    for k in range(steps):
        a = action(r, rp, cs, sn, angular, lin, ctl)
        bump = motion_step(seg, fp, ip, st, nrm, pen, lin, angular[a])
        sonar_at(seg, rays, fp, ip, st[0], st[1], st[2], noise, raw, scr)
        _wire(raw, r)
        rew = _wall_reward(r, bump, close, side, fp)
        if rew < 0.0:
            negatives += 1
            run += 1
        else:
            run = 0
        if run >= limit:
            end[0], end[1], end[2] = st[0], st[1], st[2]
            return k + 1, k + 1 - limit, True, negatives
    end[0], end[1], end[2] = st[0], st[1], st[2]
    return steps, steps, False, negatives


def _refresh_cache() -> None:
    import sys

    from . import kernel_layout, kernels
    from .kernel_cache import refresh_cache

    refresh_cache(
        sys.modules[__name__],
        (
            kernels,
            kernel_layout,
        ),
    )


_refresh_cache()
