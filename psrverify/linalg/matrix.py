"""The exact-matrix front: :class:`ExactMatrix`, one type over the exact backends.

As sympy's ``DomainMatrix``: an :class:`ExactMatrix` wraps its backend's matrix
(:attr:`ExactMatrix.rep`) and owns every conversion.  Build with the constructors
(``ExactMatrix.from_fractions(rows)``, ``from_rows``, ``from_entries``, ``vstack``...);
wrap a matrix you hold with ``ExactMatrix(m)`` (free: no copy) to read, convert, slice
or rank it.  Arithmetic runs on the backend matrix itself (``.rep``, and every matrix a
conversion returns): other modules use only its operators, ``==``, ``.transpose()``,
``.inv()``, ``.nrows()`` and ``.ncols()``, so the exact path's hot loops call flint
directly and the front adds no per-entry Python work.

Backends (:data:`BACKENDS`): ``flint`` (``fmpz_mat``/``fmpq_mat``, the default and the
only one the toolkit uses: :mod:`~psrverify.linalg.flintmat`); ``sympy`` and
``fraction`` (:mod:`~psrverify.linalg.reference`), selectable in
:meth:`ExactMatrix.from_fractions` for the benchmark and the backend-parametrised tests
(rank, pivots, kernel, solve, conversions).  The modular residues
(:mod:`~psrverify.linalg.modular`), the sparse integers
(:mod:`~psrverify.linalg.sparse`) and float64 (:mod:`~psrverify.linalg.floats`) have
their own modules.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from fractions import Fraction
from typing import TYPE_CHECKING, Any, Generic, TypeAlias, TypeVar

import flint
import numpy as np

from psrverify.errors import LinalgError, SingularMatrixError, did_you_mean
from psrverify.linalg import flintmat, reference
from psrverify.linalg.flintmat import Kernel
from psrverify.linalg.modular import PRIME
from psrverify.linalg.reference import FractionRows

if TYPE_CHECKING:  # pragma: no cover - typing only (sympy is imported only by its backend)
    from sympy.polys.matrices import DomainMatrix

__all__ = ["BACKENDS", "ExactMatrix", "IntegerMatrix", "Rational", "RationalMatrix"]

#: The exact backends :meth:`ExactMatrix.from_fractions` accepts; ``flint`` is the default.
BACKENDS = ("flint", "sympy", "fraction")

#: The flint backend's types, for annotations outside this package.
Rational: TypeAlias = flint.fmpq
RationalMatrix: TypeAlias = flint.fmpq_mat
IntegerMatrix: TypeAlias = flint.fmpz_mat

M = TypeVar("M", flint.fmpz_mat, flint.fmpq_mat, Any)
Rows = tuple[tuple[Fraction, ...], ...]


class ExactMatrix(Generic[M]):
    """An exact matrix: a flint ``fmpz_mat`` or ``fmpq_mat`` (or a reference backend's
    matrix), with its constructors and conversions.

    >>> a = ExactMatrix.from_fractions([[Fraction(1, 2), Fraction(1)], [Fraction(1), Fraction(2)]])
    >>> a.rank(), a.pivots(), a.to_fractions()
    (1, [0], ((Fraction(1, 2), Fraction(1, 1)), (Fraction(1, 1), Fraction(2, 1))))
    """

    __slots__ = ("rep",)
    rep: M

    def __init__(self, rep: M) -> None:
        self.rep = rep

    # -- constructors -------------------------------------------------------------------

    @classmethod
    def from_fractions(
        cls, rows: Sequence[Sequence[Fraction | int | flint.fmpq | flint.fmpz]], ncols: int | None = None, *, backend: str = "flint"
    ) -> ExactMatrix[Any]:
        """A rational matrix from rows of Fractions, ints or flint scalars (taken as they
        are); ``ncols`` gives the width when there are no rows."""
        width = len(rows[0]) if rows else (ncols or 0)
        if backend == "flint":
            flat = [flint.fmpq(x.numerator, x.denominator) if isinstance(x, Fraction) else x for row in rows for x in row]
            return ExactMatrix(flint.fmpq_mat(len(rows), width, flat))
        if backend == "sympy":
            return ExactMatrix(reference.sympy_matrix(rows, width))
        if backend == "fraction":
            return ExactMatrix(FractionRows(rows, width))
        raise LinalgError(f"backend must be one of {BACKENDS}, got {backend!r}{did_you_mean(backend, BACKENDS)}")

    @classmethod
    def from_rows(cls, rows: Sequence[Sequence[int | flint.fmpz]], ncols: int | None = None) -> ExactMatrix[flint.fmpz_mat]:
        """An integer matrix from rows of ints (``ncols`` gives the width when there are no rows)."""
        width = len(rows[0]) if rows else (ncols or 0)
        return ExactMatrix(flint.fmpz_mat(len(rows), width, [x for row in rows for x in row]))

    @classmethod
    def from_flat(cls, nrows: int, ncols: int, flat: Sequence[int | flint.fmpz]) -> ExactMatrix[flint.fmpz_mat]:
        """An integer matrix from its entries row by row."""
        return ExactMatrix(flint.fmpz_mat(nrows, ncols, flat))

    @classmethod
    def from_entries(cls, nrows: int, ncols: int, entries: Iterable[tuple[int, int, int]] = ()) -> ExactMatrix[flint.fmpz_mat]:
        """An integer matrix from its nonzero ``(row, col, value)`` entries (none: zeros)."""
        return ExactMatrix(flintmat.from_entries(nrows, ncols, entries))

    @classmethod
    def from_sparse_rows(cls, rows: Sequence[dict[int, int]], ncols: int) -> ExactMatrix[flint.fmpz_mat]:
        """Rows given as ``{column: value}`` (nonzeros only) stacked into one integer matrix.

        >>> ExactMatrix.from_sparse_rows([{0: 2}, {}, {1: -3, 2: 5}], 3).to_list()
        [[2, 0, 0], [0, 0, 0], [0, -3, 5]]
        """
        return ExactMatrix(flintmat.from_sparse_rows(rows, ncols))

    @staticmethod
    def numer_denom_of(rows: Sequence[Sequence[Fraction]], ncols: int) -> tuple[flint.fmpz_mat, int]:
        """``(N, d)`` with ``rows == N / d``: numerators over the least common denominator,
        straight from Fractions (no rational matrix is formed)."""
        return flintmat.numer_denom_of(rows, ncols)

    @classmethod
    def vstack(cls, blocks: Sequence[M], ncols: int) -> ExactMatrix[M]:
        """Matrices (often 1 x ``ncols`` rows) of one kind, stacked (none: 0 x ``ncols`` integers)."""
        kind: Any = type(blocks[0]) if blocks else flint.fmpz_mat
        return ExactMatrix(kind(sum(b.nrows() for b in blocks), ncols, [x for b in blocks for x in b.entries()]))

    @classmethod
    def hstack(cls, blocks: Sequence[M]) -> ExactMatrix[M]:
        """Matrices of one kind with the same number of rows, side by side (each read once)."""
        rows = blocks[0].nrows()
        tables = [block.table() for block in blocks]
        flat = [x for i in range(rows) for table in tables for x in table[i]]
        kind: Any = type(blocks[0])
        return ExactMatrix(kind(rows, sum(b.ncols() for b in blocks), flat))

    # -- reading and converting ---------------------------------------------------------

    @property
    def backend(self) -> str:
        """The backend holding :attr:`rep` (one of :data:`BACKENDS`)."""
        if isinstance(self.rep, FractionRows):
            return "fraction"
        return "flint" if isinstance(self.rep, flint.fmpz_mat | flint.fmpq_mat) else "sympy"

    def _flint(self, what: str) -> Any:
        if not isinstance(self.rep, flint.fmpz_mat | flint.fmpq_mat):
            raise LinalgError(f"{what} needs the flint backend, got the {self.backend!r} one")
        return self.rep

    def nrows(self) -> int:
        rep: Any = self.rep
        return len(rep) if isinstance(rep, FractionRows) else rep.nrows() if self.backend == "flint" else rep.shape[0]

    def ncols(self) -> int:
        rep: Any = self.rep
        return rep.ncols if isinstance(rep, FractionRows) else rep.ncols() if self.backend == "flint" else rep.shape[1]

    def flat(self) -> list[Any]:
        """The entries row by row, as flint scalars (no conversion)."""
        return self._flint("flat()").entries()

    def to_list(self) -> list[list[Any]]:
        """The entries as rows of flint scalars (no conversion)."""
        return self._flint("to_list()").table()

    def to_fractions(self, denominator: int = 1, *, rows: Sequence[int] | None = None, cols: Sequence[int] | None = None) -> Rows:
        """Rows of Fractions (of ``self / denominator``: integer matrices only), for the
        given ``rows`` and ``cols`` (default all); zeros share one object."""
        rep = self.rep
        if isinstance(rep, FractionRows):
            return tuple(rep)
        if not isinstance(rep, flint.fmpz_mat | flint.fmpq_mat):
            return reference.sympy_fractions(rep)
        if isinstance(rep, flint.fmpq_mat) and denominator != 1:
            raise LinalgError(f"a denominator ({denominator}) divides integer matrices only")
        return flintmat.to_fractions(rep, denominator, rows, cols)

    def numer_denom(self) -> tuple[flint.fmpz_mat, int]:
        """``(N, d)`` with ``self == N / d``: integer numerators over the least common denominator."""
        rep = self._flint("numer_denom()")
        if isinstance(rep, flint.fmpz_mat):
            return rep, 1
        numerators, denominator = rep.numer_denom()
        return numerators, int(denominator)

    def primitive_rows(self) -> flint.fmpz_mat:
        """Each row times the positive rational that makes it a primitive integer row
        (a zero row stays zero): the same row space, small entries."""
        rep = self._flint("primitive_rows()")
        return flintmat.integer_rows(rep if isinstance(rep, flint.fmpq_mat) else flint.fmpq_mat(rep))

    def to_rational(self) -> flint.fmpq_mat:
        """The same matrix as an ``fmpq_mat`` (for ``rref``, solves, divisions)."""
        return flint.fmpq_mat(self._flint("to_rational()"))

    def divided(self, denominator: int) -> flint.fmpq_mat:
        """``self / denominator`` as a rational matrix, each entry in lowest terms."""
        return flint.fmpq_mat(self._flint("divided()")) / denominator

    def divided_columns(self, denominators: Sequence[int]) -> flint.fmpq_mat:
        """Column j divided by ``denominators[j]``, as a rational matrix."""
        rep = self._flint("divided_columns()")
        flat = [flint.fmpq(x, d) for row in rep.table() for x, d in zip(row, denominators)]
        return flint.fmpq_mat(rep.nrows(), rep.ncols(), flat)

    def scaled_rows(self, factors: Sequence[int]) -> flint.fmpz_mat:
        """Row i of an integer matrix times ``factors[i]``."""
        rep = self._flint("scaled_rows()")
        return flint.fmpz_mat(rep.nrows(), rep.ncols(), [x * f for row, f in zip(rep.table(), factors) for x in row])

    def padded(self, nrows: int) -> M:
        """The matrix with zero rows below it, ``nrows`` rows in all (entries stay in flint)."""
        rep = self._flint("padded()")
        extra = (nrows - rep.nrows()) * rep.ncols()
        kind: Any = type(rep)
        return kind(nrows, rep.ncols(), rep.entries() + [0] * extra)

    def submatrix(self, rows: Sequence[int] | None = None, cols: Sequence[int] | None = None) -> M:
        """The given rows and columns (default all), in the given order (a new matrix)."""
        rep = self._flint("submatrix()")
        return flintmat.submatrix(rep, range(rep.nrows()) if rows is None else rows, cols)  # type: ignore[return-value]

    def residues(self, p: int) -> np.ndarray:
        """The residues in [0, p) of an integer matrix, as an int64 array of its shape."""
        if not 1 < p < 1 << 63:
            raise LinalgError(f"p must be a prime below 2**63 for int64 residues, got {p}")
        rep = self._flint("residues()")
        flat = np.array([int(x) for x in flint.nmod_mat(rep, p).entries()], dtype=np.int64)
        return flat.reshape(rep.nrows(), rep.ncols())

    # -- exact linear algebra -----------------------------------------------------------

    def is_zero(self) -> bool:
        """Whether every entry is exactly zero."""
        rep = self.rep
        if isinstance(rep, flint.fmpz_mat):
            return rep.is_zero()
        if isinstance(rep, flint.fmpq_mat):
            return not any(x != 0 for x in rep.entries())  # fmpq_mat has no is_zero()
        return not any(x != 0 for row in self.to_fractions() for x in row)

    def rank(self, *, modulo: int | None = None) -> int:
        """The exact rank; with ``modulo`` a prime p, the rank of an integer matrix modulo p
        (a lower bound on the rank over Q)."""
        rep = self.rep
        if modulo is not None:
            return flint.nmod_mat(self._flint("rank(modulo=...)"), modulo).rank()
        if isinstance(rep, flint.fmpz_mat | flint.fmpq_mat):
            return rep.rank() if isinstance(rep, flint.fmpz_mat) else flintmat.integer_rows(rep).rank()
        return len(self.pivots())

    def pivots(self) -> list[int]:
        """The earliest linearly independent columns, exactly (the rref pivots)."""
        rep = self.rep
        if isinstance(rep, FractionRows):
            return reference.rref(rep)[1]
        if not isinstance(rep, flint.fmpz_mat | flint.fmpq_mat):
            return reference.sympy_pivots(rep)
        return flintmat.pivots(rep) if rep.nrows() and rep.ncols() else []

    def rref(self) -> tuple[flint.fmpq_mat, int]:
        """The reduced row echelon form (as a rational matrix) and the rank."""
        reduced, rank = self.to_rational().rref()
        return reduced, rank

    def inv_den(self) -> tuple[flint.fmpz_mat, int]:
        """``(A, d)`` with ``self^{-1} == A / d`` (d > 0, A integer); the matrix must be invertible."""
        try:
            numerators, denominator = self.to_rational().inv().numer_denom()
        except ZeroDivisionError:
            raise SingularMatrixError("inv_den() of a singular matrix") from None
        return numerators, int(denominator)

    def solve(self, b: ExactMatrix[Any]) -> ExactMatrix[Any]:
        """X with A X = B exactly (A square, invertible; B of the same backend); flint
        solves by Dixon's p-adic lifting."""
        a, rhs = self.rep, b.rep
        if isinstance(a, FractionRows):
            return ExactMatrix(reference.solve(a, rhs))
        if not isinstance(a, flint.fmpz_mat | flint.fmpq_mat):
            return ExactMatrix(reference.sympy_solve(a, rhs))
        dixon: Any = a.solve  # the stubs lack its ``algorithm``
        try:
            return ExactMatrix(dixon(rhs, algorithm="dixon"))
        except ZeroDivisionError:
            raise SingularMatrixError("solve() of a singular matrix") from None

    def kernel(self, *, primitive: bool = False) -> Kernel:
        """The exact right kernel: ``basis`` (ncols x nullity, integer) spans every x with
        ``self x = 0``; with ``primitive``, each column divided by the gcd of its entries.
        Its columns are independent by construction; a caller that needs a proof checks
        ``rank(modulo=p)`` of the basis and ``self * basis == 0``.

        >>> kernel = ExactMatrix.from_rows([[2, 4, 6]]).kernel(primitive=True)
        >>> kernel.nullity, sorted(abs(int(x)) for x in ExactMatrix(kernel.basis).flat())
        (2, [0, 0, 1, 1, 2, 3])
        """
        rep = self.rep
        if isinstance(rep, flint.fmpz_mat | flint.fmpq_mat):
            return flintmat.kernel(rep if isinstance(rep, flint.fmpz_mat) else flintmat.integer_rows(rep), primitive)
        vectors = reference.kernel(rep, self.ncols()) if isinstance(rep, FractionRows) else reference.sympy_kernel(rep)
        if not vectors:
            return Kernel(flint.fmpz_mat(self.ncols(), 0), 0)
        return Kernel(flintmat.integer_rows(ExactMatrix.from_fractions(vectors).rep).transpose(), len(vectors))
