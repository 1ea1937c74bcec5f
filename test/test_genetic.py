"""Q-biased operators: N1, both mutation rules, Eq. 7, population sizing, generations."""

import numpy as np
import pytest

from rlga_ros.core import genetic as g


def test_n1_counts_actions_at_least_as_good_including_itself():
    q = np.array([-0.1, -0.5, -0.3, -0.5, -0.9])
    assert g.n_better(q, 0) == 1
    assert g.n_better(q, 2) == 2
    assert g.n_better(q, 1) == 4  # ties count as "at least as good"
    assert g.n_better(q, 4) == 5


def test_mutation_probability_rules():
    n = 5
    assert g.mutation_probability(1, n, "paper") == pytest.approx(1 / 4)
    assert g.mutation_probability(2, n, "paper") == pytest.approx(2 / 3)
    assert g.mutation_probability(3, n, "paper") == pytest.approx(1.0)  # 3/2 clamped
    assert g.mutation_probability(5, n, "paper") == pytest.approx(1.0)  # N1 = N: division by zero → 1
    assert g.mutation_probability(1, n, "shifted") == 0.0
    assert g.mutation_probability(3, n, "shifted") == pytest.approx(0.5)
    assert g.mutation_probability(5, n, "shifted") == 1.0
    with pytest.raises(ValueError, match="unknown mutation rule"):
        g.mutation_probability(1, n, "nope")


def test_eq7_probabilities_sum_to_one_and_order_by_q():
    q = np.array([-0.1, -0.5, -0.3, -2.0, -0.9])
    p = g.replacement_probabilities(q, 1)
    assert p.sum() == pytest.approx(1.0) and p[1] == 0.0
    assert p[0] > p[2] > p[4] > p[3] > 0
    # literal Eq. 7 over the other actions
    others = [0, 2, 3, 4]
    e = np.exp(q[1] / q[others])
    np.testing.assert_allclose(p[others], e / e.sum())
    pin = g.replacement_probabilities(q, 1, exclude_current=False)
    assert pin.sum() == pytest.approx(1.0) and pin[1] > 0


def test_eq7_is_safe_when_q_is_zero_or_huge_ratio():
    p = g.replacement_probabilities(np.array([0.0, -1.0, 0.0, -50.0]), 1)
    assert np.isfinite(p).all() and p.sum() == pytest.approx(1.0)
    assert p[0] == pytest.approx(0.5) and p[2] == pytest.approx(0.5)
    p = g.replacement_probabilities(np.array([0.0, 0.0, 0.0]), 0)
    assert np.isfinite(p).all() and p.sum() == pytest.approx(1.0) and p[0] == 0


def test_mutate_respects_mask_changes_genes_and_follows_eq7_frequencies():
    rng = np.random.default_rng(0)
    q = np.tile(np.array([-0.1, -0.5, -0.3, -2.0, -0.9]), (20000, 1))
    chrom = np.full(20000, 4)  # the worst-but-one: N1 = 4 → P = 4/1 → 1
    mutable = np.ones(20000, bool)
    mutable[:100] = False
    out = g.mutate(chrom, q, mutable, rng, "paper")
    assert (out[:100] == 4).all()
    assert (out[100:] != 4).all()
    freq = np.bincount(out[100:], minlength=5) / len(out[100:])
    np.testing.assert_allclose(freq, g.replacement_probabilities(q[0], 4), atol=0.02)


def test_mutation_rate_of_greedy_genes():
    rng = np.random.default_rng(1)
    q = np.tile(np.array([-0.1, -0.5, -0.3, -2.0, -0.9]), (20000, 1))
    chrom = np.zeros(20000, dtype=np.int64)
    mut = np.ones(20000, bool)
    assert (g.mutate(chrom, q, mut, rng, "paper") != 0).mean() == pytest.approx(0.25, abs=0.02)
    assert (g.mutate(chrom, q, mut, rng, "shifted") != 0).mean() == 0.0


