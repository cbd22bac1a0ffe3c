"""Sparse models: exact sparse storage, sparse and dense forms giving identical results,
the sparse float mirror drawing the same samples, and a large sparse file loading fast."""

import time
from fractions import Fraction as F
from pathlib import Path

import flint
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from psrverify import cassandra, limits
from psrverify.errors import InvalidArgument, ModelError
from psrverify.linalg import ExactMatrix, SparseInteger
from psrverify.pomdp import POMDP, SparseRows, float_mirror, from_arrays, simulate
from psrverify.psr.build import build_psr
from psrverify.psr.certify import closure as modular
from psrverify.psr.discovery import closure
from psrverify.psr.discovery.closure import discover, exact_basis
from psrverify.psr.equivalence import equivalent
from psrverify.strategies import pomdps

ROOT = Path(__file__).resolve().parents[2]
FILES = ROOT / "data" / "pomdp-files"
HALF = F(1, 2)


def dense_copy(model: POMDP) -> POMDP:
    """The same model built from dense nested tuples (the old form)."""
    return from_arrays(
        model.name,
        [m.to_dense() for m in model.transition],
        [m.to_dense() for m in model.observation],
        model.start,
        states=model.states,
        actions=model.actions,
        observations=model.observations,
        observation_overrides=model.observation_overrides,
        rewards=model.rewards,
    )


# ------------------------------------------------------------------ SparseRows
def test_sparse_rows_store_only_nonzeros_and_give_dense_views():
    m = SparseRows.from_dense([[HALF, 0, HALF], [0, 1, 0], [0, 0, 0]])
    assert m.shape == (3, 3) and m.nnz == 3
    assert m.row(0) == ((0, HALF), (2, HALF)) and m.row(2) == ()
    assert m[1] == (0, 1, 0) and isinstance(m[1][1], F)
    assert m.get(0, 2) == HALF and m.get(0, 1) == 0 and m.get(1, 1) == 1
    assert m == ((HALF, 0, HALF), (0, 1, 0), (0, 0, 0)) and m != ((HALF, 0, HALF), (0, 1, 0), (0, 0, 1))
    assert list(m.entries()) == [(0, 0, HALF), (0, 2, HALF), (1, 1, F(1))]
    assert m.to_scipy().toarray().tolist() == [[0.5, 0, 0.5], [0, 1, 0], [0, 0, 0]]
    assert hash(m) == hash(SparseRows.from_dense(m.to_dense()))


def test_sparse_rows_share_repeated_row_objects():
    row = (F(1, 3),) * 3
    m = SparseRows.from_dense([row, row, row])
    assert m.rows[0] is m.rows[1] is m.rows[2]


@pytest.mark.parametrize(
    ("rows", "message"),
    [
        ([((1, HALF), (0, HALF))], "columns increasing"),  # unsorted
        ([((0, F(0)),)], "nonzero Fraction"),  # a stored zero
        ([((5, F(1)),)], "in \\[0, 2\\)"),  # out of range
        ([((0, 1),)], "nonzero Fraction"),  # an int, not a Fraction
    ],
)
def test_sparse_rows_refuse_malformed_rows(rows, message):
    with pytest.raises(InvalidArgument, match=message):
        SparseRows(rows, 2)


def test_model_validation_reads_the_sparse_rows():
    t = SparseRows([((0, F(1, 3)), (1, F(1, 3))), ((1, F(1)),)], 2)
    with pytest.raises(ModelError, match="T\\[a0\\] row 's0' sums to 2/3"):
        from_arrays("bad", [t], [[[1], [1]]], [1, 0])
    negative = SparseRows([((0, F(3, 2)), (1, F(-1, 2))), ((1, F(1)),)], 2)
    with pytest.raises(ModelError, match="negative probability -1/2"):
        from_arrays("bad", [negative], [[[1], [1]]], [1, 0])
    with pytest.raises(ModelError, match="T\\[a0\\] is not 2x2"):
        from_arrays("bad", [SparseRows([((0, F(1)),)], 2)], [[[1], [1]]], [1, 0])


