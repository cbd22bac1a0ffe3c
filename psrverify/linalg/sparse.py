"""The sparse integer backend: an exact integer matrix stored by its nonzero entries."""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from math import lcm

import flint
import numpy as np
from scipy import sparse

from psrverify.linalg.flintmat import from_entries

__all__ = ["SparseInteger"]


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

    def row_sums(self) -> flint.fmpz_mat:
        """``S 1`` as a 1 x n_rows row."""
        out = [0] * self.n_rows
        for i, _, x in self.entries:
            out[i] += x
        return flint.fmpz_mat(1, self.n_rows, out)

    def left(self, row: flint.fmpz_mat) -> flint.fmpz_mat:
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

    def times(self, matrix: flint.fmpz_mat) -> flint.fmpz_mat:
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

    def dense(self) -> flint.fmpz_mat:
        """The dense integer matrix (small matrices and tests only)."""
        return from_entries(self.n_rows, self.n_cols, self.entries)
