"""Linear algebra over the rationals, modulo a prime, and in float64 — the one module
that knows the exact backend.

Exact work uses python-flint (``fmpq_mat``/``fmpz_mat``/``nmod_mat``): on this
problem's matrices it is 10-100x faster than sympy's ``DomainMatrix`` and
than ``fractions.Fraction`` elimination (``benchmarks/bench_linalg.py``).  Those two
stay selectable in :func:`rank`, :func:`pivots` and :func:`solve_rows` only so the
benchmark and the backend-parametrised tests can compare them.

Modular arithmetic is used to *choose* bases fast, modulo the small primes
:data:`SMALL_PRIMES` (below 2**26, so numpy int64 products cannot overflow:
:class:`EchelonMod`, :func:`matmul_mod_p`); every choice that matters is then
*certified* exactly: a matrix with full rank modulo p has full rank over Q (a
nonzero minor mod p is nonzero), and dependence is always proven with exact
integer products.  The 62-bit :data:`PRIME` only certifies (a nonzero
determinant modulo it proves a minor nonzero).  Backend quirks seen:
transposing an ``fmpq_mat`` with huge common denominators is very slow, so
rows are cleared to integers (:func:`integer_rows`) before any transpose.

Elsewhere exact matrices are opaque values of the types :data:`RationalMatrix`,
:data:`IntegerMatrix` (and scalars :data:`Rational`): other modules use only
their arithmetic operators, ``==``, ``.transpose()``, ``.rank()``, ``.inv()``,
``.nrows()`` and ``.ncols()``; building, converting, stacking, slicing,
reducing modulo p and kernels go through the functions here.

Float helpers state their tolerance: the default rank tolerance is numpy's,
``σ_max · max(m, n) · ε``.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from fractions import Fraction
from math import gcd, lcm
from typing import TYPE_CHECKING, NamedTuple, TypeAlias, overload

import flint
import numpy as np
from scipy import sparse

if TYPE_CHECKING:  # pragma: no cover - typing only (sympy is imported only by its backend)
    from sympy.polys.matrices import DomainMatrix

__all__ = [
    "PRIME",
    "BACKENDS",
    "Rational",
    "RationalMatrix",
    "IntegerMatrix",
    "ModularMatrix",
    "Kernel",
    "rational",
    "fmpq_matrix",
    "integer_matrix",
    "zero_integer_matrix",
    "fraction_of",
    "fractions_of",
    "fractions_over",
    "matmul_mod_p",
    "sparse_mod_p",
    "rows_of",
    "hstack",
    "column_stack",
    "vstack_integer",
    "vstack_rational",
    "rational_rows",
    "rational_columns",
    "submatrix",
    "integer_step",
    "integer_inverse",
    "integer_hstack",
    "scale_rows",
    "clear_denominators",
    "is_zero",
    "integer_kernel",
    "integer_rows",
    "stack_integer_rows",
    "mod_p",
    "mod_p_vector",
    "residues_mod_p",
    "rank_mod_p",
    "pivots_mod_p",
    "rank",
    "pivots",
    "solve_rows",
    "SMALL_PRIMES",
    "EchelonMod",
    "sparse_fmpq_matrix",
    "sparse_residues",
    "solve",
    "float_rank",
    "float_tolerance",
    "fraction_rows",
    "integer_form",
    "rational_over",
    "padded_rows",
    "fraction_table",
    "SparseInteger",
    "product_mod_p",
    "nmod_to_numpy",
    "minor_rank_mod_p",
    "FreeColumnEchelonMod",
    "BlockEchelonMod",
    "primitive_kernel",
    "primes_below",
    "integer_matrix_of",
    "integer_entries",
    "as_rational",
    "rational_submatrix_columns",
    "fractions_of_rows",
    "SparseBlockEchelonMod",
    "earliest_columns_mod_p",
    "integer_matrix_of_sparse_rows",
]

#: A modulus for certificates (nonzero minors): the largest prime below 2**62.
PRIME = (1 << 62) - 57

#: Primes below 2**26 for :class:`EchelonMod`: int64 products of two residues stay
#: below 2**52, so sums of up to 2048 of them cannot overflow.
SMALL_PRIMES = (67108859, 67108837, 67108819)

#: Exact backends :func:`rank`, :func:`pivots` and :func:`solve_rows` accept; ``flint`` is the default.
BACKENDS = ("flint", "sympy", "fraction")

#: The exact backend's types, for annotations outside this module.
Rational: TypeAlias = flint.fmpq
RationalMatrix: TypeAlias = flint.fmpq_mat
IntegerMatrix: TypeAlias = flint.fmpz_mat
ModularMatrix: TypeAlias = flint.nmod_mat


class Kernel(NamedTuple):
    """An exact right kernel: ``basis`` (n x nullity) spans every x with A x = 0."""

    basis: IntegerMatrix
    nullity: int


def rational(x: Fraction | int) -> Rational:
    """The backend's exact rational equal to ``x``."""
    if isinstance(x, Fraction):
        return flint.fmpq(x.numerator, x.denominator)
    return flint.fmpq(x)


def fraction_of(x: Rational | flint.fmpz) -> Fraction:
    """A Fraction equal to one backend scalar (fmpq or fmpz)."""
    if isinstance(x, flint.fmpz):
        return Fraction(int(x))
    return _fraction(int(x.p), int(x.q))


def fmpq_matrix(
    rows: Sequence[Sequence[Fraction | int | Rational | flint.fmpz]], ncols: int | None = None
) -> RationalMatrix:
    """An exact rational matrix from rows of Fractions, ints or backend scalars.

    ``ncols`` gives the width when there are no rows.  Backend rationals and
    integers (as :func:`rows_of` returns them) are taken as they are, without conversion.
    """
    n = len(rows)
    m = len(rows[0]) if n else (ncols or 0)
    flat = [flint.fmpq(x.numerator, x.denominator) if isinstance(x, Fraction) else x for row in rows for x in row]
    return flint.fmpq_mat(n, m, flat)