# ------------------------------------------------------- sparse == dense forms
@settings(max_examples=15)
@given(pomdps(max_states=4, max_actions=2, max_observations=3))
def test_sparse_and_dense_forms_give_identical_results(model):
    dense = dense_copy(model)
    assert dense.fingerprint() == model.fingerprint()
    assert all(dense.step_entries(a, o) == model.step_entries(a, o) for a, o in model.pairs)
    assert dense.step_matrices == model.step_matrices
    assert discover(dense) == discover(model)
    x, y = build_psr(dense), build_psr(model)
    assert (x.M, x.m, x.initial, x.core_tests, x.source_fingerprint) == (y.M, y.m, y.initial, y.core_tests, y.source_fingerprint)
    assert equivalent(dense, model).equivalent


def test_the_sparse_reader_and_a_dense_constructor_agree_on_a_shipped_file():
    # The reader builds sparse rows directly; from_arrays gets every row densely.
    read = cassandra.load(FILES / "hallway.POMDP")
    dense = dense_copy(read)
    assert dense.fingerprint() == read.fingerprint()
    assert discover(dense) == discover(read)
    assert dense.exact_R == read.exact_R


def test_step_rows_come_from_sparse_t_and_o_with_overrides():
    fr = cassandra.load(FILES / "floatreset.pomdp")
    for a, o in fr.pairs:
        rows = fr.step_rows(a, o)
        for s in range(fr.n_states):
            expected = {
                s2: p * fr.observation_row(a, s, s2)[o] for s2, p in enumerate(fr.transition[a][s]) if p
            }
            assert dict(rows[s]) == {k: v for k, v in expected.items() if v}


@pytest.mark.parametrize("name", ["floatreset.pomdp", "hallway.POMDP", "4x3.95.POMDP", "network.POMDP"])
def test_integer_steps_are_the_lowest_terms_of_the_fraction_steps(name):
    """The integer step (no Fraction formed) is the Fraction step over its least common
    denominator, entry for entry and in the same order (floatreset has ``OO:`` overrides)."""
    model = cassandra.load(FILES / name)
    for a, o in model.pairs:
        entries, den = model.integer_step_entries(a, o)
        fractions = model.step_entries(a, o)
        assert [(s, s2) for s, s2, _ in entries] == [(s, s2) for s, s2, _ in fractions]
        assert all(F(x, den) == v for (_, _, x), (_, _, v) in zip(entries, fractions))
        expected = SparseInteger.from_fractions(model.n_states, model.n_states, fractions)[1]
        assert den == expected  # the least common denominator, not a multiple of it


@given(pomdps(max_states=4, max_actions=2, max_observations=3))
@settings(max_examples=25, deadline=None)
def test_integer_steps_match_fraction_steps_on_random_models(model):
    for a, o in model.pairs:
        entries, den = model.integer_step_entries(a, o)
        fractions = model.step_entries(a, o)
        assert [F(x, den) for _, _, x in entries] == [v for _, _, v in fractions]
        assert den == SparseInteger.from_fractions(model.n_states, model.n_states, fractions)[1]


def test_chunked_rounds_choose_the_same_bases(monkeypatch):
    model = cassandra.load(FILES / "hallway.POMDP")
    whole = discover(model)
    monkeypatch.setattr(modular, "_CANDIDATES", 7)  # a round in chunks of one frontier row
    closure.clear_cache()
    try:
        chunked = discover(model)
    finally:
        closure.clear_cache()
    assert chunked == whole


