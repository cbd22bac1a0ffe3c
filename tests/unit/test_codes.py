"""Histories as integer codes (psrverify.transfer.codes): the code operators give exactly the
children of the row operators (tested on their own in test_genetic.py) for the same uniforms,
the code evaluation the same numbers as the row one, and the search the same offsets."""

from __future__ import annotations

import numpy as np
import pytest

from psrverify.notation import parse_paper
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.transfer.codes import codes_fit, crossover_codes, decode_rows, encode_rows, mutate_codes
from psrverify.transfer.genetic import GeneticParams, search_offsets
from psrverify.transfer.offsets import OffsetGroup, OffsetProblem
from psrverify.transfer.operators import crossover, mutate, sample_histories
from psrverify.transfer.projection import validating_matrix

SENSORS = PocmanParams(sensors=("N", "W"))
TESTS = tuple(parse_paper(t) for t in ("(S2-1)", "(E1-1)", "(N0-1)(E1-1)", "(S2-1)(E1+10)"))


def _problem(maze: str, params: GeneticParams) -> OffsetProblem:
    pomdp = build_pomdp(Maze.parse(maze), SENSORS, name=maze)
    psr = build_psr(pomdp)
    return OffsetProblem.create(psr.to_float(), validating_matrix(pomdp, psr, TESTS), params)


@pytest.fixture(scope="module")
def group() -> OffsetGroup:
    """Two sources of ranks 4 and 8 (max lengths 4 and 6): padded ranks and unequal limits."""
    params = GeneticParams(max_length=6)
    return OffsetGroup.create((_problem("S.\n.P", params), _problem("S..\n.#.\n..P", params)))


def _histories(group: OffsetGroup, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    owners = rng.integers(group.size, size=n)
    steps, lengths = sample_histories(group, owners, rng)
    return owners, steps, lengths


def test_codes_round_trip_and_fit(group):
    _, steps, lengths = _histories(group, 500, 0)
    assert codes_fit(group) and set(lengths.tolist()) >= {0, 4, 6}
    codes = encode_rows(group, steps)
    np.testing.assert_array_equal(decode_rows(group, codes), steps)
    assert len(set(codes.tolist())) == len({tuple(r) for r in steps.tolist()})


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_code_operators_give_the_row_operators_children(group, seed):
    owners, x, lx = _histories(group, 3000, seed)
    _, y, ly = _histories(group, 3000, seed + 10)
    rng = np.random.default_rng(seed + 20)
    params = GeneticParams(crossover=0.7, mutation=0.8, indel=0.5, append=0.5, max_length=6)
    u = rng.random((2, 3000))
    rows = crossover(group, x, lx, y, ly, params, u)
    codes = crossover_codes(group, encode_rows(group, x), lx, encode_rows(group, y), ly, params, u)
    for r_steps, c_codes in ((rows[0], codes[0]), (rows[2], codes[2])):
        np.testing.assert_array_equal(decode_rows(group, c_codes), r_steps)
    np.testing.assert_array_equal(rows[1], codes[1])
    np.testing.assert_array_equal(rows[3], codes[3])
    limits = group.max_lengths[owners]
    u = rng.random((10, 3000))
    steps, lengths = rows[0].copy(), rows[1].copy()
    code, code_len = codes[0].copy(), codes[1].copy()
    mutate(group, steps, lengths, limits, params, u)
    mutate_codes(group, code, code_len, limits, params, u)
    np.testing.assert_array_equal(code_len, lengths)
    np.testing.assert_array_equal(decode_rows(group, code), steps)
    assert (lengths != rows[1]).any() and (steps != rows[0]).any()  # the mutations did something


def test_code_evaluation_is_the_row_evaluation(group):
    owners, steps, lengths = _histories(group, 2000, 4)
    chi = np.random.default_rng(5).random((2000, len(TESTS)))
    by_rows = group.evaluate(owners, steps, chi, "product", 1e-12)
    by_codes = group.evaluate_codes(owners, encode_rows(group, steps), lengths, chi, "product", 1e-12)
    for a, b in zip(by_rows, by_codes):
        np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("batch", [1, 7])
def test_the_search_finds_the_same_offsets_with_codes_and_rows(group, batch):
    params = GeneticParams(population=12, generations=6, max_length=6, mutation=0.5, append=0.3)
    chis = np.random.default_rng(6).random((batch, len(TESTS)))
    rows = search_offsets(group, chis, params, np.random.default_rng(7), codes=False)
    codes = search_offsets(group, chis, params, np.random.default_rng(7), codes=True)
    assert isinstance(rows, list) and isinstance(codes, list)
    for per_rows, per_codes in zip(rows, codes):
        for a, b in zip(per_rows, per_codes):
            assert (a.history, a.fitness, a.best_by_generation, a.mean_by_generation) == (
                b.history, b.fitness, b.best_by_generation, b.mean_by_generation
            )
            np.testing.assert_array_equal(a.prediction, b.prediction)
