"""The flint backend of :class:`~psrverify.linalg.ExactMatrix`: ``fmpz_mat`` (integers)
and ``fmpq_mat`` (rationals), built, read and converted in as few Python steps as flint
allows (the exact path's hot loops run here).

Backend quirks seen: transposing an ``fmpq_mat`` with huge common denominators is very
slow, so exact rows are kept as integers (numerators) wherever they are transposed;
``fmpq_mat`` has no ``is_zero()``; flint's rationals are in lowest terms already, so
Fractions are made from them without Python's gcd (:data:`fraction`).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction
from math import gcd, lcm
from typing import Any, NamedTuple

import flint

__all__ = [
    "Kernel",
    "fraction",
    "rational",
    "fraction_of",
    "from_entries",
    "from_sparse_rows",
    "integer_rows",
    "numer_denom_of",
    "to_fractions",
    "submatrix",
    "kernel",
    "pivots",
]

Matrix = flint.fmpz_mat | flint.fmpq_mat


class Kernel(NamedTuple):
    """An exact right kernel: ``basis`` (n x nullity, an ``fmpz_mat``) spans every x with A x = 0."""

    basis: flint.fmpz_mat
    nullity: int


def _coprime_fraction() -> Callable[[int, int], Fraction]:
    # Building the Fraction without Python's gcd and argument checks (what Python 3.12's
    # private ``Fraction._from_coprime_ints`` does) halves the conversion time of a PSR.
    if hasattr(Fraction, "_from_coprime_ints"):  # Python >= 3.12
        return Fraction._from_coprime_ints  # type: ignore[attr-defined]
    new = object.__new__

    def make(p: int, q: int) -> Fraction:
        f = new(Fraction)
        f._numerator = p  # type: ignore[attr-defined]
        f._denominator = q  # type: ignore[attr-defined]
        return f

    return make


#: ``fraction(p, q)``: the Fraction p/q of coprime p and q > 0, without a gcd.
fraction = _coprime_fraction()
_ZERO = Fraction(0)


def rational(x: Fraction | int) -> flint.fmpq:
    """The backend's exact rational equal to ``x``."""
    if isinstance(x, Fraction):
        return flint.fmpq(x.numerator, x.denominator)
    return flint.fmpq(x)


def fraction_of(x: flint.fmpq | flint.fmpz) -> Fraction:
    """A Fraction equal to one backend scalar (fmpq or fmpz)."""
    if isinstance(x, flint.fmpz):
        return Fraction(int(x))
    return fraction(int(x.p), int(x.q))


def from_entries(n_rows: int, n_cols: int, entries: Iterable[tuple[int, int, int]]) -> flint.fmpz_mat:
    """A dense integer matrix from its nonzero ``(row, col, value)`` entries."""
    out = flint.fmpz_mat(n_rows, n_cols)
    for i, j, x in entries:
        out[i, j] = x
    return out


def from_sparse_rows(rows: Sequence[dict[int, int]], ncols: int) -> flint.fmpz_mat:
    """Rows given as ``{column: value}`` (nonzeros only) stacked into one integer matrix,
    entry by entry when they are sparse (no dense list of zeros is converted)."""
    k = len(rows)
    if sum(len(row) for row in rows) * 8 < k * ncols:
        return from_entries(k, ncols, ((i, j, x) for i, row in enumerate(rows) for j, x in row.items()))
    flat: list[int] = [0] * (k * ncols)
    for i, row in enumerate(rows):
        base = i * ncols
        for j, x in row.items():
            flat[base + j] = x
    return flint.fmpz_mat(k, ncols, flat)


