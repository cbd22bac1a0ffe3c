"""The history-offset search (paper sec. 4.3.2): fitness variants, batched evaluation, the GA."""

from __future__ import annotations

from dataclasses import replace
from fractions import Fraction

import numpy as np
import pytest

from psrverify.errors import InvalidArgument
from psrverify.notation import parse_paper
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.transfer.exhaustive import exhaustive_offset
from psrverify.transfer.fitness import DOT_FLOOR, fitness_from_projections, history_fitness
from psrverify.transfer.genetic import FITNESS_VARIANTS, GeneticParams, search_offset, search_offsets
from psrverify.transfer.offsets import OffsetGroup, OffsetProblem, population_fitness
from psrverify.transfer.operators import crossover, mutate, random_histories
from psrverify.transfer.projection import validating_matrix

SENSORS = PocmanParams(sensors=("N", "W"))
TESTS = tuple(parse_paper(t) for t in ("(S2-1)", "(E1-1)", "(N0-1)(E1-1)", "(S2-1)(E1+10)"))


@pytest.fixture(scope="module")
def source():
    """A 4-cell source (rank 4); the target below has 8 cells (rank 8); both sense N, W."""
    pomdp = build_pomdp(Maze.parse("S.\n.P"), SENSORS, name="square")
    psr = build_psr(pomdp)
    return pomdp, psr, validating_matrix(pomdp, psr, TESTS)


@pytest.fixture(scope="module")
def target():
    pomdp = build_pomdp(Maze.parse("S..\n.#.\n..P"), SENSORS, name="ring")
    psr = build_psr(pomdp)
    return pomdp, psr, validating_matrix(pomdp, psr, TESTS)


def _problem(source, params: GeneticParams) -> OffsetProblem:
    _, psr, matrix = source
    return OffsetProblem.create(psr.to_float(), matrix, params)


def _target_chis(target, count: int, rng: np.random.Generator) -> list[np.ndarray]:
    """Target projections at the start and after random histories."""
    pomdp, psr, matrix = target
    fpsr = psr.to_float()
    from psrverify.pomdp import simulate

    out = [fpsr.initial @ matrix]
    while len(out) < count:
        steps = simulate(pomdp, int(rng.integers(1, 6)), rng).steps
        out.append(fpsr.prediction_after(steps) @ matrix)
    return out


# ------------------------------------------------------------------ params
def test_params_keep_the_paper_defaults_and_reject_bad_values():
    params = GeneticParams()
    assert (params.population, params.generations, params.max_length) == (50, 30, 10)
    assert (params.crossover, params.mutation, params.indel, params.rejection) == (0.8, 0.15, 0.5, 0.9)
    assert params.fitness == "product" and FITNESS_VARIANTS == ("paper", "product", "cosine", "distance")
    with pytest.raises(InvalidArgument, match="did you mean 'cosine'"):
        GeneticParams(fitness="cosin")
    with pytest.raises(InvalidArgument, match="mutation"):
        GeneticParams(mutation=1.5)
    with pytest.raises(InvalidArgument, match="population"):
        GeneticParams(population=1)