def test_sparse_integer_products_match_dense_flint():
    rng = np.random.default_rng(1)
    entries = [(int(i), int(j), int(x)) for i, j, x in zip(rng.integers(0, 6, 12), rng.integers(0, 5, 12), rng.integers(-9, 9, 12))]
    merged: dict[tuple[int, int], int] = {}
    for i, j, x in entries:
        merged[(i, j)] = x
    s = SparseInteger(6, 5, [(i, j, x) for (i, j), x in sorted(merged.items())])
    dense = s.dense()
    row = flint.fmpz_mat(1, 6, [int(x) for x in rng.integers(-50, 50, 6)])
    right = flint.fmpz_mat(5, 3, [int(x) for x in rng.integers(-50, 50, 15)])
    assert s.left(row) == row * dense
    sparse_row = {j: int(x) for j, x in enumerate(ExactMatrix(row).flat()) if x and j != 2}  # one zero left out
    product = s.left_sparse(sparse_row)
    expected = ExactMatrix(flint.fmpz_mat(1, 6, [sparse_row.get(j, 0) for j in range(6)]) * dense).flat()
    assert product == {j: int(x) for j, x in enumerate(expected) if x} and 0 not in product.values()
    assert s.times(right) == dense * right
    assert s.transpose().dense() == dense.transpose()
    assert s.row_sums() == (dense * flint.fmpz_mat(5, 1, [1] * 5)).transpose()
    q, d = SparseInteger.from_fractions(2, 2, [(0, 1, F(1, 3)), (1, 0, F(1, 4))])
    assert d == 12 and q.entries == ((0, 1, 4), (1, 0, 3))


# -------------------------------------------------------------- float mirror
@settings(max_examples=20)
@given(pomdps(max_states=5, max_actions=3, max_observations=3), st.integers(0, 2**32 - 1))
def test_the_sparse_float_mirror_draws_the_same_samples(model, seed):
    dense, sparse_ = float_mirror(model, sparse=False), float_mirror(model, sparse=True)
    assert not dense.is_sparse and sparse_.is_sparse
    assert np.array_equal(dense.steps, sparse_.steps)
    for make in (dense, sparse_):
        assert make.n_actions == model.n_actions and make.n_observations == model.n_observations
    a = simulate(dense, 25, np.random.default_rng(seed))
    b = simulate(sparse_, 25, np.random.default_rng(seed))
    assert a == b
    states = np.random.default_rng(seed).integers(0, model.n_states, 40)
    actions = np.random.default_rng(seed + 1).integers(0, model.n_actions, 40)
    x = dense.sample_steps(states, actions, np.random.default_rng(seed))
    y = sparse_.sample_steps(states, actions, np.random.default_rng(seed))
    assert np.array_equal(x[0], y[0]) and np.array_equal(x[1], y[1])
    history = a.steps[:3]
    assert sparse_.probability(history) == pytest.approx(dense.probability(history), rel=1e-12)


def test_large_models_get_a_sparse_float_mirror():
    hallway = cassandra.load(FILES / "hallway.POMDP")  # 5 x 21 x 60^2 = 378,000 dense entries
    assert not hallway.to_float().is_sparse
    row = ((0, F(1)),)
    n = 700  # 4 x 1 x 700^2 = 1.96 million; the limit is 4 million
    big = POMDP(
        name="ring", states=tuple(f"s{i}" for i in range(n)), actions=("a", "b", "c", "d", "e", "f", "g", "h", "i"),
        observations=("o",),
        transition=tuple(SparseRows([(((i + k + 1) % n, F(1)),) for i in range(n)], n) for k in range(9)),
        observation=tuple(SparseRows([row] * n, 1) for _ in range(9)),
        start=(F(1),) + (F(0),) * (n - 1),
    )
    fm = big.to_float()
    assert fm.is_sparse and fm.step(2, 0).nnz == n
    traj = simulate(big, 6, np.random.default_rng(0))
    assert all((s2 - s1) % n == a + 1 for s1, s2, (a, _) in zip(traj.states, traj.states[1:], traj.steps))


