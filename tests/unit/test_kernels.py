"""The compiled genetic search (psrverify.transfer.kernels): for the same Generator it finds
exactly the offsets, fitness, traces and prediction vectors of the numpy codes path
(PSRVERIFY_NO_NUMBA=1), on random problems and on SET-2's sources; its sorts are numpy's."""

from __future__ import annotations

import numpy as np
import pytest

from psrverify.notation import parse_paper
from psrverify.pocman import Maze, PocmanParams, build_pomdp
from psrverify.psr.build import build_psr
from psrverify.transfer import kernels
from psrverify.transfer.fitness import fitness_from_projections, ordered_dot
from psrverify.transfer.genetic import GeneticParams, search_offsets
from psrverify.transfer.offsets import Offset, OffsetGroup, OffsetProblem
from psrverify.transfer.projection import validating_matrix

numba = pytest.importorskip("numba")

SENSORS = PocmanParams(sensors=("N", "W"))
TESTS = tuple(parse_paper(t) for t in ("(S2-1)", "(E1-1)", "(N0-1)(E1-1)", "(S2-1)(E1+10)"))
MAZES = ("S.\n.P", "S..\n.#.\n..P", "S.P", "S..\n..P")


def _problem(maze: str, params: GeneticParams) -> OffsetProblem:
    pomdp = build_pomdp(Maze.parse(maze), SENSORS, name=maze)
    psr = build_psr(pomdp)
    return OffsetProblem.create(psr.to_float(), validating_matrix(pomdp, psr, TESTS), params)


def _both(monkeypatch, group, chis, params, seed):
    """The search on the compiled path and on the numpy path, from the same seed."""
    calls = []
    real = kernels.run_generations
    monkeypatch.setattr(kernels, "run_generations", lambda *a: calls.append(1) or real(*a))
    monkeypatch.delenv("PSRVERIFY_NO_NUMBA", raising=False)
    compiled = search_offsets(group, chis, params, np.random.default_rng(seed))
    assert calls, "the compiled path did not run"
    n_calls = len(calls)
    monkeypatch.setenv("PSRVERIFY_NO_NUMBA", "1")
    assert not kernels.compiled()
    plain = search_offsets(group, chis, params, np.random.default_rng(seed))
    assert calls and len(calls) == n_calls
    return compiled, plain


def _assert_same(a: Offset, b: Offset) -> None:
    assert (a.history, a.fitness, a.probability, a.evaluations) == (b.history, b.fitness, b.probability, b.evaluations)
    assert a.best_by_generation == b.best_by_generation
    np.testing.assert_array_equal(a.mean_by_generation, b.mean_by_generation)  # nan == nan
    np.testing.assert_array_equal(a.prediction, b.prediction)


@pytest.mark.parametrize("seed", range(6))
def test_compiled_search_is_the_numpy_search_on_random_problems(monkeypatch, seed):
    rng = np.random.default_rng(seed)
    variant = ("product", "paper", "cosine", "distance")[seed % 4]
    params = GeneticParams(
        population=int(rng.integers(4, 20)),
        generations=int(rng.integers(1, 8)),
        max_length=int(rng.integers(2, 7)),
        crossover=float(rng.random()),
        mutation=float(rng.random()),
        indel=float(rng.random()),
        append=float(rng.random()),
        rejection=float(rng.random()),
        reinit=float(rng.random() * 0.5),
        short_cut_weight=float(1 + 3 * rng.random()),
        fitness=variant,
    )
    mazes = rng.choice(len(MAZES), size=int(rng.integers(1, 4)), replace=False)
    group = OffsetGroup.create(tuple(_problem(MAZES[m], params) for m in mazes))
    batch = int(rng.integers(1, 6))
    chis = rng.standard_normal((batch, len(TESTS))) if seed % 2 else rng.standard_normal(len(TESTS))
    compiled, plain = _both(monkeypatch, group, chis, params, seed + 100)
    per = (compiled, plain) if isinstance(compiled, list) else ([compiled], [plain])
    for offs_c, offs_p in zip(*per):
        for a, b in zip(offs_c, offs_p):
            _assert_same(a, b)


