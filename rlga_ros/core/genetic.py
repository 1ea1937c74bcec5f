"""Chromosomes and the Q-biased genetic operators of the RL-GA (paper II.C).

A chromosome π is one action per state. Mutation and replacement are biased by the Q-values:

- N1 = #{a_j : Q(s,a_j) ≥ Q(s,π(s))} counts the actions that look at least as good as π(s) (π(s) itself
  included, so N1 ≥ 1).
- The paper prints P_mutation = N1/(N − N1). Read literally it is > 1 for N1 > N/2 and undefined for
  N1 = N, so rule ``'paper'`` clamps it to [0, 1] (N1 = N → 1). It never reaches 0: even a greedy gene
  mutates with probability 1/(N−1). Rule ``'shifted'`` = (N1 − 1)/(N − 1) is the variant that is 0 for
  the best action and 1 for the worst; it keeps greedy genes fixed.
- The replacement action is drawn with Eq. 7, Ps(s,a_i) ∝ exp(Q(s,π(s)) / Q(s,a_i)), over the actions
  other than π(s) (a mutation must change the gene). With Q ≤ 0 the ratio is larger for better actions.
  Q-values are clamped to ≤ −1e-9 so the ratio is finite when some Q is 0, and the exponent is shifted
  by its maximum (a softmax) so it never overflows.
"""

from __future__ import annotations

import numpy as np

Q_CEILING = -1e-9


def n_better(q_row: np.ndarray, current: int) -> int:
    """N1: actions with Q(s,a) ≥ Q(s,π(s)), π(s) included."""
    return int(np.count_nonzero(q_row >= q_row[current]))


def mutation_probability(n1: np.ndarray | int, n_actions: int, rule: str = "paper") -> np.ndarray:
    """P_mutation from N1 (scalar or array) for the given rule (see module docstring)."""
    n1 = np.asarray(n1, dtype=np.float64)
    if rule == "paper":
        with np.errstate(divide="ignore", invalid="ignore"):
            p = np.where(n1 >= n_actions, 1.0, n1 / np.maximum(n_actions - n1, 1e-300))
        return np.clip(p, 0.0, 1.0)
    if rule == "shifted":
        return np.clip((n1 - 1.0) / (n_actions - 1.0), 0.0, 1.0)
    raise ValueError(f"unknown mutation rule {rule!r} (expected 'paper' or 'shifted')")


def replacement_probabilities(q_row: np.ndarray, current: int, exclude_current: bool = True) -> np.ndarray:
    """Eq. 7 over the actions of one state; the current action gets probability 0 when excluded."""
    q = np.minimum(np.asarray(q_row, dtype=np.float64), Q_CEILING)
    e = q[current] / q
    if exclude_current:
        e[current] = -np.inf
    e = e - e.max()
    w = np.exp(e)
    return w / w.sum()


def mutate(
    chrom: np.ndarray, q: np.ndarray, mutable: np.ndarray, rng: np.random.Generator, rule: str = "paper"
) -> np.ndarray:
    """Q-biased mutation of every mutable gene of ``chrom`` (vectorised over states); returns a copy."""
    n_states, n_actions = q.shape
    idx = np.arange(n_states)
    qc = q[idx, chrom]
    n1 = np.count_nonzero(q >= qc[:, None], axis=1)
    pm = mutation_probability(n1, n_actions, rule)
    hit = mutable & (rng.random(n_states) < pm)
    out = chrom.copy()
    if not hit.any():
        return out
    rows = np.minimum(q[hit], Q_CEILING)
    cur = chrom[hit]
    e = rows[np.arange(len(cur)), cur][:, None] / rows
    e[np.arange(len(cur)), cur] = -np.inf
    e -= e.max(axis=1, keepdims=True)
    w = np.exp(e)
    cdf = np.cumsum(w, axis=1)
    u = (1.0 - rng.random(len(cur))) * cdf[:, -1]  # in (0, total]: never picks a zero-weight action
    out[hit] = np.minimum((cdf < u[:, None]).sum(axis=1), n_actions - 1)
    return out