# ---------------------------------------------------------------- the reader
def test_a_large_sparse_file_loads_without_dense_rows():
    n = 4000  # dense T and O: 32 million exact entries
    text = f"states: {n} actions: 2 observations: 2\nT: * identity\nO: * uniform\nR: * : * : * : * 0\nR: 1 : 7 : * : * 3\n"
    with limits.using(limits.Limits(max_entries=40_000_000)):
        began = time.perf_counter()
        model = cassandra.loads(text)
        elapsed = time.perf_counter() - began
    assert elapsed < 10, f"took {elapsed:.1f} s"
    assert all(m.nnz == n for m in model.transition)
    assert model.observation[0].rows[0] is model.observation[1].rows[n - 1]  # one shared uniform row
    assert model.rewards.rules == ((1, 7, None, None, F(3)),)  # the leading zero rule is no rule at all
    assert model.exact_R[1][7] == 3 and model.exact_R[0][7] == 0
    assert len(model.step_entries(0, 1)) == n


def test_entry_lines_on_a_sparse_row_set_and_clear_entries():
    text = "states: 3 actions: 1 observations: 1\nT: 0 uniform\nT: 0 : 1 : 0 0\nT: 0 : 1 : 1 1/3\nT: 0 : 1 : 2 2/3\nO: 0 uniform\n"
    model = cassandra.loads(text)
    assert model.transition[0].row(1) == ((1, F(1, 3)), (2, F(2, 3)))
    assert model.transition[0].row(0) == tuple((j, F(1, 3)) for j in range(3))


def test_exact_basis_on_a_sparse_ring_is_full_dimensional():
    n = 40
    shift = SparseRows([(((i + 1) % n, F(1)),) for i in range(n)], n)
    obs = SparseRows([((1 if i == 0 else 0, F(1)),) for i in range(n)], 2)
    model = POMDP(
        name="ring", states=tuple(f"s{i}" for i in range(n)), actions=("go",), observations=("no", "yes"),
        transition=(shift,), observation=(obs,), start=(F(1),) + (F(0),) * (n - 1),
    )
    found = exact_basis(model).discovery
    # A deterministic cycle from one state: the reachable beliefs are the n point masses, so
    # the rank is n; "yes" after k steps tells state n-k apart, and (go, no) gives the last
    # direction (with the rest, the all-ones vector): the longest core test has n-1 steps.
    assert found.belief_dimension == n and found.rank == n
    assert found.longest_core_test == n - 1


@pytest.mark.parametrize("name", ["cheese.95.POMDP", "4x3.95.POMDP", "network.POMDP"])
def test_float_discovery_on_the_sparse_mirror_agrees(monkeypatch, name):
    from psrverify.pomdp import model as pomdp_module
    from psrverify.psr.discovery.closure import discover_float

    dense = cassandra.load(FILES / name)
    dense.to_float()  # built (and cached) before the limit changes
    monkeypatch.setattr(pomdp_module, "DENSE_FLOAT_LIMIT", 0)
    sparse_model = cassandra.load(FILES / name)
    assert sparse_model.to_float().is_sparse and not dense.to_float().is_sparse
    x, y = discover_float(dense), discover_float(sparse_model)
    assert (x.rank, x.core_tests, x.belief_dimension, x.test_dimension) == (
        y.rank, y.core_tests, y.belief_dimension, y.test_dimension)


def test_the_dense_exact_steps_are_bounded_by_max_entries():
    """A model stored sparsely under --max-entries is still refused before the phases that
    multiply dense |S| x |S| steps form them (the limit names the task and the size)."""
    from psrverify.errors import LimitExceeded
    from psrverify.psr.certify import integer_forms as certified

    model = cassandra.load(FILES / "4x3.95.POMDP")
    dense = len(model.pairs) * model.n_states**2
    with limits.using(limits.Limits(max_entries=dense - 1)):
        fresh = cassandra.load(FILES / "4x3.95.POMDP")  # its stored rows fit
        with pytest.raises(LimitExceeded, match=r"dense exact step matrices of task '4x3.95' \(%d entries" % dense):
            certified.integer_steps(fresh)
    with limits.using(limits.Limits(max_entries=dense)):
        assert len(certified.integer_steps(fresh)) == len(model.pairs)