# ----------------------------------------------------------------- fitness
def test_fitness_variants_by_hand():
    probability = np.array([0.5, 0.25, 0.0, 0.5])
    chi_s = np.array([[0.2, 0.4], [0.0, 0.0], [0.3, 0.3], [1.0, 0.0]])
    chi_t = np.array([0.5, 1.0])
    product = fitness_from_projections(probability, chi_s, chi_t, "product")
    np.testing.assert_allclose(product[[0, 1, 3]], [0.5 * 0.5, 0.0, 0.5 * 0.5])
    paper = fitness_from_projections(probability, chi_s, chi_t, "paper")
    # Eq. (s1) literally: P / dot; a zero dot is floored at DOT_FLOOR.
    np.testing.assert_allclose(paper[[0, 1, 3]], [0.5 / 0.5, 0.25 / DOT_FLOOR, 0.5 / 0.5])
    cosine = fitness_from_projections(probability, chi_s, chi_t, "cosine")
    np.testing.assert_allclose(cosine[[0, 1, 3]], [0.5 * 1.0, 0.0, 0.5 * 0.5 / np.sqrt(1.25)])
    distance = fitness_from_projections(probability, chi_s, chi_t, "distance")
    # P / (1 + ||chi^S - chi^T||): (-0.3, -0.6), (-0.5, -1), (0.5, -1).
    np.testing.assert_allclose(
        distance[[0, 1, 3]],
        [0.5 / (1 + np.sqrt(0.45)), 0.25 / (1 + np.sqrt(1.25)), 0.5 / (1 + np.sqrt(1.25))],
    )
    same = fitness_from_projections(np.array([1.0]), chi_t[None, :], chi_t, "distance")
    assert same[0] == 1.0  # a certain history with equal projections
    for fit in (product, paper, cosine, distance):
        assert fit[2] == -np.inf  # impossible history
    with pytest.raises(InvalidArgument):
        fitness_from_projections(probability, chi_s, chi_t, "ratio")


def test_history_fitness_matches_exact_probability(source, target):
    pomdp, psr, matrix = source
    chi = target[1].to_float().initial @ target[2]
    history = pomdp.encode(parse_paper("(S2-1)(E1+10)(N0-1)"))
    fit, probability, prediction = history_fitness(psr.to_float(), matrix, chi, history, "product")
    exact = pomdp.history_probability(history)
    assert probability == pytest.approx(float(exact), rel=1e-12)
    exact_chi = [float(pomdp.probability(pomdp.encode(t), history)) for t in TESTS]
    assert fit == pytest.approx(float(exact) * float(np.dot(exact_chi, chi)), rel=1e-10)
    np.testing.assert_allclose(prediction, [float(x) for x in psr.prediction_after(history)], rtol=1e-10)
    impossible = pomdp.encode(parse_paper("(N0+10)"))  # the pellet is not north of the start
    assert pomdp.history_probability(impossible) == 0
    assert history_fitness(psr.to_float(), matrix, chi, impossible, "product")[0] == -np.inf


@pytest.mark.parametrize("variant", FITNESS_VARIANTS)
def test_batched_fitness_equals_one_at_a_time(source, target, variant):
    rng = np.random.default_rng(7)
    problem = _problem(source, GeneticParams())
    for chi in _target_chis(target, 4, rng):
        steps, lengths = random_histories(problem, 300, rng)
        # Random steps anywhere: many of these histories are impossible.
        noise = (rng.random(steps.shape) < 0.3) & (steps < problem.pad)
        steps = np.where(noise, rng.integers(problem.n_pairs, size=steps.shape), steps)
        fit, probability, prediction = population_fitness(problem, chi, steps, variant)
        reference = [
            history_fitness(problem.psr, problem.validating, chi, problem.decode(row, n), variant)
            for row, n in zip(steps, lengths)
        ]
        ref_fit = np.array([r[0] for r in reference])
        assert np.array_equal(np.isfinite(fit), np.isfinite(ref_fit))
        assert 0 < np.isfinite(fit).sum() < fit.shape[0]  # both kinds were tested
        ok = np.isfinite(fit)
        # Tight: float PSR arithmetic in two orders differs by ~1e-16 absolute (seen on
        # probabilities of ~1e-10, where that is a relative 1e-8).
        np.testing.assert_allclose(fit[ok], ref_fit[ok], rtol=1e-10, atol=1e-14)
        np.testing.assert_allclose(probability[ok], [r[1] for r, k in zip(reference, ok) if k], rtol=1e-10, atol=1e-15)
        np.testing.assert_allclose(prediction[ok], np.array([r[2] for r, k in zip(reference, ok) if k]), rtol=1e-9, atol=1e-12)


