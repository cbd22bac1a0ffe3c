"""Linear algebra over the rationals, modulo a prime, and in float64 — the one module
that knows the exact backend.

Exact work uses python-flint (``fmpq_mat``/``fmpz_mat``/``nmod_mat``): on this
problem's matrices it is 10-100x faster than sympy's ``DomainMatrix`` and
than ``fractions.Fraction`` elimination (``benchmarks/bench_linalg.py``).  Those two
stay selectable in :func:`rank` only so the benchmark and the backend-parametrised
tests can compare them.

Modular arithmetic (:data:`PRIME`, a 62-bit prime) is used to *choose* bases
fast; every choice that matters is then *certified* exactly: a matrix with
full rank modulo p has full rank over Q (a nonzero minor mod p is nonzero),
and dependence is always proven with exact integer products.  Backend quirks
seen: transposing an ``fmpq_mat`` with huge common denominators is very slow,
so rows are cleared to integers (:func:`integer_rows`) before any transpose.

Float helpers state their tolerance: the default rank tolerance is numpy's,
``σ_max · max(m, n) · ε``.
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from math import gcd, lcm

import flint
import numpy as np

__all__ = [
    "PRIME",
    "BACKENDS",
    "fmpq_matrix",
    "fractions_of",
    "hstack",
    "integer_rows",
    "integer_columns",
    "stack_integer_rows",
    "mod_p",
    "mod_p_vector",
    "pivots_mod_p",
    "rank",
    "SMALL_PRIMES",
    "EchelonMod",
    "sparse_fmpq_matrix",
    "sparse_residues",
    "solve",
    "float_rank",
    "float_tolerance",
]

#: The modulus used to choose bases: the largest prime below 2**62.
PRIME = (1 << 62) - 57

#: Primes below 2**26 for :class:`EchelonMod`: int64 products of two residues stay
#: below 2**52, so sums of up to 2048 of them cannot overflow.
SMALL_PRIMES = (67108859, 67108837, 67108819)

#: Exact backends :func:`rank` accepts; ``flint`` is the default.
BACKENDS = ("flint", "sympy", "fraction")


def fmpq_matrix(rows: Sequence[Sequence[Fraction]], ncols: int | None = None) -> flint.fmpq_mat:
    """An ``fmpq_mat`` from rows of Fractions (or ints)."""
    n = len(rows)
    m = len(rows[0]) if n else (ncols or 0)
    flat = [flint.fmpq(x.numerator, x.denominator) if isinstance(x, Fraction) else flint.fmpq(x) for row in rows for x in row]
    return flint.fmpq_mat(n, m, flat)


def hstack(blocks: Sequence[flint.fmpq_mat]) -> flint.fmpq_mat:
    """Blocks with the same number of rows, side by side."""
    rows = blocks[0].nrows()
    table = [[x for block in blocks for x in block.table()[i]] for i in range(rows)]
    return flint.fmpq_mat(rows, sum(b.ncols() for b in blocks), [x for row in table for x in row])


def fractions_of(matrix: flint.fmpq_mat) -> tuple[tuple[Fraction, ...], ...]:
    """Rows of Fractions from an ``fmpq_mat``."""
    return tuple(tuple(Fraction(int(x.p), int(x.q)) for x in row) for row in matrix.tolist())


def _primitive(values: Sequence[Fraction]) -> list[int]:
    denominator = lcm(*(v.denominator for v in values)) if values else 1
    ints = [int(v * denominator) for v in values]
    g = 0
    for x in ints:
        g = gcd(g, x)
    return [x // g for x in ints] if g > 1 else ints


def integer_rows(rows: Sequence[Sequence[Fraction]]) -> flint.fmpz_mat:
    """Each row scaled by a positive rational to a primitive integer row (same row space)."""
    ints = [_primitive(list(row)) for row in rows]
    ncols = len(rows[0]) if rows else 0
    return flint.fmpz_mat(len(ints), ncols, [x for row in ints for x in row])


def stack_integer_rows(vectors: Sequence[flint.fmpq_mat], ncols: int) -> flint.fmpz_mat:
    """Stack 1 x n rational row vectors, each scaled by its common denominator
    to an integer row (same row space), without leaving flint."""
    entries = [x for v in vectors for x in v.numer_denom()[0].entries()]
    return flint.fmpz_mat(len(vectors), ncols, entries)


def integer_columns(columns: Sequence[Sequence[Fraction]]) -> flint.fmpz_mat:
    """The given vectors, each scaled to a primitive integer vector, as the *columns* of a matrix."""
    ints = [_primitive(list(col)) for col in columns]
    nrows = len(columns[0]) if columns else 0
    return flint.fmpz_mat(nrows, len(ints), [ints[j][i] for i in range(nrows) for j in range(len(ints))])


def mod_p_vector(values: Sequence[Fraction], p: int = PRIME) -> list[int]:
    """Residues of Fractions modulo ``p`` (denominators must be prime to ``p``)."""
    return [(v.numerator % p) * pow(v.denominator, -1, p) % p for v in values]


def mod_p(rows: Sequence[Sequence[Fraction]] | flint.fmpz_mat, p: int = PRIME) -> flint.nmod_mat:
    """An ``nmod_mat`` of the residues of a rational (or integer) matrix."""
    if isinstance(rows, flint.fmpz_mat):
        return flint.nmod_mat(rows.nrows(), rows.ncols(), [int(x) % p for x in rows.entries()], p)
    n = len(rows)
    m = len(rows[0]) if n else 0
    return flint.nmod_mat(n, m, [r for row in rows for r in mod_p_vector(row, p)], p)


def pivots_mod_p(matrix: flint.nmod_mat) -> list[int]:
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


def sparse_fmpq_matrix(n_rows: int, n_cols: int, entries: Sequence[tuple[int, int, Fraction]]) -> flint.fmpq_mat:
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

    def absorb(self, block: np.ndarray) -> list[int]:
        """Indices of the rows of ``block`` (residues, int64) that extend the basis."""
        p = self.p
        work = block % p
        if self.pivots:
            work = (work - (work[:, self.pivots] @ self.rows) % p) % p
        chosen: list[int] = []
        n = work.shape[1]
        offset = 0  # rows before it are all dependent: drop them as we go
        while len(self.pivots) < n and work.shape[0]:
            nonzero = np.flatnonzero(work.any(axis=1))
            if nonzero.size == 0:
                break
            i = int(nonzero[0])
            j = int(np.flatnonzero(work[i])[0])
            row = work[i] * pow(int(work[i, j]), -1, p) % p
            rest = work[i + 1 :]
            work = (rest - np.outer(rest[:, j], row) % p) % p
            if self.pivots:
                self.rows = (self.rows - np.outer(self.rows[:, j], row) % p) % p
            self.rows = np.vstack([self.rows, row])
            self.pivots.append(j)
            chosen.append(offset + i)
            offset += i + 1
        return chosen


def rank(rows: Sequence[Sequence[Fraction]], *, backend: str = "flint") -> int:
    """Exact rank of a rational matrix, by the chosen backend (all agree; flint is fastest)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if not rows or not rows[0]:
        return 0
    if backend == "flint":
        return integer_rows(rows).rank()
    if backend == "sympy":
        from sympy.polys.domains import QQ
        from sympy.polys.matrices import DomainMatrix

        dm = DomainMatrix([[QQ(x.numerator, x.denominator) for x in row] for row in rows], (len(rows), len(rows[0])), QQ)
        return len(dm.rref()[1])
    return _fraction_rank(rows)


def _fraction_rank(rows: Sequence[Sequence[Fraction]]) -> int:
    work = [list(map(Fraction, row)) for row in rows]
    ncols = len(work[0])
    r = 0
    for c in range(ncols):
        pivot = next((i for i in range(r, len(work)) if work[i][c] != 0), None)
        if pivot is None:
            continue
        work[r], work[pivot] = work[pivot], work[r]
        inv = 1 / work[r][c]
        for i in range(r + 1, len(work)):
            if work[i][c]:
                f = work[i][c] * inv
                work[i] = [x - f * y for x, y in zip(work[i], work[r])]
        r += 1
        if r == len(work):
            break
    return r


def solve(a: flint.fmpq_mat, b: flint.fmpq_mat) -> flint.fmpq_mat:
    """X with A X = B exactly (A square, invertible), by Dixon's p-adic lifting."""
    return a.solve(b, algorithm="dixon")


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