@pytest.fixture(scope="module")
def set2_group():
    from psrverify.experiments.setup import prepare
    from psrverify.spec import load_spec

    setup = prepare(load_spec("specs/set2.yaml"))
    problems = tuple(
        OffsetProblem.create(s.psr, m, setup.genetic) for s, m in zip(setup.sources, setup.source_validating)
    )
    return OffsetGroup.create(problems), setup.genetic, setup.target.psr.initial @ setup.target_validating


def test_compiled_search_is_the_numpy_search_on_set2_sources(monkeypatch, set2_group):
    group, params, chi0 = set2_group
    chis = chi0[None, :] + 0.05 * np.random.default_rng(3).standard_normal((8, chi0.shape[0]))
    compiled, plain = _both(monkeypatch, group, chis, params, 11)
    assert isinstance(compiled, list) and isinstance(plain, list)
    for offs_c, offs_p in zip(compiled, plain):
        for a, b in zip(offs_c, offs_p):
            _assert_same(a, b)


def test_the_kernels_sorts_are_numpys():
    rng = np.random.default_rng(0)
    for n in (1, 2, 7, 50, 100, 101):
        keys = rng.integers(-3, 3, size=n).astype(np.float64)  # many ties: stability matters
        keys[rng.random(n) < 0.2] = -np.inf
        out, work = np.empty(n, dtype=np.int64), np.empty(n, dtype=np.int64)
        _sorted(keys, out, work)
        np.testing.assert_array_equal(out, np.argsort(keys, kind="stable"))
        u = rng.random(n)
        count, bucketed = np.empty(n + 1, dtype=np.int64), np.empty(n, dtype=np.int64)
        _uniform_sorted(u, out, count, bucketed)
        np.testing.assert_array_equal(out, np.argsort(u))


@numba.njit
def _sorted(keys, out, work):
    kernels._stable_argsort(keys, out, work)


@numba.njit
def _uniform_sorted(u, out, count, bucketed):
    kernels._argsort_uniforms(u, out, count, bucketed)


def test_ordered_fitness_is_the_blas_fitness_up_to_rounding():
    rng = np.random.default_rng(1)
    chi, target, prob = rng.standard_normal((200, 5)), rng.standard_normal(5), rng.random(200)
    np.testing.assert_allclose(ordered_dot(chi, target), chi @ target, rtol=1e-12, atol=1e-14)
    for variant in ("product", "paper", "cosine", "distance"):
        np.testing.assert_allclose(
            fitness_from_projections(prob, chi, target, variant, ordered=True),
            fitness_from_projections(prob, chi, target, variant),
            rtol=1e-9,
        )


@pytest.mark.parametrize("seed", range(3))
def test_compiled_sampling_draws_the_numpy_histories(monkeypatch, seed):
    from psrverify.transfer.operators import _sample_by_prefixes

    params = GeneticParams(max_length=4)
    group = OffsetGroup.create(tuple(_problem(m, params) for m in MAZES[:3]))
    assert group.prefix_pairs is not None and group.length <= group.prefix_depth + 1
    owners = np.random.default_rng(seed).integers(group.size, size=3000)
    monkeypatch.delenv("PSRVERIFY_NO_NUMBA", raising=False)
    compiled = _sample_by_prefixes(group, owners, np.random.default_rng(seed), group.prefix_pairs)
    monkeypatch.setenv("PSRVERIFY_NO_NUMBA", "1")
    plain = _sample_by_prefixes(group, owners, np.random.default_rng(seed), group.prefix_pairs)
    assert set(plain[1].tolist()) >= {0, 4}
    for a, b in zip(compiled, plain):
        np.testing.assert_array_equal(a, b)