def test_group_of_sources_of_different_ranks_equals_each_alone(source, target):
    """Two sources (ranks 4 and 8, the first padded to 8) with a different target row per history."""
    rng = np.random.default_rng(3)
    params = GeneticParams()
    a = _problem(source, params)
    b = OffsetProblem.create(target[1].to_float(), target[2], params)
    group = OffsetGroup.create((a, b))
    assert (a.psr.rank, b.psr.rank) == (4, 8)
    assert group.initial.shape == (2, 8) and group.length == 8
    chis = np.array(_target_chis(target, 6, rng))
    rows, owners, targets, refs = [], [], [], []
    for g, problem in enumerate((a, b)):
        steps, lengths = random_histories(problem, 50, rng)
        padded = np.full((50, group.length), group.pad, dtype=np.int64)
        padded[:, : steps.shape[1]] = steps
        which = rng.integers(len(chis), size=50)
        rows.append(padded)
        owners.append(np.full(50, g))
        targets.append(chis[which])
        refs += [
            history_fitness(problem.psr, problem.validating, chis[w], problem.decode(row, n), "cosine")[0]
            for row, n, w in zip(steps, lengths, which)
        ]
    fit, _, _ = group.evaluate(np.concatenate(owners), np.concatenate(rows), np.concatenate(targets), "cosine", 1e-12)
    np.testing.assert_allclose(fit, refs, rtol=1e-10, atol=1e-14)


# ---------------------------------------------------------------- operators
def _as_list(row: np.ndarray, n: int) -> list[int]:
    return [int(x) for x in row[:n]]


def test_crossover_is_x_head_plus_y_tail(source):
    problem = _problem(source, GeneticParams())
    rng = np.random.default_rng(11)
    x, lx = random_histories(problem, 400, rng)
    y, ly = random_histories(problem, 400, rng)
    params = GeneticParams(crossover=1.0)
    u = rng.random((2, 400))
    c1, l1, c2, l2 = crossover(problem.group, x, lx, y, ly, params, u)
    lo, hi = np.minimum(lx, ly), np.maximum(lx, ly)
    cuts_seen = set()
    for i in range(400):
        if hi[i] == 0:
            assert l1[i] == l2[i] == 0
            continue
        xs, ys = _as_list(x[i], lx[i]), _as_list(y[i], ly[i])
        # Find the cut point that explains the children; it must lie in 1..max(len).
        explained = [
            c for c in range(1, hi[i] + 1)
            if _as_list(c1[i], l1[i]) == xs[:c] + ys[c:] and _as_list(c2[i], l2[i]) == ys[:c] + xs[c:]
        ]
        assert explained, (xs, ys, _as_list(c1[i], l1[i]), _as_list(c2[i], l2[i]))
        cuts_seen.add(min(explained) <= lo[i])
        assert np.all(c1[i, l1[i]:] == problem.pad) and np.all(c2[i, l2[i]:] == problem.pad)
    assert cuts_seen == {True, False}


def test_mutation_keeps_lengths_and_padding_in_bounds(source):
    problem = _problem(source, GeneticParams())
    group = problem.group
    rng = np.random.default_rng(5)
    steps, lengths = random_histories(problem, 2000, rng)
    before = steps.copy(), lengths.copy()
    limits = np.full(2000, problem.max_length)
    mutate(group, steps, lengths, limits, GeneticParams(mutation=1.0, append=0.0), rng.random((10, 2000)))
    assert np.all((0 <= lengths) & (lengths <= problem.max_length))
    for row, n in zip(steps, lengths):
        assert np.all(row[:n] < problem.pad) and np.all(row[n:] == problem.pad)
    assert ((steps != before[0]).any(axis=1) | (lengths != before[1])).all()  # every child mutated
    assert set((lengths - before[1]).tolist()) == {-1, 0, 1}  # delete, tweak, insert
    tweaked = lengths == before[1]
    assert ((steps[tweaked] != before[0][tweaked]).sum(axis=1) == 1).all()  # one step changed
    # Appending: every history shorter than the limit grows by one step, a copy of its last or random.
    grown, grown_len = steps.copy(), lengths.copy()
    mutate(group, grown, grown_len, limits, GeneticParams(mutation=0.0, append=1.0), rng.random((10, 2000)))
    np.testing.assert_array_equal(grown_len, np.minimum(lengths + 1, problem.max_length))
    added = np.flatnonzero((grown_len > lengths) & (lengths > 0))
    repeats = grown[added, lengths[added]] == grown[added, lengths[added] - 1]
    assert 0.4 < repeats.mean() < 0.7  # half copies of the last step (plus random coincidences)


