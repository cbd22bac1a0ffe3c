"""The reference backends of :class:`~psrverify.linalg.ExactMatrix`: sympy's
``DomainMatrix`` over QQ and plain ``Fraction`` Gauss-Jordan.  On this problem's matrices
flint is 10-100x faster than both (``benchmarks/bench_linalg.py``); they stay selectable
only so that benchmark and the backend-parametrised tests can compare them.  sympy is
imported only when its backend is used (it is an optional extra).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, Any

from psrverify.errors import SingularMatrixError

if TYPE_CHECKING:  # pragma: no cover - typing only
    from sympy.polys.matrices import DomainMatrix

__all__ = ["FractionRows", "sympy_matrix", "sympy_fractions", "sympy_pivots", "sympy_kernel", "sympy_solve", "rref", "solve", "kernel"]

Rows = tuple[tuple[Fraction, ...], ...]


class FractionRows(tuple[tuple[Fraction, ...], ...]):
    """The ``fraction`` backend's matrix: a tuple of rows of Fractions, with its width."""

    ncols: int

    def __new__(cls, rows: Sequence[Sequence[Any]], ncols: int) -> FractionRows:
        out = super().__new__(cls, (tuple(map(Fraction, row)) for row in rows))
        out.ncols = ncols
        return out


def sympy_matrix(rows: Sequence[Sequence[Any]], ncols: int) -> DomainMatrix:
    from sympy.polys.domains import QQ
    from sympy.polys.matrices import DomainMatrix

    entries = [[QQ(int(Fraction(x).numerator), int(Fraction(x).denominator)) for x in row] for row in rows]
    return DomainMatrix(entries, (len(rows), ncols), QQ)


def sympy_fractions(matrix: DomainMatrix) -> Rows:
    return tuple(tuple(Fraction(int(x.numerator), int(x.denominator)) for x in row) for row in matrix.to_list())


def sympy_pivots(matrix: DomainMatrix) -> list[int]:
    return list(matrix.rref()[1]) if matrix.shape[0] and matrix.shape[1] else []


def sympy_kernel(matrix: DomainMatrix) -> list[list[Fraction]]:
    """A basis of the right kernel by sympy (its rows), as vectors of Fractions."""
    if matrix.shape[0] == 0:
        return [[Fraction(int(i == j)) for j in range(matrix.shape[1])] for i in range(matrix.shape[1])]
    return [list(row) for row in sympy_fractions(matrix.nullspace())]


def sympy_solve(a: DomainMatrix, b: DomainMatrix) -> DomainMatrix:
    from sympy.polys.matrices.exceptions import DMNonInvertibleMatrixError

    try:
        return a.lu_solve(b)
    except DMNonInvertibleMatrixError:
        raise SingularMatrixError("singular matrix in solve()") from None


def rref(rows: Sequence[Sequence[Fraction]]) -> tuple[list[list[Fraction]], list[int]]:
    """Gauss-Jordan in pure ``Fraction`` arithmetic: the reduced rows and the pivot columns."""
    work = [list(map(Fraction, row)) for row in rows]
    ncols = len(work[0]) if work else 0
    found: list[int] = []
    r = 0
    for c in range(ncols):
        pivot = next((i for i in range(r, len(work)) if work[i][c] != 0), None)
        if pivot is None:
            continue
        work[r], work[pivot] = work[pivot], work[r]
        inv = 1 / work[r][c]
        work[r] = [x * inv for x in work[r]]
        for i in range(len(work)):
            if i != r and work[i][c]:
                f = work[i][c]
                work[i] = [x - f * y for x, y in zip(work[i], work[r])]
        found.append(c)
        r += 1
        if r == len(work):
            break
    return work, found


def solve(a: FractionRows, b: FractionRows) -> FractionRows:
    """X with A X = B (A square, invertible), by Gauss-Jordan on ``[A | B]``."""
    n = len(a)
    reduced, found = rref([ra + rb for ra, rb in zip(a, b)])
    if found[:n] != list(range(n)):
        raise SingularMatrixError("singular matrix in solve()")
    return FractionRows([row[n:] for row in reduced[:n]], b.ncols)


def kernel(rows: Sequence[Sequence[Fraction]], ncols: int) -> list[list[Fraction]]:
    """A basis of the right kernel, one vector per free column of the rref (a list of vectors)."""
    reduced, found = rref(rows) if rows else ([], [])
    free = [j for j in range(ncols) if j not in found]
    basis = []
    for f in free:
        vector = [Fraction(0)] * ncols
        vector[f] = Fraction(1)
        for row, p in zip(reduced, found):
            vector[p] = -row[f]
        basis.append(vector)
    return basis
