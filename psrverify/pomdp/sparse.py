"""Exact sparse storage: :class:`SparseRows`, an exact matrix stored by rows of nonzero
``(column, Fraction)`` pairs, as every reader builds T and O."""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, overload

import numpy as np

from psrverify.errors import InvalidArgument, ModelError
from psrverify.pomdp.base import Pairs, Vector

if TYPE_CHECKING:  # pragma: no cover - scipy is imported where it is used (reading a spec must not load it)
    from scipy import sparse

__all__ = ["SparseRows"]

_ZERO = Fraction(0)


class SparseRows(Sequence[Vector]):
    """An exact matrix stored by rows of nonzero ``(column, Fraction)`` pairs (immutable).

    ``m.row(i)`` is the sparse row; ``m[i]`` a *dense* tuple of ``n_cols``
    Fractions, built on each call (a costly view, kept so that small-model code
    and tests read ``transition[a][s][s']`` as before).  ``==`` compares with
    another :class:`SparseRows` entry by entry, or with nested sequences densely.
    Identical row objects may be shared between rows (readers share them).

    >>> m = SparseRows.from_dense([[Fraction(1, 2), 0, Fraction(1, 2)], [0, 1, 0]])
    >>> m.row(0), m[1], m.get(0, 2), m.nnz
    (((0, Fraction(1, 2)), (2, Fraction(1, 2))), (Fraction(0, 1), Fraction(1, 1), Fraction(0, 1)), Fraction(1, 2), 3)
    """

    __slots__ = ("rows", "n_cols", "_hash")

    def __init__(self, rows: Sequence[Pairs], n_cols: int) -> None:
        if not isinstance(n_cols, int) or n_cols < 0:
            raise InvalidArgument(f"SparseRows: n_cols must be an int >= 0, got {n_cols!r}")
        checked: set[int] = set()
        for i, row in enumerate(rows):
            if id(row) in checked:
                continue
            if not isinstance(row, tuple):
                raise InvalidArgument(f"SparseRows: row {i} must be a tuple of (column, Fraction) pairs")
            last = -1
            for pair in row:
                j, v = pair
                if not (isinstance(j, int) and last < j < n_cols) or not isinstance(v, Fraction) or not v:
                    raise InvalidArgument(
                        f"SparseRows: row {i} has entry {pair!r}; expected (column, nonzero Fraction) "
                        f"pairs with columns increasing in [0, {n_cols})"
                    )
                last = j
            checked.add(id(row))
        self.rows: tuple[Pairs, ...] = tuple(rows)
        self.n_cols = n_cols
        self._hash: int | None = None

    @classmethod
    def from_dense(cls, rows: Iterable[Iterable[Fraction | int]], n_cols: int | None = None) -> SparseRows:
        """From dense rows of Fractions or ints (a row object repeated stays one shared sparse row)."""
        out: list[Pairs] = []
        seen: dict[int, tuple[object, Pairs]] = {}
        width = n_cols
        for row in rows:
            hit = seen.get(id(row))
            if hit is not None and hit[0] is row:
                out.append(hit[1])
                continue
            values = [v if isinstance(v, Fraction) else Fraction(v) for v in row]
            if width is None:
                width = len(values)
            elif len(values) != width:
                raise ModelError(f"a matrix row has {len(values)} entries, not {width}")
            pairs = tuple((j, v) for j, v in enumerate(values) if v)
            seen[id(row)] = (row, pairs)
            out.append(pairs)
        return cls(out, width or 0)

    @classmethod
    def coerce(cls, matrix: SparseRows | Iterable[Iterable[Fraction | int]], n_cols: int | None = None) -> SparseRows:
        """A :class:`SparseRows` as it is, or one built from dense rows."""
        return matrix if isinstance(matrix, SparseRows) else cls.from_dense(matrix, n_cols)

    def __len__(self) -> int:
        return len(self.rows)

    @overload
    def __getitem__(self, index: int) -> Vector: ...

    @overload
    def __getitem__(self, index: slice) -> tuple[Vector, ...]: ...

    def __getitem__(self, index: int | slice) -> Vector | tuple[Vector, ...]:
        if isinstance(index, slice):
            return tuple(self._dense_row(r) for r in self.rows[index])
        return self._dense_row(self.rows[index])

    def _dense_row(self, pairs: Pairs) -> Vector:
        row = [_ZERO] * self.n_cols
        for j, v in pairs:
            row[j] = v
        return tuple(row)

    def row(self, i: int) -> Pairs:
        """Row ``i`` as its nonzero ``(column, value)`` pairs."""
        return self.rows[i]

    def get(self, i: int, j: int) -> Fraction:
        """Entry ``(i, j)`` (0 where not stored)."""
        for c, v in self.rows[i]:
            if c == j:
                return v
            if c > j:
                break
        return _ZERO

    @property
    def shape(self) -> tuple[int, int]:
        return len(self.rows), self.n_cols

    @property
    def nnz(self) -> int:
        """How many entries are stored (shared rows counted once per use)."""
        return sum(len(r) for r in self.rows)

    def entries(self) -> Iterator[tuple[int, int, Fraction]]:
        """Every nonzero ``(row, column, value)``, row by row."""
        for i, r in enumerate(self.rows):
            for j, v in r:
                yield i, j, v

    def to_dense(self) -> tuple[Vector, ...]:
        """Every row densely (``n_rows · n_cols`` Fractions: for small matrices)."""
        return tuple(self._dense_row(r) for r in self.rows)

    def to_scipy(self) -> sparse.csr_matrix:
        """The float64 ``scipy.sparse`` CSR matrix (each entry rounded once)."""
        from scipy import sparse
        indptr = np.zeros(len(self.rows) + 1, dtype=np.int64)
        np.cumsum([len(r) for r in self.rows], out=indptr[1:])
        cols = np.fromiter((j for r in self.rows for j, _ in r), dtype=np.int64, count=int(indptr[-1]))
        vals = np.fromiter((float(v) for r in self.rows for _, v in r), dtype=np.float64, count=int(indptr[-1]))
        return sparse.csr_matrix((vals, cols, indptr), shape=self.shape)

    def __eq__(self, other: object) -> bool:
        if isinstance(other, SparseRows):
            return self.n_cols == other.n_cols and self.rows == other.rows
        if isinstance(other, Sequence) and not isinstance(other, str):
            if len(other) != len(self.rows):
                return False
            return all(isinstance(o, Sequence) and self._dense_row(r) == tuple(o) for r, o in zip(self.rows, other))
        return NotImplemented

    def __add__(self, other: object) -> tuple[Vector, ...]:
        """``m + rows`` as for a tuple of dense rows (the dense view, concatenated)."""
        if isinstance(other, (tuple, SparseRows)):
            return self.to_dense() + tuple(other)
        return NotImplemented

    def __radd__(self, other: object) -> tuple[Vector, ...]:
        if isinstance(other, tuple):
            return other + self.to_dense()
        return NotImplemented

    def __hash__(self) -> int:
        if self._hash is None:
            self._hash = hash((self.n_cols, self.rows))
        return self._hash

    def __repr__(self) -> str:
        return f"SparseRows({len(self.rows)}x{self.n_cols}, {self.nnz} nonzeros)"