# -------------------------------------------------------------- the search
def test_random_histories_are_possible_and_within_bounds(source):
    pomdp, _, _ = source
    problem = _problem(source, GeneticParams(max_length=3))
    steps, lengths = random_histories(problem, 200, np.random.default_rng(0))
    assert set(lengths.tolist()) == {0, 1, 2, 3}
    for row, n in zip(steps, lengths):
        assert pomdp.history_probability(problem.decode(row, n)) > 0


@pytest.mark.parametrize("variant", FITNESS_VARIANTS)
def test_search_finds_the_exhaustive_optimum(source, target, variant):
    params = GeneticParams(max_length=3, fitness=variant, population=40, generations=25)
    problem = _problem(source, params)
    rng = np.random.default_rng(2024)
    for chi in _target_chis(target, 3, rng):
        best = exhaustive_offset(problem, chi, length=3, variant=variant).best
        found = search_offset(problem, chi, params, rng)
        assert found.fitness == pytest.approx(best.fitness, rel=1e-12)


def test_search_returns_possible_offsets_within_bounds_and_keeps_the_best(source, target):
    pomdp, _, _ = source
    params = GeneticParams(population=20, generations=8)
    problem = _problem(source, params)
    rng = np.random.default_rng(1)
    for chi in _target_chis(target, 12, rng):
        offset = search_offset(problem, chi, params, rng)
        assert len(offset.history) <= min(problem.psr.rank, params.max_length) == 4
        assert pomdp.history_probability(offset.history) > 0  # checked on the exact POMDP
        assert offset.probability == pytest.approx(float(pomdp.history_probability(offset.history)), rel=1e-10)
        trace = np.array(offset.best_by_generation)
        assert len(trace) == params.generations + 1 and np.all(np.diff(trace) >= 0)  # elitism
        assert trace[-1] == offset.fitness
        again = history_fitness(problem.psr, problem.validating, chi, offset.history, params.fitness)
        assert again[0] == pytest.approx(offset.fitness, rel=1e-10)


def test_same_seed_same_offsets_and_batched_lanes_are_independent_searches(source, target):
    params = GeneticParams(population=16, generations=6)
    problem = _problem(source, params)
    chis = np.array(_target_chis(target, 5, np.random.default_rng(9)))
    first = search_offsets(problem.group, chis, params, np.random.default_rng(42))
    second = search_offsets(problem.group, chis, params, np.random.default_rng(42))
    assert [o[0].history for o in first] == [o[0].history for o in second]
    assert [o[0].fitness for o in first] == [o[0].fitness for o in second]
    for chi, (offset,) in zip(chis, first):
        # Each lane's offset is scored against its own target projection.
        ref = history_fitness(problem.psr, problem.validating, chi, offset.history, params.fitness)[0]
        assert offset.fitness == pytest.approx(ref, rel=1e-10)