def crossover(a: np.ndarray, b: np.ndarray, mutable: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Uniform crossover on mutable genes; the rest come from ``a``."""
    take_b = mutable & (rng.random(len(a)) < 0.5)
    return np.where(take_b, b, a)


def q_crossover(
    a: np.ndarray, b: np.ndarray, q: np.ndarray, mutable: np.ndarray, rng: np.random.Generator
) -> np.ndarray:
    """Q-biased crossover (paper II.C: 'the way ... crossover work[s] depend[s] on the Q-values'): a mutable
    gene where the parents differ comes from ``b`` with probability w_b / (w_a + w_b), w(a) = exp(Q*/Q(s,a))
    (the Eq. 7 kernel against the state's best value Q*), so the parent whose action RL rates higher is
    likelier to pass it on; equal genes and non-mutable genes come from ``a``."""
    idx = np.arange(len(a))
    qq = np.minimum(q, Q_CEILING)
    best = qq.max(axis=1)
    wa = np.exp(best / qq[idx, a])
    wb = np.exp(best / qq[idx, b])
    take_b = mutable & (a != b) & (rng.random(len(a)) * (wa + wb) < wb)
    return np.where(take_b, b, a)


def q_score(population: np.ndarray, q: np.ndarray, mutable: np.ndarray) -> np.ndarray:
    """Σ over mutable states of Q(s, π(s)) per chromosome: how much RL agrees with its genes."""
    vals = q[np.arange(q.shape[0])[None, :], population]  # (chromosomes, states): Q(s, π(s))
    return (vals * mutable[None, :]).sum(axis=1)


def tournament(fitness: np.ndarray, size: int, rng: np.random.Generator, tiebreak: np.ndarray | None = None) -> int:
    """Index of the fittest of ``size`` chromosomes drawn uniformly. Ties: the higher ``tiebreak`` (Q-biased
    selection; fitness is a step count, so ties are common), else the earlier draw."""
    picks = rng.integers(0, len(fitness), size=size)
    if tiebreak is None:
        return int(picks[np.argmax(fitness[picks])])
    f = fitness[picks]
    top = picks[f == f.max()]
    return int(top[np.argmax(tiebreak[top])])


def population_size(closeness: float, lo: int, hi: int) -> int:
    """Far from a solution (closeness 0) → ``hi`` chromosomes; solved (1) → ``lo`` (paper: 3…20)."""
    closeness = float(np.clip(closeness, 0.0, 1.0))
    return int(round(hi - (hi - lo) * closeness))


def next_generation(
    population: np.ndarray,
    fitness: np.ndarray,
    q: np.ndarray,
    mutable: np.ndarray,
    size: int,
    rng: np.random.Generator,
    rule: str = "paper",
    tournament_size: int = 2,
    crossover_rate: float = 0.5,
    selection: str = "tournament",
    crossover_kind: str = "uniform",
) -> np.ndarray:
    """New population: the greedy policy first, the best evaluated chromosome second (elitism), then
    children by tournament selection, crossover and Q-biased mutation. Genes of states that are not
    mutable (locked as learnt, or filtered out by the steady vector) take the greedy action.
    ``selection='q_biased'`` breaks fitness ties by :func:`q_score`; ``crossover_kind='q_biased'`` uses
    :func:`q_crossover`."""
    greedy = np.argmax(q, axis=1)
    fixed = ~mutable
    children = [greedy]
    tiebreak = q_score(population, q, mutable) if selection == "q_biased" else None
    top = np.flatnonzero(fitness == fitness.max())
    best = population[int(top[np.argmax(tiebreak[top])]) if tiebreak is not None else int(np.argmax(fitness))]
    best = np.where(fixed, greedy, best)
    if size > 1 and not np.array_equal(best, greedy):
        children.append(best)
    while len(children) < size:
        i = tournament(fitness, tournament_size, rng, tiebreak)
        child = population[i]
        if rng.random() < crossover_rate and len(population) > 1:
            j = tournament(fitness, tournament_size, rng, tiebreak)
            child = (
                q_crossover(child, population[j], q, mutable, rng)
                if crossover_kind == "q_biased"
                else crossover(child, population[j], mutable, rng)
            )
        child = np.where(fixed, greedy, child)
        children.append(mutate(child, q, mutable, rng, rule))
    return np.stack(children[:size]).astype(np.int64)


def initial_population(
    q: np.ndarray, mutable: np.ndarray, size: int, rng: np.random.Generator, rule: str = "paper"
) -> np.ndarray:
    """The greedy policy plus Q-biased mutants of it; under rule 'shifted' greedy genes never mutate, so
    mutants start from a policy drawn per state with Eq. 7 around the greedy action instead."""
    greedy = np.argmax(q, axis=1)
    pop = [greedy]
    while len(pop) < size:
        base = greedy
        if rule == "shifted":
            base = mutate(greedy, q, mutable, rng, "paper")
        pop.append(mutate(base, q, mutable, rng, rule))
    return np.stack(pop).astype(np.int64)