def test_population_size_between_bounds():
    assert g.population_size(0.0, 3, 20) == 20
    assert g.population_size(1.0, 3, 20) == 3
    assert 3 < g.population_size(0.5, 3, 20) < 20
    assert g.population_size(7.0, 3, 20) == 3


def test_next_generation_keeps_greedy_and_best_and_fixes_locked_genes():
    rng = np.random.default_rng(2)
    q = rng.uniform(-1, 0, (50, 5))
    greedy = q.argmax(1)
    pop = rng.integers(0, 5, (6, 50))
    fit = np.array([1.0, 5.0, 2.0, 0.0, 3.0, 4.0])
    mutable = np.ones(50, bool)
    mutable[:10] = False
    new = g.next_generation(pop, fit, q, mutable, 8, rng)
    assert new.shape == (8, 50)
    np.testing.assert_array_equal(new[0], greedy)
    np.testing.assert_array_equal(new[1][10:], pop[1][10:])
    assert (new[:, :10] == greedy[:10]).all()


def test_initial_population_shifted_rule_still_explores():
    rng = np.random.default_rng(3)
    q = rng.uniform(-1, 0, (50, 5))
    pop = g.initial_population(q, np.ones(50, bool), 10, rng, "shifted")
    assert (pop[1:] != pop[0]).any(axis=1).all()


def test_q_biased_crossover_prefers_the_parent_action_q_rates_higher():
    from rlga_ros.core.genetic import crossover, q_crossover

    # state 0: action 1 is much better than action 0; state 1: parents agree; state 2 not mutable
    q = np.array([[-5.0, -0.1, -3.0], [-1.0, -1.0, -1.0], [-5.0, -0.1, -3.0]])
    a, b = np.array([0, 2, 0]), np.array([1, 2, 1])
    mutable = np.array([True, True, False])
    rng = np.random.default_rng(0)
    kids = np.array([q_crossover(a, b, q, mutable, rng) for _ in range(4000)])
    assert (kids[:, 1] == 2).all() and (kids[:, 2] == 0).all()  # equal genes / fixed genes untouched
    wa, wb = np.exp(-0.1 / -5.0), np.exp(-0.1 / -0.1)
    assert np.mean(kids[:, 0] == 1) == pytest.approx(wb / (wa + wb), abs=0.03)
    # the uniform operator ignores Q: about one half
    uni = np.array([crossover(a, b, mutable, rng) for _ in range(4000)])
    assert np.mean(uni[:, 0] == 1) == pytest.approx(0.5, abs=0.03)


def test_q_biased_selection_breaks_fitness_ties_by_q():
    from rlga_ros.core.genetic import q_score, tournament

    q = np.array([[-1.0, -0.1], [-1.0, -0.1]])
    pop = np.array([[0, 0], [1, 1], [0, 1]])
    mutable = np.ones(2, dtype=bool)
    score = q_score(pop, q, mutable)
    np.testing.assert_allclose(score, [-2.0, -0.2, -1.1])
    fitness = np.array([5.0, 5.0, 5.0])  # all tied: Q decides
    rng = np.random.default_rng(1)
    picks = [tournament(fitness, 3, rng, score) for _ in range(300)]
    plain = [tournament(fitness, 3, np.random.default_rng(k)) for k in range(300)]
    # with a tie-break the Q-best chromosome among the drawn ones wins: index 1 whenever it is drawn
    assert np.mean(np.array(picks) == 1) > 0.6
    assert np.mean(np.array(plain) == 1) < 0.5
    # fitness still comes first
    assert tournament(np.array([9.0, 1.0, 1.0]), 3, np.random.default_rng(2), score) in (0, 1, 2)
    f = np.array([9.0, 1.0, 1.0])
    for k in range(50):
        i = tournament(f, 3, np.random.default_rng(k), score)
        drawn = np.random.default_rng(k).integers(0, 3, size=3)
        assert i == (0 if 0 in drawn else int(drawn[np.argmax(score[drawn])]))
