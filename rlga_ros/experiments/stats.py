"""Statistics of the experiments (pure functions): censored learning times, per-strategy summaries,
Mann–Whitney U, log-rank, the sphere radius of steady vectors, Table I's aggregate."""

from __future__ import annotations

import math
import statistics

import numpy as np

from .runs import STRATEGIES


def censored_times(rows: list[dict], budget: float) -> list[float]:
    """Learning times with the runs that did not converge right-censored at the budget."""
    return [float(r["minutes"]) if r["converged"] else float(budget) for r in rows]


def summarise_strategy(rows: list[dict], budget: float) -> dict:
    """n, converged, not converged, mean ± σ (sample, n−1) and median of the converged runs' learning times,
    the median over all runs with non-converged ones at the budget (None when that median is censored),
    and the re-judged robustness of the converged policies (as ``rlga seeds``)."""
    conv = [float(r["minutes"]) for r in rows if r["converged"]]
    allt = sorted(censored_times(rows, budget))
    n_cens = len(rows) - len(conv)
    med_all = statistics.median(allt) if allt else None
    if med_all is not None and n_cens and med_all >= budget:
        med_all = None
    return {
        "n": len(rows),
        "converged": len(conv),
        "not_converged": n_cens,
        "mean_min": statistics.fmean(conv) if conv else None,
        "sd_min": statistics.stdev(conv) if len(conv) > 1 else None,
        "median_min": statistics.median(conv) if conv else None,
        "median_censored_min": med_all,
        "rejudged_proper": sum(r["rejudged_proper"] for r in rows if r["converged"]),
        "rejudged": sum(r["rejudged"] for r in rows if r["converged"]),
        "seeds": [r["seed"] for r in rows],
    }


def _ranks(values: list[float]) -> list[float]:
    order = sorted(range(len(values)), key=lambda i: values[i])
    ranks = [0.0] * len(values)
    i = 0
    while i < len(order):
        j = i
        while j + 1 < len(order) and values[order[j + 1]] == values[order[i]]:
            j += 1
        for k in range(i, j + 1):
            ranks[order[k]] = (i + j) / 2 + 1
        i = j + 1
    return ranks


def mann_whitney(x: list[float], y: list[float]) -> dict:
    """Two-sided Mann–Whitney U (normal approximation with tie and continuity correction). Censored values
    enter as ties at the budget: every converged run is faster than every censored one, censored runs tie."""
    n1, n2 = len(x), len(y)
    if not n1 or not n2:
        return {"U": None, "z": None, "p": None}
    vals = list(x) + list(y)
    r = _ranks(vals)
    u1 = sum(r[:n1]) - n1 * (n1 + 1) / 2
    n = n1 + n2
    counts = {}
    for v in vals:
        counts[v] = counts.get(v, 0) + 1
    tie = sum(t**3 - t for t in counts.values())
    var = n1 * n2 / 12 * ((n + 1) - tie / (n * (n - 1))) if n > 1 else 0.0
    mu = n1 * n2 / 2
    if var <= 0:
        return {"U": u1, "z": 0.0, "p": 1.0}
    d = u1 - mu
    z = (abs(d) - 0.5) / math.sqrt(var) if abs(d) >= 0.5 else 0.0
    return {"U": u1, "z": math.copysign(z, d), "p": min(1.0, math.erfc(z / math.sqrt(2)))}


def log_rank(a: list[tuple[float, bool]], b: list[tuple[float, bool]]) -> dict:
    """Two-sample log-rank test on (time, event) pairs (event = converged; censored at the budget).
    χ² with 1 degree of freedom, p = erfc(√(χ²/2))."""
    times = sorted({t for t, e in a + b if e})
    o_e = var = 0.0
    for t in times:
        n1 = sum(1 for s, _ in a if s >= t)
        n2 = sum(1 for s, _ in b if s >= t)
        d1 = sum(1 for s, e in a if e and s == t)
        d = d1 + sum(1 for s, e in b if e and s == t)
        n = n1 + n2
        if n < 2:
            continue
        o_e += d1 - d * n1 / n
        var += d * (n1 / n) * (n2 / n) * (n - d) / (n - 1)
    if var <= 0:
        return {"chi2": 0.0, "p": 1.0}
    chi2 = o_e**2 / var
    return {"chi2": chi2, "p": math.erfc(math.sqrt(chi2 / 2))}


def sphere_radius(vectors) -> tuple[float, np.ndarray]:
    """Radius of the smallest sphere centred at the mean vector that contains all ``vectors``:
    max_i ‖χ_i − χ̄‖₂ (and χ̄)."""
    v = np.asarray(vectors, dtype=np.float64)
    mean = v.mean(axis=0)
    return float(np.max(np.linalg.norm(v - mean, axis=1))), mean


def aggregate_table1(rows: list[dict], budget: float) -> dict:
    labels = [k for k in STRATEGIES if any(r["label"] == k for r in rows)]
    by = {k: [r for r in rows if r["label"] == k] for k in labels}
    out = {"budget_minutes": budget, "strategies": {k: summarise_strategy(by[k], budget) for k in labels}, "tests": []}
    for i, a in enumerate(labels):
        for b in labels[i + 1 :]:
            mw = mann_whitney(censored_times(by[a], budget), censored_times(by[b], budget))
            lr = log_rank(
                [(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in by[a]],
                [(r["minutes"] if r["converged"] else budget, bool(r["converged"])) for r in by[b]],
            )
            out["tests"].append({"a": a, "b": b, "mann_whitney": mw, "log_rank": lr})
    return out