def integer_rows(matrix: flint.fmpq_mat) -> flint.fmpz_mat:
    """Each row of a rational matrix times the positive rational that makes it a primitive
    integer row (a zero row stays zero): the same row space with far smaller entries than
    over one common denominator (dynamics blocks with growing denominators rank 100x faster)."""
    out = []
    for row in matrix.table():
        den = lcm(*(int(x.q) for x in row))
        values = [int(x.p) * (den // int(x.q)) for x in row]
        g = gcd(*values)
        out.append([v // g for v in values] if g > 1 else values)
    return flint.fmpz_mat(matrix.nrows(), matrix.ncols(), [x for row in out for x in row])


def numer_denom_of(rows: Sequence[Sequence[Fraction]], ncols: int) -> tuple[flint.fmpz_mat, int]:
    """``(N, d)`` with ``rows == N / d`` exactly: integer numerators over the least common
    denominator, straight from Fractions (no rational matrix is formed)."""
    dens = {x.denominator for row in rows for x in row}
    d = lcm(*dens) if dens else 1
    factor = {q: d // q for q in dens}
    flat = [x.numerator * factor[x.denominator] if x else 0 for row in rows for x in row]
    return flint.fmpz_mat(len(rows), ncols, flat), d


def _integer_rows(rows: Iterable[Sequence[flint.fmpz | int]], denominator: int) -> tuple[tuple[Fraction, ...], ...]:
    make, zero = fraction, _ZERO

    def row_of(row: Sequence[flint.fmpz | int]) -> tuple[Fraction, ...]:
        out = []
        for v in map(int, row):
            if v:
                g = gcd(v, denominator)
                out.append(make(v // g, denominator // g))
            else:
                out.append(zero)
        return tuple(out)

    return tuple(row_of(row) for row in rows)


def _leading(indices: Sequence[int]) -> bool:
    """Whether ``indices`` is ``range(k)`` (read by one slice)."""
    return isinstance(indices, range) and indices.start == 0 and indices.step == 1


def to_fractions(
    matrix: Matrix, denominator: int = 1, rows: Sequence[int] | None = None, cols: Sequence[int] | None = None
) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions ``matrix / denominator`` (``denominator`` > 0; integer matrices
    only), for the given ``rows`` and ``cols`` (default all), its zeros sharing one object:
    most entries of a PSR's M_ao are zero.  Integer entries are reduced by one gcd each."""
    table: list[list[Any]] = matrix.table()
    if rows is not None:
        table = table[: len(rows)] if _leading(rows) else [table[i] for i in rows]
    if cols is not None:
        table = [row[: len(cols)] for row in table] if _leading(cols) else [[row[j] for j in cols] for row in table]
    if isinstance(matrix, flint.fmpz_mat):
        return _integer_rows(table, denominator)
    make, zero = fraction, _ZERO
    return tuple(tuple([make(int(x.p), int(x.q)) if x else zero for x in row]) for row in table)


def submatrix(matrix: Matrix, rows: Sequence[int], cols: Sequence[int] | None = None) -> Matrix:
    """The given rows (and columns, default all) in the given order (a new matrix: a plain
    copy when they are all the rows in order, as a full-rank core's)."""
    kind: Any = type(matrix)
    if cols is None:
        if len(rows) == matrix.nrows() and list(rows) == list(range(matrix.nrows())):
            return kind(matrix)
        table = matrix.table()
        return kind(len(rows), matrix.ncols(), [x for i in rows for x in table[i]])
    if rows is not None and len(rows) == matrix.nrows() and list(rows) == list(range(matrix.nrows())):
        table = matrix.table()  # whole rows: read once, not entry by entry
        return kind(len(rows), len(cols), [row[j] for row in table for j in cols])
    return kind(len(rows), len(cols), [matrix[i, j] for i in rows for j in cols])


def kernel(matrix: flint.fmpz_mat, primitive: bool) -> Kernel:
    """The exact right kernel of an integer matrix, by fraction-free elimination; with
    ``primitive``, each basis column divided by the gcd of its entries (on structured
    models the entries shrink from thousands of bits to a few: the fraction-free kernel
    carries a minor of ``matrix`` in every column)."""
    padded, nullity = matrix.nullspace()  # n x n, the kernel in its first `nullity` columns
    flat = [x for row in padded.tolist() for x in row[:nullity]]
    basis = flint.fmpz_mat(padded.nrows(), nullity, flat)
    if not primitive or nullity == 0:
        return Kernel(basis, nullity)
    columns = []
    for column in basis.transpose().table():
        g = flint.fmpz_poly(column).content()
        columns.append(column if g <= 1 else [x // g for x in column])
    return Kernel(flint.fmpz_mat(columns).transpose(), nullity)


def pivots(matrix: Matrix) -> list[int]:
    """The earliest linearly independent columns, exactly (the rref pivots)."""
    if isinstance(matrix, flint.fmpq_mat):
        matrix = integer_rows(matrix)  # same row space, integer elimination
    reduced, _denominator, rank = matrix.rref()
    table = reduced.table()
    return [next(j for j, x in enumerate(table[i]) if x != 0) for i in range(rank)]
