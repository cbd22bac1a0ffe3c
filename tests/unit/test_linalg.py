"""Exact linear algebra: the one front (ExactMatrix) over every backend, every operation,
against independent oracles; modular choices are earliest-first; modular products are exact."""

from fractions import Fraction as F
from itertools import combinations, permutations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st
from scipy import sparse

from psrverify.errors import InvalidArgument, LinalgError, SingularMatrixError
from psrverify.linalg import (
    BACKENDS,
    PRIME,
    SMALL_PRIMES,
    EchelonMod,
    ExactMatrix,
    SparseInteger,
    float_rank,
    matmul_mod_p,
    sparse_mod_p,
)

fractions = st.fractions(min_value=-3, max_value=3, max_denominator=12)
matrices = st.integers(1, 4).flatmap(
    lambda cols: st.lists(st.lists(fractions, min_size=cols, max_size=cols), min_size=1, max_size=4)
)


def _det(rows: list[list[F]]) -> F:
    """Leibniz's formula: independent of every elimination under test."""
    n = len(rows)
    total = F(0)
    for perm in permutations(range(n)):
        sign = (-1) ** sum(1 for i, j in combinations(range(n), 2) if perm[i] > perm[j])
        term = F(sign)
        for i, j in enumerate(perm):
            term *= rows[i][j]
        total += term
    return total


def _rank_by_minors(rows: list[list[F]]) -> int:
    """The largest k with a nonzero k x k minor."""
    m, n = len(rows), len(rows[0])
    for k in range(min(m, n), 0, -1):
        for r in combinations(range(m), k):
            for c in combinations(range(n), k):
                if _det([[rows[i][j] for j in c] for i in r]):
                    return k
    return 0


def rank(rows, *, backend="flint"):
    return ExactMatrix.from_fractions(rows, backend=backend).rank()


def pivots(rows, *, backend="flint"):
    return ExactMatrix.from_fractions(rows, backend=backend).pivots()


def solve_rows(a, b, *, backend="flint"):
    return ExactMatrix.from_fractions(a, backend=backend).solve(ExactMatrix.from_fractions(b, backend=backend)).to_fractions()


def _pivots_by_minors(rows: list[list[F]]) -> list[int]:
    """Column j is a pivot iff it raises the rank of the columns before it."""
    chosen: list[int] = []
    for j in range(len(rows[0])):
        cols = chosen + [j]
        if _rank_by_minors([[row[c] for c in cols] for row in rows]) > len(chosen):
            chosen.append(j)
    return chosen


@pytest.mark.parametrize("backend", BACKENDS)
def test_rank_by_hand(backend):
    assert rank([[F(1, 2), F(1, 3)], [F(1), F(2, 3)]], backend=backend) == 1
    assert rank([[F(1), F(0)], [F(0), F(1, 7)]], backend=backend) == 2
    assert rank([[F(0), F(0)]], backend=backend) == 0


@pytest.mark.parametrize("backend", BACKENDS)
@given(matrices)
def test_rank_equals_the_largest_nonzero_minor(backend, rows):
    assert rank(rows, backend=backend) == _rank_by_minors(rows)


@pytest.mark.parametrize("backend", BACKENDS)
@given(matrices)
def test_pivots_are_the_earliest_independent_columns(backend, rows):
    assert pivots(rows, backend=backend) == _pivots_by_minors(rows)


@pytest.mark.parametrize("backend", BACKENDS)
def test_pivots_by_hand(backend):
    rows = [[F(0), F(1), F(2), F(0)], [F(0), F(2), F(4), F(1)]]
    assert pivots(rows, backend=backend) == [1, 3]


@pytest.mark.parametrize("backend", BACKENDS)
@given(st.integers(1, 3).flatmap(lambda n: st.tuples(
    st.lists(st.lists(fractions, min_size=n, max_size=n), min_size=n, max_size=n),
    st.lists(st.lists(fractions, min_size=2, max_size=2), min_size=n, max_size=n),
)))
def test_solve_satisfies_the_system(backend, system):
    a, b = system
    if _det(a) == 0:
        with pytest.raises(ZeroDivisionError):
            solve_rows(a, b, backend=backend)
        return
    x = solve_rows(a, b, backend=backend)
    n = len(a)
    assert all(isinstance(v, F) for row in x for v in row)
    assert [[sum((a[i][k] * x[k][j] for k in range(n)), F(0)) for j in range(2)] for i in range(n)] == b