def integer_matrix(rows: Sequence[Sequence[int | flint.fmpz]], ncols: int | None = None) -> IntegerMatrix:
    """An exact integer matrix from rows of ints (``ncols`` gives the width when there are no rows)."""
    n = len(rows)
    m = len(rows[0]) if n else (ncols or 0)
    return flint.fmpz_mat(n, m, [x for row in rows for x in row])


def _coprime_fraction() -> Callable[[int, int], Fraction]:
    # flint's rationals are already in lowest terms: building the Fraction without
    # Python's gcd and argument checks (what Python 3.12's private
    # ``Fraction._from_coprime_ints`` does) halves the conversion time of a PSR.
    if hasattr(Fraction, "_from_coprime_ints"):  # Python >= 3.12
        return Fraction._from_coprime_ints  # type: ignore[attr-defined]
    new = object.__new__

    def make(p: int, q: int) -> Fraction:
        f = new(Fraction)
        f._numerator = p  # type: ignore[attr-defined]
        f._denominator = q  # type: ignore[attr-defined]
        return f

    return make


_fraction = _coprime_fraction()


def zero_integer_matrix(nrows: int, ncols: int) -> IntegerMatrix:
    """An ``nrows`` x ``ncols`` integer matrix of zeros (entries can then be set: ``m[i, j] = x``)."""
    return flint.fmpz_mat(nrows, ncols)


def fractions_of(matrix: RationalMatrix) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions from an exact rational matrix."""
    make = _fraction
    return tuple(tuple(make(int(x.p), int(x.q)) for x in row) for row in matrix.table())


def fractions_over(numerators: IntegerMatrix, denominator: int) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions ``numerators / denominator`` (reduced once, by flint)."""
    if numerators.nrows() == 0 or numerators.ncols() == 0:
        return tuple(() for _ in range(numerators.nrows()))
    return fractions_of(flint.fmpq_mat(numerators) / denominator)


@overload
def rows_of(matrix: RationalMatrix) -> list[list[Rational]]: ...


@overload
def rows_of(matrix: IntegerMatrix) -> list[list[flint.fmpz]]: ...


def rows_of(matrix: RationalMatrix | IntegerMatrix) -> list[list[Rational]] | list[list[flint.fmpz]]:
    """The entries of an exact matrix, row by row, as backend scalars (no conversion)."""
    return matrix.table()


def hstack(blocks: Sequence[RationalMatrix]) -> RationalMatrix:
    """Blocks with the same number of rows, side by side (each block's entries read once)."""
    rows = blocks[0].nrows()
    tables = [block.table() for block in blocks]
    flat = [x for i in range(rows) for table in tables for x in table[i]]
    return flint.fmpq_mat(rows, sum(b.ncols() for b in blocks), flat)


def column_stack(columns: Sequence[RationalMatrix], nrows: int) -> RationalMatrix:
    """``nrows`` x 1 column vectors side by side, as one ``nrows`` x len(columns) matrix."""
    tables = [c.entries() for c in columns]
    k = len(columns)
    return flint.fmpq_mat(nrows, k, [tables[j][i] for i in range(nrows) for j in range(k)])


def vstack_integer(rows: Sequence[IntegerMatrix], ncols: int) -> IntegerMatrix:
    """1 x ``ncols`` integer row vectors stacked into one matrix."""
    return flint.fmpz_mat(len(rows), ncols, [x for row in rows for x in row.entries()])


def vstack_rational(rows: Sequence[RationalMatrix], ncols: int) -> RationalMatrix:
    """1 x ``ncols`` rational row vectors stacked into one matrix."""
    if not rows:
        return flint.fmpq_mat(0, ncols)
    return flint.fmpq_mat(len(rows), ncols, [x for v in rows for x in v.entries()])


def rational_rows(numerators: Sequence[IntegerMatrix], denominators: Sequence[int], ncols: int) -> RationalMatrix:
    """Integer row vectors, each divided by its own denominator, as one rational matrix."""
    if not numerators:
        return flint.fmpq_mat(0, ncols)
    return flint.fmpq_mat(
        len(numerators), ncols, [flint.fmpq(x, d) for row, d in zip(numerators, denominators) for x in row.entries()]
    )


def rational_columns(numerators: IntegerMatrix, denominators: Sequence[int]) -> RationalMatrix:
    """An integer matrix with column j divided by ``denominators[j]``, as a rational matrix."""
    n, k = numerators.nrows(), numerators.ncols()
    table = numerators.table()
    return flint.fmpq_mat(n, k, [flint.fmpq(table[i][j], denominators[j]) for i in range(n) for j in range(k)])


def scale_rows(matrix: IntegerMatrix, factors: Sequence[int]) -> IntegerMatrix:
    """Row i of an integer matrix times ``factors[i]``."""
    table = matrix.table()
    return flint.fmpz_mat(matrix.nrows(), matrix.ncols(), [x * f for row, f in zip(table, factors) for x in row])


def integer_hstack(blocks: Sequence[IntegerMatrix]) -> IntegerMatrix:
    """Integer matrices with the same number of rows, side by side."""
    tables = [b.table() for b in blocks]
    rows = blocks[0].nrows()
    return flint.fmpz_mat(rows, sum(b.ncols() for b in blocks), [x for i in range(rows) for t in tables for x in t[i]])


