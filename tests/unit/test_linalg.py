"""Exact linear algebra: every backend agrees; modular choices are earliest-first."""

from fractions import Fraction as F

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from psrverify.linalg import BACKENDS, SMALL_PRIMES, EchelonMod, float_rank, rank

fractions = st.fractions(min_value=-3, max_value=3, max_denominator=12)


@pytest.mark.parametrize("backend", BACKENDS)
def test_rank_by_hand(backend):
    assert rank([[F(1, 2), F(1, 3)], [F(1), F(2, 3)]], backend=backend) == 1
    assert rank([[F(1), F(0)], [F(0), F(1, 7)]], backend=backend) == 2
    assert rank([[F(0), F(0)]], backend=backend) == 0


@pytest.mark.parametrize("backend", BACKENDS)
@given(st.lists(st.lists(fractions, min_size=3, max_size=3), min_size=1, max_size=4))
def test_backends_agree_with_flint(backend, rows):
    assert rank(rows, backend=backend) == rank(rows, backend="flint")


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_near_singular_exact_matrix_keeps_its_rank(backend):
    eps = F(1, 10**30)  # float64 cannot see it; exact arithmetic must
    rows = [[F(1), F(1)], [F(1), 1 + eps]]
    assert rank(rows, backend=backend) == 2
    assert float_rank(np.array([[float(x) for x in r] for r in rows])) == 1


def test_unknown_backend_is_named():
    with pytest.raises(ValueError, match="backend must be one of"):
        rank([[F(1)]], backend="numpy")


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