@pytest.mark.parametrize("backend", BACKENDS)
def test_solve_by_hand(backend):
    assert solve_rows([[F(2), F(0)], [F(0), F(1, 3)]], [[F(1)], [F(1)]], backend=backend) == ((F(1, 2),), (F(3),))


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_near_singular_exact_matrix_keeps_its_rank(backend):
    eps = F(1, 10**30)  # float64 cannot see it; exact arithmetic must
    rows = [[F(1), F(1)], [F(1), 1 + eps]]
    assert rank(rows, backend=backend) == 2
    assert pivots(rows, backend=backend) == [0, 1]
    assert float_rank(np.array([[float(x) for x in r] for r in rows])) == 1


@pytest.mark.parametrize("operation", [rank, pivots])
def test_unknown_backend_is_named(operation):
    with pytest.raises(ValueError, match="backend must be one of"):
        operation([[F(1)]], backend="numpy")


def test_echelon_chooses_earliest_independent_rows():
    p = SMALL_PRIMES[0]
    basis = EchelonMod(3, p)
    block = np.array([[0, 0, 0], [1, 2, 3], [2, 4, 6], [0, 1, 0], [1, 3, 3], [5, 0, 1]], dtype=np.int64)
    assert basis.absorb(block) == [1, 3, 5]
    assert basis.size == 3
    assert basis.absorb(np.array([[7, 7, 7]], dtype=np.int64)) == []  # full: nothing is new


def test_echelon_remembers_the_basis_across_blocks():
    basis = EchelonMod(4, SMALL_PRIMES[1])
    assert basis.absorb(np.array([[1, 0, 0, 0], [0, 1, 0, 0]], dtype=np.int64)) == [0, 1]
    assert basis.absorb(np.array([[3, 5, 0, 0], [1, 1, 1, 0], [2, 2, 2, 0]], dtype=np.int64)) == [1]


@given(st.integers(0, 2**32 - 1), st.integers(1, 80), st.integers(1, 8))
def test_echelon_agrees_with_exact_pivots_on_small_integer_rows(seed, rows, cols):
    # Entries 0..3 of a rank-deficient product: the earliest independent rows mod p
    # are the exact ones (p is far larger than any minor here).
    rng = np.random.default_rng(seed)
    inner = int(rng.integers(1, cols + 1))
    block = rng.integers(0, 4, (rows, inner)) @ rng.integers(0, 4, (inner, cols))
    chosen = EchelonMod(cols, SMALL_PRIMES[0]).absorb(block.astype(np.int64))
    exact = pivots([[F(int(x)) for x in row] for row in block.T], backend="fraction")
    assert chosen == exact


@pytest.mark.parametrize("inner", [1, 7, 1024, 20000])
def test_matmul_mod_p_is_exact(inner):
    rng = np.random.default_rng(inner)
    p = SMALL_PRIMES[2]
    a = rng.integers(0, p, (3, inner), dtype=np.int64)
    b = rng.integers(0, p, (inner, 2), dtype=np.int64)
    expected = [[sum(int(x) * int(y) for x, y in zip(a[i], b[:, j])) % p for j in range(2)] for i in range(3)]
    assert matmul_mod_p(a, b, p).tolist() == expected


def test_sparse_mod_p_is_exact():
    rng = np.random.default_rng(5)
    p = SMALL_PRIMES[0]
    rows = rng.integers(0, p, (4, 30), dtype=np.int64)
    dense = rng.integers(0, p, (30, 30), dtype=np.int64) * (rng.random((30, 30)) < 0.2)
    expected = [[sum(int(x) * int(y) for x, y in zip(rows[i], dense[:, j])) % p for j in range(30)] for i in range(4)]
    assert sparse_mod_p(rows, sparse.csr_matrix(dense), p).tolist() == expected


def test_matmul_mod_p_refuses_a_large_prime():
    with pytest.raises(ValueError, match="below 2\\*\\*26"):
        matmul_mod_p(np.zeros((1, 1), dtype=np.int64), np.zeros((1, 1), dtype=np.int64), (1 << 61) - 1)


@pytest.mark.parametrize("backend", BACKENDS)
@given(matrices)
def test_kernel_spans_every_solution(backend, rows):
    matrix = ExactMatrix.from_fractions(rows, backend=backend)
    kernel = matrix.kernel()
    n = len(rows[0])
    assert kernel.nullity == n - _rank_by_minors(rows)
    assert (kernel.basis.nrows(), kernel.basis.ncols()) == (n, kernel.nullity)
    basis = ExactMatrix(kernel.basis).to_fractions()
    assert all(sum((row[k] * basis[k][j] for k in range(n)), F(0)) == 0 for row in rows for j in range(kernel.nullity))
    assert ExactMatrix(kernel.basis).rank() == kernel.nullity


@given(matrices)
def test_the_primitive_kernel_spans_the_same_space_with_primitive_columns(rows):
    matrix = ExactMatrix.from_fractions(rows)
    plain, primitive = matrix.kernel(), matrix.kernel(primitive=True)
    assert plain.nullity == primitive.nullity
    both = ExactMatrix.hstack([plain.basis, primitive.basis])
    assert both.rank() == primitive.nullity
    for column in ExactMatrix(primitive.basis.transpose()).to_list():
        assert np.gcd.reduce([abs(int(x)) for x in column]) == 1