def integer_inverse(matrix: IntegerMatrix) -> tuple[IntegerMatrix, int]:
    """``(A, d)`` with ``matrix^{-1} == A / d`` (d > 0, A integer); the matrix must be invertible."""
    numerators, denominator = flint.fmpq_mat(matrix).inv().numer_denom()
    return numerators, int(denominator)


def integer_step(n: int, entries: Sequence[tuple[int, int, Fraction]]) -> tuple[IntegerMatrix, int]:
    """``(S, d)`` with ``S / d`` the sparse rational n x n matrix of ``(row, col, value)`` entries."""
    denominator = lcm(*(v.denominator for _, _, v in entries)) if entries else 1
    return integer_entries(n, n, ((i, j, v.numerator * (denominator // v.denominator)) for i, j, v in entries)), denominator


def integer_matrix_of(n_rows: int, n_cols: int, flat: Sequence[int | flint.fmpz]) -> IntegerMatrix:
    """An integer matrix from its entries row by row."""
    return flint.fmpz_mat(n_rows, n_cols, flat)


def integer_entries(n_rows: int, n_cols: int, entries: Iterable[tuple[int, int, int]]) -> IntegerMatrix:
    """A dense integer matrix from its nonzero ``(row, col, value)`` entries."""
    out = flint.fmpz_mat(n_rows, n_cols)
    for i, j, x in entries:
        out[i, j] = x
    return out


def submatrix(matrix: IntegerMatrix, rows: Sequence[int], cols: Sequence[int] | None = None) -> IntegerMatrix:
    """The given rows (and columns, default all) of an integer matrix, in the given order
    (a new matrix: a plain copy when they are all the rows in order, as a full-rank core's)."""
    if cols is None:
        if len(rows) == matrix.nrows() and list(rows) == list(range(matrix.nrows())):
            return flint.fmpz_mat(matrix)
        table = matrix.table()
        return flint.fmpz_mat(len(rows), matrix.ncols(), [x for i in rows for x in table[i]])
    return flint.fmpz_mat(len(rows), len(cols), [matrix[i, j] for i in rows for j in cols])


def as_rational(matrix: IntegerMatrix) -> RationalMatrix:
    """An integer matrix as an exact rational matrix (for ``rref``, solves, divisions)."""
    return flint.fmpq_mat(matrix)


def rational_submatrix_columns(matrix: RationalMatrix, cols: Sequence[int]) -> RationalMatrix:
    """The given columns of a rational matrix, in the given order."""
    table = matrix.table()
    return flint.fmpq_mat(matrix.nrows(), len(cols), [row[j] for row in table for j in cols])


def clear_denominators(matrix: RationalMatrix) -> tuple[IntegerMatrix, int]:
    """``(N, d)`` with ``matrix == N / d``: integer numerators over the least common denominator."""
    numerators, denominator = matrix.numer_denom()
    return numerators, int(denominator)


def is_zero(matrix: RationalMatrix | IntegerMatrix) -> bool:
    """Whether every entry is exactly zero."""
    if isinstance(matrix, flint.fmpz_mat):
        return matrix.is_zero()
    return not any(x != 0 for x in matrix.entries())  # fmpq_mat has no is_zero()


def integer_kernel(matrix: IntegerMatrix) -> Kernel:
    """The exact right kernel of an integer matrix, by fraction-free elimination.

    Its columns are independent by construction; a caller that needs a proof
    checks ``rank_mod_p(kernel.basis) == kernel.nullity`` and ``matrix * basis == 0``.

    >>> a = integer_matrix([[1, 2, 3]])
    >>> kernel = integer_kernel(a)
    >>> kernel.nullity, kernel.basis.nrows(), kernel.basis.ncols(), is_zero(a * kernel.basis)
    (2, 3, 2, True)
    """
    padded, nullity = matrix.nullspace()  # n x n, the kernel in its first `nullity` columns
    flat = [x for row in padded.tolist() for x in row[:nullity]]
    return Kernel(flint.fmpz_mat(padded.nrows(), nullity, flat), nullity)


def _primitive(values: Sequence[Fraction]) -> list[int]:
    denominator = lcm(*(v.denominator for v in values)) if values else 1
    ints = [int(v * denominator) for v in values]
    g = 0
    for x in ints:
        g = gcd(g, x)
    return [x // g for x in ints] if g > 1 else ints


def integer_rows(rows: Sequence[Sequence[Fraction]]) -> IntegerMatrix:
    """Each row scaled by a positive rational to a primitive integer row (same row space)."""
    ints = [_primitive(list(row)) for row in rows]
    ncols = len(rows[0]) if rows else 0
    return flint.fmpz_mat(len(ints), ncols, [x for row in ints for x in row])


def stack_integer_rows(vectors: Sequence[RationalMatrix], ncols: int) -> IntegerMatrix:
    """Stack 1 x n rational row vectors, each scaled by its common denominator
    to an integer row (same row space), without leaving flint."""
    entries = [x for v in vectors for x in v.numer_denom()[0].entries()]
    return flint.fmpz_mat(len(vectors), ncols, entries)


def mod_p_vector(values: Sequence[Fraction], p: int = PRIME) -> list[int]:
    """Residues of Fractions modulo ``p`` (denominators must be prime to ``p``)."""
    return [(v.numerator % p) * pow(v.denominator, -1, p) % p for v in values]


def mod_p(rows: Sequence[Sequence[Fraction]] | IntegerMatrix, p: int = PRIME) -> ModularMatrix:
    """An ``nmod_mat`` of the residues of a rational (or integer) matrix."""
    if isinstance(rows, flint.fmpz_mat):
        return flint.nmod_mat(rows, p)
    n = len(rows)
    m = len(rows[0]) if n else 0
    return flint.nmod_mat(n, m, [r for row in rows for r in mod_p_vector(row, p)], p)


def residues_mod_p(matrix: IntegerMatrix, p: int) -> np.ndarray:
    """The residues in [0, p) of an integer matrix, as an int64 array of its shape."""
    if not 1 < p < 1 << 63:
        raise ValueError(f"p must be a prime below 2**63 for int64 residues, got {p}")
    flat = np.array([int(x) for x in flint.nmod_mat(matrix, p).entries()], dtype=np.int64)
    return flat.reshape(matrix.nrows(), matrix.ncols())


def rank_mod_p(matrix: IntegerMatrix, p: int = PRIME) -> int:
    """The rank of an integer matrix modulo ``p``: a lower bound on its rank over Q."""
    return flint.nmod_mat(matrix, p).rank()


def matmul_mod_p(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """``a @ b mod p`` for int64 residues below ``p`` < 2**26, exactly, through float64 BLAS.

    ``a`` is split into 13-bit halves, so every product is below 2**39 and every
    sum of up to 2**14 of them is an integer float64 holds exactly; longer inner
    dimensions are split into blocks.
    """
    if not 1 < p < 1 << 26:
        raise ValueError(f"p must be a prime below 2**26, got {p}")
    inner = a.shape[1]
    if inner > 1 << 14:
        out = np.zeros((a.shape[0], b.shape[1]), dtype=np.int64)
        for k in range(0, inner, 1 << 14):
            out = (out + matmul_mod_p(a[:, k : k + (1 << 14)], b[k : k + (1 << 14)], p)) % p
        return out
    bf = b.astype(np.float64)
    high = (((a >> 13).astype(np.float64) @ bf).astype(np.int64) % p) << 13
    low = (a & 8191).astype(np.float64) @ bf
    return (high + low.astype(np.int64)) % p


def sparse_mod_p(rows: np.ndarray, matrix: sparse.csr_matrix, p: int) -> np.ndarray:
    """``rows @ matrix mod p`` for int64 residues below ``p`` < 2**26 and a sparse
    residue matrix with at most 2048 nonzeros per column (int64 sums cannot overflow)."""
    return np.asarray((matrix.T @ rows.T).T) % p


def pivots_mod_p(matrix: ModularMatrix) -> list[int]:
    """Indices of the earliest linearly independent *columns* modulo p (the rref pivots).

    For rows, pass the transpose.  Greedy earliest-first: column j is a pivot
    iff it is independent of columns 0..j-1.
    """
    reduced, rank_ = matrix.rref()
    if rank_ == 0:
        return []
    ncols = matrix.ncols()
    entries = reduced.entries()
    pivots = []
    col = 0
    for i in range(rank_):
        row = i * ncols
        while int(entries[row + col]) == 0:
            col += 1
        pivots.append(col)
        col += 1
    return pivots


def sparse_fmpq_matrix(n_rows: int, n_cols: int, entries: Sequence[tuple[int, int, Fraction]]) -> RationalMatrix:
    """An ``fmpq_mat`` from its nonzero ``(row, col, value)`` entries (fast for sparse models)."""
    denominator = lcm(*(v.denominator for _, _, v in entries)) if entries else 1
    numerators = flint.fmpz_mat(n_rows, n_cols)
    for i, j, v in entries:
        numerators[i, j] = v.numerator * (denominator // v.denominator)
    return flint.fmpq_mat(numerators) / denominator


def sparse_residues(n_rows: int, n_cols: int, entries: Sequence[tuple[int, int, Fraction]], p: int) -> np.ndarray:
    """The residues modulo ``p`` (< 2**31) of a sparse rational matrix, as int64."""
    out = np.zeros((n_rows, n_cols), dtype=np.int64)
    for i, j, v in entries:
        out[i, j] = (v.numerator % p) * pow(v.denominator, -1, p) % p
    return out


class EchelonMod:
    """A growing basis of row vectors modulo a prime ``p`` < 2**26, in reduced echelon form.

    :meth:`absorb` adds, in order, every row of a block that is independent of
    the basis and of the rows before it (greedy earliest-first), with numpy
    int64 arithmetic.  It only *chooses*; exactness is certified elsewhere.
    """

    def __init__(self, n: int, p: int) -> None:
        if not 2 < p < 1 << 26:
            raise ValueError(f"p must be a prime below 2**26, got {p}")
        self.p = p
        self.rows = np.zeros((0, n), dtype=np.int64)
        self.pivots: list[int] = []

    @property
    def size(self) -> int:
        return len(self.pivots)

    #: Rows eliminated one pivot at a time before the rest of the block is reduced
    #: by one matrix product against the new pivots (blocked elimination).
    CHUNK = 32

    def absorb(self, block: np.ndarray) -> list[int]:
        """Indices of the rows of ``block`` (residues, int64) that extend the basis.

        Greedy earliest-first: a row is chosen iff it is independent of the basis
        and of the rows before it.  The block is processed in chunks; each chunk's
        new pivots reduce the remaining rows in one exact product (:func:`matmul_mod_p`).
        """
        p = self.p
        work = block if block.size == 0 or (block.min() >= 0 and block.max() < p) else block % p
        if self.pivots:
            work = self._reduce(work, self.pivots, self.rows)
        index = np.arange(work.shape[0])
        chosen: list[int] = []
        n = work.shape[1]
        while len(self.pivots) < n and work.shape[0]:
            alive = work.any(axis=1)
            work, index = work[alive], index[alive]
            if not work.shape[0]:
                break
            chunk, work, chunk_index, index = work[: self.CHUNK].copy(), work[self.CHUNK :], index[: self.CHUNK], index[self.CHUNK :]
            new_rows: list[np.ndarray] = []
            new_pivots: list[int] = []
            for r in range(chunk.shape[0]):
                row = chunk[r]  # already reduced by this chunk's earlier pivots
                nonzero = np.flatnonzero(row)
                if nonzero.size == 0 or len(self.pivots) + len(new_pivots) == n:
                    continue
                j = int(nonzero[0])
                row = row * pow(int(row[j]), -1, p) % p
                below = chunk[r + 1 :]
                below -= np.outer(below[:, j], row) % p  # one update for all later rows
                below %= p
                new_rows.append(row)
                new_pivots.append(j)
                chosen.append(int(chunk_index[r]))
            if not new_pivots:
                continue
            pivots_block = np.array(new_rows, dtype=np.int64)
            # back-substitute so each pivot row is zero at the other new pivots (reduced form)
            for k in range(len(new_rows) - 1, 0, -1):
                above = pivots_block[:k]
                above -= np.outer(above[:, new_pivots[k]], pivots_block[k]) % p
                above %= p
            if self.pivots:
                self.rows = (self.rows - matmul_mod_p(self.rows[:, new_pivots], pivots_block, p)) % p
            self.rows = np.vstack([self.rows, pivots_block])
            self.pivots.extend(new_pivots)
            if work.shape[0]:
                work = self._reduce(work, new_pivots, pivots_block)
        return chosen

    def _reduce(self, work: np.ndarray, pivots: list[int], rows: np.ndarray) -> np.ndarray:
        """``work - work[:, pivots] · rows`` mod p: the candidates reduced by basis rows."""
        return (work - matmul_mod_p(work[:, pivots], rows, self.p)) % self.p


def _check_backend(backend: str) -> None:
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")


def _sympy_matrix(rows: Sequence[Sequence[Fraction]]) -> DomainMatrix:
    from sympy.polys.domains import QQ
    from sympy.polys.matrices import DomainMatrix

    return DomainMatrix([[QQ(x.numerator, x.denominator) for x in row] for row in rows], (len(rows), len(rows[0])), QQ)


def rank(rows: Sequence[Sequence[Fraction]], *, backend: str = "flint") -> int:
    """Exact rank of a rational matrix, by the chosen backend (all agree; flint is fastest)."""
    _check_backend(backend)
    if not rows or not rows[0]:
        return 0
    if backend == "flint":
        return integer_rows(rows).rank()
    if backend == "sympy":
        return len(_sympy_matrix(rows).rref()[1])
    return len(_fraction_rref(rows)[1])


def pivots(rows: Sequence[Sequence[Fraction]], *, backend: str = "flint") -> list[int]:
    """The earliest linearly independent columns of a rational matrix, exactly (rref pivots)."""
    _check_backend(backend)
    if not rows or not rows[0]:
        return []
    if backend == "flint":
        reduced, _denominator, rank_ = integer_rows(rows).rref()
        table = reduced.table()
        return [next(j for j, x in enumerate(table[i]) if x != 0) for i in range(rank_)]
    if backend == "sympy":
        return list(_sympy_matrix(rows).rref()[1])
    return _fraction_rref(rows)[1]


def solve_rows(
    a: Sequence[Sequence[Fraction]], b: Sequence[Sequence[Fraction]], *, backend: str = "flint"
) -> tuple[tuple[Fraction, ...], ...]:
    """X with A X = B exactly (A square, invertible), as rows of Fractions, by the chosen backend."""
    _check_backend(backend)
    if backend == "flint":
        return fractions_of(solve(fmpq_matrix(a), fmpq_matrix(b)))
    if backend == "sympy":
        from sympy.polys.matrices.exceptions import DMNonInvertibleMatrixError

        try:
            x = _sympy_matrix(a).lu_solve(_sympy_matrix(b)).to_Matrix()
        except DMNonInvertibleMatrixError:
            raise ZeroDivisionError("singular matrix in solve_rows()") from None
        return tuple(tuple(Fraction(int(v.p), int(v.q)) for v in x.row(i)) for i in range(x.rows))
    n = len(a)
    augmented = [list(map(Fraction, ra)) + list(map(Fraction, rb)) for ra, rb in zip(a, b)]
    reduced, found = _fraction_rref(augmented)
    if found[:n] != list(range(n)):
        raise ZeroDivisionError("singular matrix in solve_rows()")
    return tuple(tuple(row[n:]) for row in reduced[:n])


def _fraction_rref(rows: Sequence[Sequence[Fraction]]) -> tuple[list[list[Fraction]], list[int]]:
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


def solve(a: RationalMatrix, b: RationalMatrix) -> RationalMatrix:
    """X with A X = B exactly (A square, invertible), by Dixon's p-adic lifting."""
    return a.solve(b, algorithm="dixon")  # type: ignore[call-arg]  # the stubs lack ``algorithm``


def float_tolerance(singular_values: np.ndarray, shape: tuple[int, int]) -> float:
    """numpy's default rank tolerance: σ_max · max(m, n) · ε(float64)."""
    if singular_values.size == 0:
        return 0.0
    return float(singular_values.max() * max(shape) * np.finfo(np.float64).eps)


def float_rank(matrix: np.ndarray, *, tol: float | None = None) -> int:
    """Rank by SVD: singular values above ``tol`` (default :func:`float_tolerance`)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    if matrix.size == 0:
        return 0
    sv = np.linalg.svd(matrix, compute_uv=False)
    threshold = float_tolerance(sv, matrix.shape) if tol is None else tol
    return int((sv > threshold).sum())


_ZERO = Fraction(0)


def fraction_rows(numerators: IntegerMatrix, denominator: int) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions ``numerators / denominator`` (``denominator`` > 0), each reduced
    by one integer gcd; zeros share one object.  Faster than :func:`fractions_over`
    when most entries are zero or small."""
    return fractions_of_rows(numerators.table(), denominator)


def fractions_of_rows(rows: Iterable[Sequence[flint.fmpz | int]], denominator: int) -> tuple[tuple[Fraction, ...], ...]:
    """:func:`fraction_rows` of integer rows already read out of a matrix (e.g. a slice of
    its ``table()``)."""
    make = _fraction
    zero = _ZERO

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


def integer_form(rows: Sequence[Sequence[Fraction]], ncols: int) -> tuple[IntegerMatrix, int]:
    """``(N, d)`` with ``rows == N / d`` exactly: integer numerators over the least common
    denominator, straight from Fractions (no rational matrix is formed)."""
    dens = {x.denominator for row in rows for x in row}
    d = lcm(*dens) if dens else 1
    factor = {q: d // q for q in dens}
    flat = [x.numerator * factor[x.denominator] if x else 0 for row in rows for x in row]
    return flint.fmpz_mat(len(rows), ncols, flat), d


def rational_over(numerators: IntegerMatrix, denominator: int) -> RationalMatrix:
    """``numerators / denominator`` as an exact rational matrix, each entry in lowest terms."""
    return flint.fmpq_mat(numerators) / denominator


def padded_rows(numerators: IntegerMatrix, nrows: int) -> IntegerMatrix:
    """An integer matrix with zero rows below it, ``nrows`` rows in all (entries stay in flint)."""
    extra = (nrows - numerators.nrows()) * numerators.ncols()
    return flint.fmpz_mat(nrows, numerators.ncols(), numerators.entries() + [0] * extra)


def fraction_table(matrix: RationalMatrix) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions from an exact rational matrix (as :func:`fractions_of`), its
    zeros sharing one object: most entries of a PSR's M_ao are zero."""
    make = _fraction
    zero = _ZERO
    return tuple(tuple([make(int(x.p), int(x.q)) if x else zero for x in row]) for row in matrix.table())


class SparseInteger:
    """An exact integer matrix stored by its nonzero ``(row, col, value)`` entries, for
    products with dense integer rows and matrices without forming it densely.

    Large POMDPs have step matrices with a few nonzeros per row (the 870-state Tag
    problem: 10 thousand over all 150 of them, against 114 million dense entries):
    a product costs its nonzeros times the other side's columns, in Python integers.
    """

    __slots__ = ("n_rows", "n_cols", "entries", "_by_row")

    def __init__(self, n_rows: int, n_cols: int, entries: Sequence[tuple[int, int, int]]) -> None:
        self.n_rows, self.n_cols = n_rows, n_cols
        self.entries = tuple((i, j, int(x)) for i, j, x in entries if x)
        self._by_row: list[list[tuple[int, int]]] | None = None

    @classmethod
    def from_fractions(cls, n_rows: int, n_cols: int, entries: Sequence[tuple[int, int, Fraction]]) -> tuple[SparseInteger, int]:
        """``(S, d)`` with ``S / d`` the sparse rational matrix of ``(row, col, value)`` entries."""
        denominator = lcm(*(v.denominator for _, _, v in entries)) if entries else 1
        return cls(n_rows, n_cols, [(i, j, v.numerator * (denominator // v.denominator)) for i, j, v in entries]), denominator

    def transpose(self) -> SparseInteger:
        return SparseInteger(self.n_cols, self.n_rows, sorted((j, i, x) for i, j, x in self.entries))

    def row_sums(self) -> IntegerMatrix:
        """``S 1`` as a 1 x n_rows row."""
        out = [0] * self.n_rows
        for i, _, x in self.entries:
            out[i] += x
        return flint.fmpz_mat(1, self.n_rows, out)

    def left(self, row: IntegerMatrix) -> IntegerMatrix:
        """``row S`` for a 1 x n_rows integer row."""
        v = row.entries()
        out: list[flint.fmpz | int] = [0] * self.n_cols
        for i, j, x in self.entries:
            vi = v[i]
            if vi:
                out[j] += vi * x
        return flint.fmpz_mat(1, self.n_cols, out)

    def left_sparse(self, row: dict[int, int]) -> dict[int, int]:
        """``row S`` for a sparse row ``{index: value}`` (nonzeros only), as one: the cost is
        the row's nonzeros times the nonzeros of S in their rows."""
        by_row = self._by_row
        if by_row is None:
            by_row = self._by_row = [[] for _ in range(self.n_rows)]
            for i, j, x in self.entries:
                by_row[i].append((j, x))
        out: dict[int, int] = {}
        for i, v in row.items():
            for j, x in by_row[i]:
                out[j] = out.get(j, 0) + v * x
        return {j: x for j, x in out.items() if x}

    def times(self, matrix: IntegerMatrix) -> IntegerMatrix:
        """``S M`` for a dense n_cols x k integer matrix (rows of M combined, one per nonzero)."""
        k = matrix.ncols()
        table = matrix.table()
        out: list[list[flint.fmpz | int]] = [[0] * k for _ in range(self.n_rows)]
        for i, j, x in self.entries:
            target, source = out[i], table[j]
            for c in range(k):
                target[c] += x * source[c]
        return flint.fmpz_mat(self.n_rows, k, [x for row in out for x in row])

    def residues(self, p: int) -> sparse.csr_matrix:
        """The residues modulo ``p`` (< 2**31) as an int64 ``scipy.sparse`` CSR matrix."""
        rows = np.array([i for i, _, _ in self.entries], dtype=np.int64)
        cols = np.array([j for _, j, _ in self.entries], dtype=np.int64)
        vals = np.array([x % p for _, _, x in self.entries], dtype=np.int64)
        return sparse.csr_matrix((vals, (rows, cols)), shape=(self.n_rows, self.n_cols))

    def dense(self) -> IntegerMatrix:
        """The dense integer matrix (small matrices and tests only)."""
        return integer_entries(self.n_rows, self.n_cols, self.entries)


def product_mod_p(a: IntegerMatrix, b_transposed: IntegerMatrix, p: int) -> ModularMatrix:
    """``a · bᵀ`` modulo ``p`` from the residues of both (never forming the exact product)."""
    return flint.nmod_mat(a, p) * flint.nmod_mat(b_transposed, p).transpose()


def nmod_to_numpy(matrix: ModularMatrix) -> np.ndarray:
    """The entries of an ``nmod_mat`` (modulus below 2**63) as an int64 array of its shape."""
    flat = np.array([int(x) for x in matrix.entries()], dtype=np.int64)
    return flat.reshape(matrix.nrows(), matrix.ncols())


def minor_rank_mod_p(matrix: ModularMatrix, rows: Sequence[int], cols: Sequence[int]) -> int:
    """The rank of the submatrix ``matrix[rows, cols]`` of an ``nmod_mat``, modulo its modulus."""
    entries = matrix.entries()
    width = matrix.ncols()
    picked = [int(entries[i * width + j]) for i in rows for j in cols]
    return flint.nmod_mat(len(rows), len(cols), picked, matrix.modulus()).rank()


class FreeColumnEchelonMod(EchelonMod):
    """:class:`EchelonMod` that reduces candidates on the free (non-pivot) columns only.

    The basis is kept in *reduced* echelon form, so a reduced candidate is exactly 0 at
    every pivot column: only the ``n - k`` other columns need the product, which costs
    ``k (n - k)`` per candidate instead of ``k n``.  Near a full basis (Tag: 870 of 870)
    most candidates are dependent and this is most of the discovery's time.  It chooses
    the same rows as :class:`EchelonMod` (same arithmetic, the skipped entries are zeros).
    """

    def _reduce(self, work: np.ndarray, pivots: list[int], rows: np.ndarray) -> np.ndarray:
        """``work - work[:, pivots] · rows`` mod p, for ``rows`` in reduced form on ``pivots``."""
        n = work.shape[1]
        mask = np.ones(n, dtype=bool)
        mask[self.pivots] = False  # every pivot so far, the new ones included
        free = np.flatnonzero(mask)
        out = np.zeros_like(work)
        if free.size:
            out[:, free] = (work[:, free] - matmul_mod_p(work[:, pivots], rows[:, free], self.p)) % self.p
        return out


def primitive_kernel(matrix: IntegerMatrix) -> Kernel:
    """:func:`integer_kernel` with each basis column divided by the gcd of its entries.

    The columns span the same space (each is scaled by a positive rational), and on
    structured models the entries shrink from thousands of bits to a few: the
    fraction-free kernel carries a minor of ``matrix`` in every column.

    >>> kernel = primitive_kernel(integer_matrix([[2, 4, 6]]))
    >>> kernel.nullity, sorted(abs(int(x)) for x in kernel.basis.entries())
    (2, [0, 0, 1, 1, 2, 3])
    """
    basis, nullity = integer_kernel(matrix)
    if nullity == 0:
        return Kernel(basis, 0)
    columns = []
    for column in basis.transpose().table():
        g = flint.fmpz_poly(column).content()
        columns.append(column if g <= 1 else [x // g for x in column])
    return Kernel(flint.fmpz_mat(columns).transpose(), nullity)


def primes_below(limit: int, count: int) -> list[int]:
    """The ``count`` largest primes below ``limit``, largest first (pairwise coprime
    moduli for a Chinese-remainder argument; primality is proven by flint)."""
    out: list[int] = []
    candidate = limit - 1
    while len(out) < count and candidate > 2:
        if flint.fmpz(candidate).is_prime():
            out.append(candidate)
        candidate -= 1
    if len(out) < count:
        raise ValueError(f"fewer than {count} primes below {limit}")
    return out


class BlockEchelonMod(EchelonMod):
    """:class:`EchelonMod` that finds a block's new pivots by recursive halving.

    The block is first reduced by the basis on the free (non-pivot) columns only (a
    reduced candidate is 0 at every pivot), then the earliest independent rows of its
    top half are found, the bottom half is reduced by them in one product, and its own
    are found; only blocks of :attr:`BASE` rows are eliminated a row at a time.  It
    chooses the same rows as :class:`EchelonMod` (greedy earliest-first is a property
    of the rows, not of the method), much faster when a block brings many pivots or
    the basis is nearly full.
    """

    #: Rows eliminated one at a time at the bottom of the recursion.
    BASE = 4

    def absorb(self, block: np.ndarray) -> list[int]:
        p = self.p
        n = block.shape[1]
        if block.shape[0] == 0 or len(self.pivots) == n:
            return []
        work = block if block.min() >= 0 and block.max() < p else block % p
        if self.pivots:
            mask = np.ones(n, dtype=bool)
            mask[self.pivots] = False
            free = np.flatnonzero(mask)
            work = self._reduce_free(work, free)
        else:
            free = np.arange(n)
        local, pivots, chosen = self._profile(work)
        if pivots:
            rows = np.zeros((len(pivots), n), dtype=np.int64)
            rows[:, free] = local  # zero at the old pivots, as every reduced candidate
            new_pivots = [int(free[j]) for j in pivots]
            if self.pivots:
                self.rows = (self.rows - _product_mod_p(self.rows[:, new_pivots], rows, p)) % p
            self.rows = np.vstack([self.rows, rows])
            self.pivots.extend(new_pivots)
        return chosen

    def _reduce_free(self, work: np.ndarray, free: np.ndarray) -> np.ndarray:
        """The block's residues reduced by the basis, on the free columns only."""
        return (work[:, free] - _product_mod_p(work[:, self.pivots], self.rows[:, free], self.p)) % self.p

    def _profile(self, work: np.ndarray) -> tuple[np.ndarray, list[int], list[int]]:
        """The earliest independent rows of ``work`` (already reduced by the basis):
        their reduced echelon rows, pivot columns (of ``work``) and indices."""
        p = self.p
        if work.shape[0] <= self.BASE:
            return self._eliminate(work.copy())
        alive = np.flatnonzero(work.any(axis=1))
        if alive.size == 0:
            return work[:0], [], []
        if alive.size < work.shape[0]:
            rows, pivots, chosen = self._profile(work[alive])
            return rows, pivots, [int(alive[i]) for i in chosen]
        half = work.shape[0] // 2
        top, pivots, chosen = self._profile(work[:half])
        bottom = work[half:]
        if len(pivots) == work.shape[1]:
            return top, pivots, chosen  # full: every later row is dependent
        if pivots:
            bottom = (bottom - _product_mod_p(bottom[:, pivots], top, p)) % p
        low, low_pivots, low_chosen = self._profile(bottom)
        if not low_pivots:
            return top, pivots, chosen
        if pivots:
            top = (top - _product_mod_p(top[:, low_pivots], low, p)) % p
        return np.vstack([top, low]), pivots + low_pivots, chosen + [half + i for i in low_chosen]

    def _eliminate(self, chunk: np.ndarray) -> tuple[np.ndarray, list[int], list[int]]:
        """:meth:`_profile` of a few rows, one at a time (``chunk`` is overwritten)."""
        p = self.p
        rows: list[np.ndarray] = []
        pivots: list[int] = []
        chosen: list[int] = []
        for r in range(chunk.shape[0]):
            row = chunk[r]  # already reduced by the earlier rows of the chunk
            nonzero = np.flatnonzero(row)
            if nonzero.size == 0:
                continue
            j = int(nonzero[0])
            row = row * pow(int(row[j]), -1, p) % p
            if r + 1 < chunk.shape[0]:
                below = chunk[r + 1 :]
                below -= np.outer(below[:, j], row) % p
                below %= p
            rows.append(row)
            pivots.append(j)
            chosen.append(r)
        if not rows:
            return chunk[:0], [], []
        out = np.array(rows)
        for k in range(len(rows) - 1, 0, -1):  # back-substitute: reduced at every pivot
            above = out[:k]
            above -= np.outer(above[:, pivots[k]], out[k]) % p
            above %= p
        return out, pivots, chosen


def _product_mod_p(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """``a @ b mod p`` for residues below ``p`` < 2**26: small products in int64 (exact:
    at most 2048 terms below 2**52 each), larger ones by :func:`matmul_mod_p`."""
    if a.shape[1] <= 2048 and a.shape[0] * a.shape[1] * b.shape[1] <= 1 << 16:
        return (a @ b) % p
    return matmul_mod_p(a, b, p)


def earliest_columns_mod_p(matrix: ModularMatrix) -> list[int]:
    """:func:`pivots_mod_p` (the earliest independent columns modulo p), reading the
    reduced form entry by entry: at most ``rank + ncols`` entries, never all of them.

    >>> earliest_columns_mod_p(flint.nmod_mat([[0, 2, 4, 1], [0, 1, 2, 3]], 7))
    [1, 3]
    """
    reduced, rank_ = matrix.rref()
    pivots: list[int] = []
    col = 0
    for i in range(rank_):
        while int(reduced[i, col]) == 0:
            col += 1
        pivots.append(col)
        col += 1
    return pivots


def integer_matrix_of_sparse_rows(rows: Sequence[dict[int, int]], ncols: int) -> IntegerMatrix:
    """Rows given as ``{column: value}`` (nonzeros only) stacked into one integer matrix,
    entry by entry when they are sparse (no dense list of zeros is converted).

    >>> integer_matrix_of_sparse_rows([{0: 2}, {}, {1: -3, 2: 5}], 3).tolist()
    [[2, 0, 0], [0, 0, 0], [0, -3, 5]]
    """
    k = len(rows)
    if sum(len(row) for row in rows) * 8 < k * ncols:
        out = flint.fmpz_mat(k, ncols)
        for i, row in enumerate(rows):
            for j, x in row.items():
                out[i, j] = x
        return out
    flat: list[int] = [0] * (k * ncols)
    for i, row in enumerate(rows):
        base = i * ncols
        for j, x in row.items():
            flat[base + j] = x
    return flint.fmpz_mat(k, ncols, flat)


class SparseBlockEchelonMod(BlockEchelonMod):
    """:class:`BlockEchelonMod` that reduces a *sparse* block by the basis with a sparse
    product: ``block[:, pivots] · rows[:, free]`` costs the block's nonzeros at the pivot
    columns times ``n - k``, not ``k (n - k)`` per row (Tag's candidates have ~25 nonzeros
    of 870).  Dense blocks are reduced as :class:`BlockEchelonMod` does; the arithmetic is
    the same exact residue arithmetic, so it chooses the same rows.
    """

    #: A block whose nonzeros at the pivot columns are below this fraction is sparse.
    SPARSE = 1 / 8
    #: Most nonzeros of a row in the sparse product: int64 sums of at most 2**11
    #: products below 2**52 cannot overflow.
    MAX_ROW_NONZEROS = 1 << 11

    def _reduce_free(self, work: np.ndarray, free: np.ndarray) -> np.ndarray:
        at_pivots = work[:, self.pivots]
        counts = np.count_nonzero(at_pivots, axis=1)
        if counts.sum() >= self.SPARSE * at_pivots.size or counts.max() > self.MAX_ROW_NONZEROS:
            return super()._reduce_free(work, free)
        product = np.asarray(sparse.csr_matrix(at_pivots) @ self.rows[:, free])
        return (work[:, free] - product % self.p) % self.p
