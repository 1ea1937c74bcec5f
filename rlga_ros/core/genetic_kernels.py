"""The RL-GA's per-generation work compiled (numba): the mutable mask with the steady vector χ
(:mod:`.markov`), and the genetic operators of the default configuration (:mod:`.genetic`: rule
'paper' Q-biased mutation with Eq. 7, tournament selection, uniform crossover, elitism).

Why: in Python these cost ~1–3 ms a generation (χ's matrix set-up and solve, vectorised numpy on
20-chromosome populations), twice the compiled training steps between two generations. χ is now the
balanced chain's closed form (an O(n²) pass, no solve) whenever the trajectories are closed, as the
learner makes them; the LU solve remains for unbalanced chains. Random draws
come from numba's generator (the learning kernel's stream), so the operators agree with
:mod:`.genetic` in distribution, not draw for draw (test/test_compiled_learning.py); their deterministic
parts (N1, P_mutation, the Eq. 7 weights, elitism, the fixed genes) are the same arithmetic.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from .genetic import Q_CEILING
from .kernels import argmax_row


@njit(cache=True, no_cfunc_wrapper=True)
def _lu_solve(a, b):
    """x with a x = b by Gaussian elimination with partial pivoting (``a``, ``b`` overwritten); None-like
    failure as (False, x) when a pivot is exactly 0 (numpy raises LinAlgError there)."""
    n = a.shape[0]
    for k in range(n):
        p, big = k, abs(a[k, k])
        for i in range(k + 1, n):
            if abs(a[i, k]) > big:
                p, big = i, abs(a[i, k])
        if big == 0.0:
            return False, b
        if p != k:
            for j in range(n):
                a[k, j], a[p, j] = a[p, j], a[k, j]
            b[k], b[p] = b[p], b[k]
        inv = 1.0 / a[k, k]
        rowk = a[k, k + 1 :].copy()  # a copy: the update loop below then vectorises (no aliasing)
        for i in range(k + 1, n):
            f = a[i, k] * inv
            if f != 0.0:
                rowi = a[i, k + 1 :]
                for j in range(rowk.shape[0]):
                    rowi[j] -= f * rowk[j]
                b[i] -= f * b[k]
    for i in range(n - 1, -1, -1):
        acc = b[i]
        for j in range(i + 1, n):
            acc -= a[i, j] * b[j]
        b[i] = acc / a[i, i]
    return True, b


@njit(cache=True, no_cfunc_wrapper=True)
def active_states_balanced(counts, visits, starts, ends, threshold, relative, open_end, out):
    """The closed form of :func:`active_states` alone: True with ``out`` set when nothing was visited or
    the flow is balanced (always, with the learner's trajectories closed), False otherwise (then call
    :func:`active_states`). A kernel of its own so that the LU solve compiles only when a chain needs it
    (~1 s of first-call JIT, docs/PERFORMANCE.md "Session 17")."""
    n = counts.shape[0]
    # plain loops, summed in order as ndarray.sum does (array expressions and np.flatnonzero would each
    # compile their own ufunc loops: a second or so of first-call JIT for nothing)
    vsum, ssum, esum, k = 0.0, 0.0, 0.0, 0
    for i in range(n):
        out[i] = False
        vsum += visits[i]
        ssum += starts[i]
        esum += ends[i] + (1.0 if i == open_end else 0.0)
        if visits[i] > 0.0 or starts[i] > 0.0:
            k += 1
    if vsum == 0.0:
        return True
    floor = relative / max(k, 1) if relative > 0.0 else -np.inf
    if ssum > 0.0:
        # the closed form: D(s) = out-flow; balanced when every in-flow equals it (O(n²), no solve)
        d = np.zeros(n)
        inflow = np.zeros(n)
        for i in range(n):
            acc = 0.0
            for j in range(n):
                c = counts[i, j]
                acc += c
                inflow[j] += c
            d[i] = acc + ends[i] + (1.0 if i == open_end else 0.0)
        dmax, dsum = 1.0, 0.0
        for i in range(n):
            dmax = max(dmax, d[i])
            dsum += d[i]
        worst = 0.0
        for i in range(n):
            worst = max(worst, abs(inflow[i] + esum * (starts[i] / ssum) - d[i]))
        if worst <= 1e-9 * dmax:
            for i in range(n):
                chi = d[i] / dsum
                out[i] = chi > threshold and chi >= floor
            return True
    return False


@njit(cache=True, no_cfunc_wrapper=True)
def active_states(counts, visits, starts, ends, threshold, relative, open_end, out):
    """:meth:`TransitionModel.active_states` (``open_end`` < 0: none): χ = D/ΣD when the flow is balanced
    (:meth:`TransitionModel.balanced_flow`, :func:`active_states_balanced`), else by the linear solve of
    :meth:`TransitionModel.steady_vector_solve`.

    Returns True with ``out`` set, or False when the solve is not acceptable (singular, negative or not
    stationary: the reference then falls back to repeated squaring, which the driver calls in Python)."""
    if active_states_balanced(counts, visits, starts, ends, threshold, relative, open_end, out):
        return True
    n = counts.shape[0]
    ssum, k = 0.0, 0
    for i in range(n):
        ssum += starts[i]
        if visits[i] > 0.0 or starts[i] > 0.0:
            k += 1
    floor = relative / max(k, 1) if relative > 0.0 else -np.inf
    restart = np.empty(n)
    rsum = 0.0
    for i in range(n):
        if ssum > 0.0:
            restart[i] = starts[i]
        else:
            restart[i] = 1.0 if visits[i] > 0.0 else 0.0
        rsum += restart[i]
    if rsum == 0.0:
        for i in range(n):
            restart[i] = 1.0
        rsum = float(n)
    for i in range(n):
        restart[i] /= rsum
    idx = np.empty(k, np.int64)
    k = 0
    for i in range(n):
        if visits[i] > 0.0 or starts[i] > 0.0:
            idx[k] = i
            k += 1
    sub = np.empty((k, k))
    row = np.empty(n)
    for r in range(k):
        i = idx[r]
        e = ends[i] + (1.0 if i == open_end else 0.0)
        tot = 0.0
        for j in range(n):
            row[j] = counts[i, j] + e * restart[j]
            tot += row[j]
        for j in range(n):
            row[j] = restart[j] if tot == 0.0 else row[j] / tot
        rs = 0.0
        for c in range(k):
            sub[r, c] = row[idx[c]]
            rs += sub[r, c]
        if abs(rs - 1.0) > 1e-9 + 1e-5:  # np.allclose(rows, 1, atol=1e-9)
            return False
    a = np.empty((k, k))
    for r in range(k):
        for c in range(k):
            a[r, c] = sub[c, r] - (1.0 if r == c else 0.0)
    b = np.empty(k)
    for c in range(k):
        a[k - 1, c] = 1.0
        b[c] = 0.0
    b[k - 1] = 1.0
    ok, x = _lu_solve(a, b)
    if not ok:
        return False
    lo = np.inf
    for r in range(k):
        if not math.isfinite(x[r]):
            return False
        lo = min(lo, x[r])
    if lo <= -1e-9:
        return False
    for c in range(k):
        acc = 0.0
        for r in range(k):
            acc += x[r] * sub[r, c]
        if abs(acc - x[c]) > 1e-9 + 1e-5 * abs(x[c]):  # np.allclose(x @ sub, x, atol=1e-9)
            return False
    tot = 0.0
    for r in range(k):
        x[r] = max(x[r], 0.0)
        tot += x[r]
    for r in range(k):
        chi = x[r] / tot
        out[idx[r]] = chi > threshold and chi >= floor
    return True


@njit(cache=True, no_cfunc_wrapper=True)
def mutable_mask(locked, focus, active, last_k, markov_filter, out):
    """:meth:`RLGALearner.mutable_mask` from the masks (``active``: χ's, when ``markov_filter``)."""
    n = locked.shape[0]
    any_f = False
    for s in range(n):
        out[s] = not locked[s]
        any_f = any_f or (out[s] and focus[s])
    if last_k and any_f:
        for s in range(n):
            out[s] = out[s] and focus[s]
    if markov_filter:
        any_a = False
        for s in range(n):
            any_a = any_a or (out[s] and active[s])
        if any_a or not last_k:
            for s in range(n):
                out[s] = out[s] and active[s]


@njit(cache=True, no_cfunc_wrapper=True)
def mutation_probability(n1, n_actions):
    """Rule 'paper': N1/(N − N1) clamped to [0, 1], 1 when N1 = N."""
    if n1 >= n_actions:
        return 1.0
    return min(max(n1 / (n_actions - n1), 0.0), 1.0)


@njit(cache=True, no_cfunc_wrapper=True)
def replacement_weights(q, s, cur, w):
    """Eq. 7 over the actions of state ``s`` other than ``cur`` (``w`` unnormalised, w[cur] = 0)."""
    na = q.shape[1]
    qc = min(q[s, cur], Q_CEILING)
    top = -np.inf
    for a in range(na):
        if a != cur:
            top = max(top, qc / min(q[s, a], Q_CEILING))
    for a in range(na):
        w[a] = 0.0 if a == cur else math.exp(qc / min(q[s, a], Q_CEILING) - top)


@njit(cache=True, no_cfunc_wrapper=True)
def mutate(chrom, q, mutable, out):
    """:func:`genetic.mutate` (rule 'paper') of ``chrom`` into ``out``."""
    ns, na = q.shape
    w = np.empty(na)
    for s in range(ns):
        cur = chrom[s]
        out[s] = cur
        if not mutable[s]:
            continue
        qc = q[s, cur]
        n1 = np.int64(0)  # not a literal 0: typing would compile mutation_probability for Literal[int](0) too
        for a in range(na):
            if q[s, a] >= qc:
                n1 += 1
        if np.random.random() >= mutation_probability(n1, na):
            continue
        replacement_weights(q, s, cur, w)
        tot = 0.0  # w.sum() in order (an array method compiles a kernel of its own)
        for a in range(na):
            tot += w[a]
        u = (1.0 - np.random.random()) * tot  # in (0, total]: never a zero-weight action
        acc, pick = 0.0, 0
        for a in range(na):
            acc += w[a]
            if acc < u:
                pick = a + 1
        out[s] = min(pick, na - 1)


@njit(cache=True, no_cfunc_wrapper=True)
def tournament(fitness, n, size):
    """:func:`genetic.tournament` without a tie-break: the fittest of ``size`` uniform draws (the earlier
    draw on ties)."""
    best_i = np.random.randint(0, n)
    for _ in range(size - 1):
        i = np.random.randint(0, n)
        if fitness[i] > fitness[best_i]:
            best_i = i
    return best_i


@njit(cache=True, no_cfunc_wrapper=True)
def next_generation(pop, n_eval, fitness, q, mutable, size, tournament_size, crossover_rate):
    """:func:`genetic.next_generation` (selection 'tournament', crossover 'uniform', rule 'paper') of the
    first ``n_eval`` chromosomes: the greedy policy, the best (elitism, unless it is the greedy policy),
    then children by tournament, uniform crossover on mutable genes and Q-biased mutation."""
    ns = q.shape[0]
    out = np.empty((size, ns), np.int64)
    greedy = np.empty(ns, np.int64)
    for s in range(ns):
        greedy[s] = argmax_row(q, s)
    for s in range(ns):
        out[0, s] = greedy[s]
    n = 1
    b = 0
    for i in range(1, n_eval):
        if fitness[i] > fitness[b]:
            b = i
    same = True
    best = np.empty(ns, np.int64)
    for s in range(ns):
        best[s] = pop[b, s] if mutable[s] else greedy[s]
        same = same and best[s] == greedy[s]
    if size > 1 and not same:
        for s in range(ns):
            out[1, s] = best[s]
        n = 2
    child = np.empty(ns, np.int64)
    while n < size:
        i = tournament(fitness, n_eval, tournament_size)
        for s in range(ns):
            child[s] = pop[i, s]
        if np.random.random() < crossover_rate and n_eval > 1:
            j = tournament(fitness, n_eval, tournament_size)
            for s in range(ns):
                if mutable[s] and np.random.random() < 0.5:
                    child[s] = pop[j, s]
        for s in range(ns):
            if not mutable[s]:
                child[s] = greedy[s]
        mutate(child, q, mutable, out[n])
        n += 1
    return out


@njit(cache=True, no_cfunc_wrapper=True)
def initial_population(q, mutable, size):
    """:func:`genetic.initial_population` (rule 'paper'): the greedy policy plus Q-biased mutants of it."""
    ns = q.shape[0]
    out = np.empty((size, ns), np.int64)
    for s in range(ns):
        out[0, s] = argmax_row(q, s)
    for n in range(1, size):
        mutate(out[0], q, mutable, out[n])
    return out


@njit(cache=True, no_cfunc_wrapper=True)
def seed(s):
    """Seed numba's generator (tests of the operators' distributions)."""
    np.random.seed(s)