@pytest.mark.parametrize("backend", BACKENDS)
@given(matrices)
def test_fractions_convert_there_and_back(backend, rows):
    matrix = ExactMatrix.from_fractions(rows, backend=backend)
    assert matrix.to_fractions() == tuple(map(tuple, rows))
    assert matrix.backend == backend and (matrix.nrows(), matrix.ncols()) == (len(rows), len(rows[0]))
    assert matrix.is_zero() == all(x == 0 for row in rows for x in row)


@given(matrices)
def test_numerators_over_one_denominator_are_the_matrix(rows):
    matrix = ExactMatrix.from_fractions(rows)
    numerators, d = matrix.numer_denom()
    assert ExactMatrix(numerators).to_fractions(d) == matrix.to_fractions()
    assert ExactMatrix.numer_denom_of(rows, len(rows[0])) == (numerators, d)
    assert ExactMatrix(numerators).divided(d) == matrix.rep


@given(matrices)
def test_the_rank_modulo_a_large_prime_is_the_exact_rank_on_small_entries(rows):
    numerators, _ = ExactMatrix.from_fractions(rows).numer_denom()
    assert ExactMatrix(numerators).rank(modulo=PRIME) == _rank_by_minors(rows)


def test_builders_agree():
    dense = [[2, 0, 0], [0, 0, 0], [0, -3, 5]]
    matrix = ExactMatrix.from_rows(dense).rep
    entries = [(0, 0, 2), (2, 1, -3), (2, 2, 5)]
    assert ExactMatrix.from_entries(3, 3, entries).rep == matrix == ExactMatrix.from_flat(3, 3, sum(dense, [])).rep
    assert ExactMatrix.from_sparse_rows([{0: 2}, {}, {1: -3, 2: 5}], 3).rep == matrix
    assert SparseInteger(3, 3, entries).dense() == matrix
    assert ExactMatrix.vstack([ExactMatrix(matrix).submatrix([i]) for i in range(3)], 3).rep == matrix
    assert ExactMatrix.vstack([], 3).rep.nrows() == 0 and ExactMatrix.from_entries(2, 3).is_zero()
    assert ExactMatrix.hstack([ExactMatrix(matrix).submatrix(None, [0]), ExactMatrix(matrix).submatrix(None, [1, 2])]).rep == matrix
    assert ExactMatrix(matrix).padded(4) == ExactMatrix.from_rows(dense + [[0, 0, 0]]).rep
    assert ExactMatrix(matrix).scaled_rows([1, 7, -1]) == ExactMatrix.from_rows([[2, 0, 0], [0, 0, 0], [0, 3, -5]]).rep
    assert ExactMatrix(ExactMatrix(matrix).divided_columns([2, 3, 5])).to_fractions() == ((1, 0, 0), (0, 0, 0), (0, -1, 1))
    assert ExactMatrix(matrix).residues(7).tolist() == [[2, 0, 0], [0, 0, 0], [0, 4, 5]]
    assert ExactMatrix(matrix).to_fractions(4, rows=range(1), cols=[0, 2]) == ((F(1, 2), F(0)),)


def test_an_inverse_is_its_adjugate_over_the_determinant():
    matrix = ExactMatrix.from_rows([[2, 1], [1, 1]])
    adjugate, d = matrix.inv_den()
    assert ExactMatrix(adjugate * matrix.rep).to_fractions(d) == ((F(1), F(0)), (F(0), F(1)))
    with pytest.raises(SingularMatrixError):
        ExactMatrix.from_rows([[1, 2], [2, 4]]).inv_den()
    echelon, rank_ = ExactMatrix.from_rows([[2, 4], [1, 2]]).rref()
    assert rank_ == 1 and ExactMatrix(echelon).to_fractions() == ((1, 2), (0, 0))


def test_matrix_errors_are_in_the_hierarchy_and_still_value_errors():
    with pytest.raises(LinalgError, match="did you mean 'sympy'") as found:
        ExactMatrix.from_fractions([[F(1)]], backend="simpy")
    assert isinstance(found.value, InvalidArgument) and isinstance(found.value, ValueError)
    with pytest.raises(LinalgError, match="needs the flint backend"):
        ExactMatrix.from_fractions([[F(1)]], backend="fraction").numer_denom()
    with pytest.raises(ZeroDivisionError):
        ExactMatrix.from_fractions([[F(1), F(1)], [F(1), F(1)]]).solve(ExactMatrix.from_fractions([[F(1)], [F(1)]]))