def test_exhaustive_enumerates_every_possible_history(source, target):
    pomdp, _, _ = source
    problem = _problem(source, GeneticParams())
    chi = target[1].to_float().initial @ target[2]
    result = exhaustive_offset(problem, chi, length=2, variant="product")
    pairs = [(a, o) for a in range(pomdp.n_actions) for o in range(pomdp.n_observations)]
    possible = 1 + sum(pomdp.history_probability((p,)) > 0 for p in pairs)
    possible += sum(pomdp.history_probability((p, q)) > 0 for p in pairs for q in pairs)
    assert result.histories == possible
    scores = [
        history_fitness(problem.psr, problem.validating, chi, h, "product")[0]
        for h in [()] + [(p,) for p in pairs] + [(p, q) for p in pairs for q in pairs]
    ]
    assert result.best.fitness == pytest.approx(max(scores), rel=1e-12)


def test_empty_offset_is_optimal_when_the_target_is_the_source_at_its_start(source):
    """Cosine fitness is P(h) cos <= 1 with equality for the empty history."""
    pomdp, psr, matrix = source
    params = GeneticParams(fitness="cosine", population=20, generations=10)
    problem = OffsetProblem.create(psr.to_float(), matrix, params)
    chi = psr.to_float().initial @ matrix
    offset = search_offset(problem, chi, params, np.random.default_rng(0))
    assert offset.history == () and offset.fitness == pytest.approx(1.0)
    assert Fraction(1) == pomdp.history_probability(())
    product = replace(params, fitness="product")
    best = exhaustive_offset(problem, chi, length=4, variant="product").best
    assert search_offset(problem, chi, product, np.random.default_rng(0)).fitness == pytest.approx(best.fitness)


def test_rank_selection_draws_in_proportion_to_rank_and_skips_impossible():
    from psrverify.transfer.genetic import _select_by_rank

    fit = np.array([[0.3, -np.inf, 0.1, 0.7, 0.1], [-np.inf] * 5, [0.5, 0.2, 0.9, 0.4, 0.0]])
    n = 90_000
    grid = np.broadcast_to((np.arange(n) + 0.5) / n, (3, n))  # evenly spread uniforms
    drawn = _select_by_rank(fit, grid)
    counts = np.stack([np.bincount(row, minlength=5) for row in drawn]) / n
    # Ranks (worst = 1, ties by position): -inf 1, 0.1 2, 0.1 3, 0.3 4, 0.7 5; the impossible one weighs 0.
    np.testing.assert_allclose(counts[0], np.array([4, 0, 2, 5, 3]) / 14, atol=2 / n)
    np.testing.assert_allclose(counts[1], 0.2, atol=2 / n)  # all impossible: uniform
    np.testing.assert_allclose(counts[2], np.array([4, 2, 5, 3, 1]) / 15, atol=2 / n)
    # Uniforms at the very ends stay in range.
    edge = _select_by_rank(fit, np.array([[0.0, 1 - 1e-16]] * 3))
    assert edge.min() >= 0 and edge.max() < 5 and 1 not in edge[0]


@pytest.mark.parametrize("rejection", [0.0, 1.0])
def test_selection_and_rejection_move_the_population_the_right_way(source, target, rejection):
    """Without crossover, mutation, appending or fresh histories, the population changes only by
    rank-based selection and rejection: its mean fitness must rise, fastest with rejection = 1."""
    quiet = GeneticParams(
        population=40, generations=6, crossover=0.0, mutation=0.0, append=0.0, reinit=0.0
    )
    problem = _problem(source, quiet)
    rng = np.random.default_rng(8)
    chis = np.array(_target_chis(target, 40, rng))
    rise = {}
    for value in (0.5, rejection):
        params = replace(quiet, rejection=value)
        lanes = search_offsets(problem.group, chis, params, np.random.default_rng(3))
        rise[value] = np.mean([o[0].mean_by_generation[-1] - o[0].mean_by_generation[0] for o in lanes])
    assert rise[0.5] > 0  # selection alone (rejection a coin flip) favours the fitter
    if rejection == 1.0:
        assert rise[1.0] > rise[0.5]  # keeping the fitter of each pair helps more
    else:
        assert rise[0.0] < rise[0.5]  # keeping the less fit hurts
