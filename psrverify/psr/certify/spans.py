"""Exact proofs that rows of ADL's system-dynamics matrix lie in the span of a chosen
basis S (step 2 of :mod:`psrverify.psr.certify.adl_rounds`).

Every row v still to prove is proven by an exact integer kernel N of S (``S N = 0``
and rank N = n - |S|) as ``v N = 0``; the extensions ``g T_ao`` of a generator g are
checked all at once as ``g T_ao N = 0``, never formed one history at a time.  N is
first the kernel modulo p read off S's echelon form (the identity on the free
columns, which proves its rank), each entry lifted to the rational of smallest
height and each column scaled to primitive integers; ``S N = 0`` then proves it
exact.  On structured models its entries have a few bits.  When it does not lift, a
small basis (|S| <= (n - |S|) / 4) is proven by exact coefficients instead (with J
the pivot columns, every row v must equal ``v_J S_J^{-1} S``), a larger one with
flint's fraction-free kernel, its columns made primitive.  The products are checked
modulo pairwise coprime primes whose product exceeds a bound on their integer
entries, so a residue of 0 modulo all of them is 0 over Z (Chinese remainders: a
proof, not a sample); when the bound needs too many primes, the exact integer
products are formed instead.
"""

from __future__ import annotations

from collections.abc import Sequence
from math import gcd, lcm
from typing import NamedTuple

import numpy as np
from scipy import sparse

from psrverify.linalg import (
    BlockEchelonMod,
    ExactMatrix,
    IntegerMatrix,
    primes_below,
    sparse_mod_p,
)
from psrverify.pomdp import Encoded
from psrverify.psr.certify.adl_vectors import ExactSteps, Steps

__all__ = ["Spans"]

#: At most this many primes for a Chinese-remainder check; beyond it, exact products.
_MAX_CRT_PRIMES = 40
#: Residues of generator images ``g T_ao`` formed at once (int64 entries).
_IMAGES = 1 << 22


class _Kernel(NamedTuple):
    """An exact integer n x nullity matrix by its nonzero entries (``values`` are Python ints)."""

    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray  # object array
    n: int
    nullity: int

    @property
    def largest(self) -> int:
        return max((abs(v) for v in self.values), default=0)

    def residues(self, q: int) -> sparse.csr_matrix:
        return sparse.csr_matrix(((self.values % q).astype(np.int64), (self.rows, self.cols)), shape=(self.n, self.nullity))

    def exact(self) -> IntegerMatrix:
        return ExactMatrix.from_entries(self.n, self.nullity, zip(self.rows.tolist(), self.cols.tolist(), self.values.tolist())).rep

    @classmethod
    def of(cls, matrix: IntegerMatrix) -> _Kernel:
        n, nullity = matrix.nrows(), matrix.ncols()
        flat = ExactMatrix(matrix).flat()
        where = [k for k, x in enumerate(flat) if x]
        return cls(
            np.array([k // nullity for k in where], dtype=np.int64),
            np.array([k % nullity for k in where], dtype=np.int64),
            np.array([int(flat[k]) for k in where], dtype=object),
            n,
            nullity,
        )


class _Rows:
    """One side's exact rows (beliefs, or outcome numerators) by label, with their
    1-norms and their residues modulo the certificate primes, memoised."""

    def __init__(self, exact: ExactSteps, side: str, n: int) -> None:
        self._exact = exact
        self._side = side
        self.n = n
        self._ints: dict[Encoded, np.ndarray] = {}
        self._norms: dict[Encoded, int] = {}
        self._residues: dict[tuple[Encoded, int], np.ndarray] = {}

    def exact(self, label: Encoded) -> IntegerMatrix:
        return self._exact.belief(label) if self._side == "b" else self._exact.outcome(label)[0]

    def _int_row(self, label: Encoded) -> np.ndarray:
        if label not in self._ints:
            self._ints[label] = np.array(list(map(int, ExactMatrix(self.exact(label)).flat())), dtype=object)
        return self._ints[label]

    def norm(self, labels: Sequence[Encoded]) -> int:
        """The largest 1-norm of the rows of ``labels`` (0 for none)."""
        for x in labels:
            if x not in self._norms:
                self._norms[x] = int(np.abs(self._int_row(x)).sum())
        return max((self._norms[x] for x in labels), default=0)

    def residues(self, labels: Sequence[Encoded], q: int) -> np.ndarray:
        out = np.empty((len(labels), self.n), dtype=np.int64)
        for i, x in enumerate(labels):
            key = (x, q)
            if key not in self._residues:
                self._residues[key] = (self._int_row(x) % q).astype(np.int64)
            out[i] = self._residues[key]
        return out


def _vanishes(kernel: _Kernel, generators: Sequence[Encoded], explicit: Sequence[Encoded], rows: _Rows, steps: Steps) -> bool:
    """Exact proof that ``g T N = 0`` for every generator g and step T, and ``v N = 0``
    for every explicit row v (rows of ``rows``, ``N = kernel``).

    Every entry of those integer products is at most ``bound`` in absolute value
    (``|g|_1 · max row |T|_1 · max |N|``, resp. ``|v|_1 · max |N|``); they are
    computed modulo primes q whose product exceeds ``bound``, so an entry that is 0
    modulo every q is 0 (Chinese remainders).  Residue products are int64 sums of
    at most n products below q², exact for q below 2**((62 - bits(n)) / 2).
    """
    n = rows.n
    if kernel.nullity == 0 or not (generators or explicit):
        return True
    bound = max(rows.norm(generators) * steps.row_bound, rows.norm(explicit)) * kernel.largest
    bits = min(26, (62 - n.bit_length()) // 2)
    count = max(1, -(-bound.bit_length() // (bits - 1)))  # every prime exceeds 2**(bits - 1)
    if count > _MAX_CRT_PRIMES:
        return _vanishes_exactly(kernel.exact(), generators, explicit, rows, steps)
    product = 1
    for q in primes_below(1 << bits, count):
        product *= q
        kernel_q = kernel.residues(q)
        beside = steps.residues_beside(q)
        chunk = max(1, _IMAGES // (steps.count * n))  # generators per product: bounded memory
        for lo in range(0, len(generators), chunk):
            images = sparse_mod_p(rows.residues(generators[lo : lo + chunk], q), beside, q).reshape(-1, n)
            if sparse_mod_p(images, kernel_q, q).any():
                return False
        if explicit and sparse_mod_p(rows.residues(explicit, q), kernel_q, q).any():
            return False
    return product > bound


def _vanishes_exactly(
    kernel: IntegerMatrix, generators: Sequence[Encoded], explicit: Sequence[Encoded], rows: _Rows, steps: Steps
) -> bool:
    """:func:`_vanishes` with exact integer products (entries too large for a few primes)."""
    n = rows.n
    if generators:
        images = ExactMatrix(ExactMatrix.vstack([rows.exact(g) for g in generators], n).rep * steps.beside).flat()  # row g, block i: g T_i
        blocks = [images[i * n : (i + 1) * n] for i in range(len(images) // n)]
        if not ExactMatrix(ExactMatrix.from_rows(blocks, ncols=n).rep * kernel).is_zero():
            return False
    return not explicit or ExactMatrix(ExactMatrix.vstack([rows.exact(x) for x in explicit], n).rep * kernel).is_zero()


#: Rational reconstruction modulo a prime p < 2**26 recovers a/b with |a|, b below this.
_RECONSTRUCT = 4096


def _rational(v: int, p: int) -> tuple[int, int] | None:
    """(a, b) with a ≡ v b (mod p), |a| and 0 < b below :data:`_RECONSTRUCT`, if any
    (the half-extended Euclidean algorithm: unique when 2 |a| b < p)."""
    r0, r1, t0, t1 = p, v, 0, 1
    while r1 >= _RECONSTRUCT:
        quotient = r0 // r1
        r0, r1 = r1, r0 - quotient * r1
        t0, t1 = t1, t0 - quotient * t1
    if t1 == 0 or abs(t1) >= _RECONSTRUCT:
        return None
    return (r1, t1) if t1 > 0 else (-r1, -t1)


def _lifted_kernel(echelon: BlockEchelonMod) -> _Kernel | None:
    """A candidate exact kernel of the rows behind a reduced echelon form modulo p: the
    kernel modulo p (the identity on the free columns, minus the echelon rows on the
    pivots), each entry lifted to the rational of smallest height, each column scaled
    to primitive integers.  A proposal only: :meth:`Spans._kernel_of` proves it."""
    p, n = echelon.p, echelon.rows.shape[1]
    pivots = np.array(echelon.pivots, dtype=np.int64)
    mask = np.ones(n, dtype=bool)
    mask[pivots] = False
    free = np.flatnonzero(mask)
    block = (-echelon.rows[:, free]) % p  # k x |free|: kernel column j is e_free[j] + block[:, j] on the pivots
    where_i, where_j = np.nonzero(block)
    residues = block[where_i, where_j]
    columns: list[list[tuple[int, int, int]]] = [[(int(f), 1, 1)] for f in free]  # (row, numerator, denominator)
    for i, j, v in zip(where_i.tolist(), where_j.tolist(), residues.tolist()):
        if v < _RECONSTRUCT:
            lifted: tuple[int, int] | None = (v, 1)
        elif p - v < _RECONSTRUCT:
            lifted = (v - p, 1)
        else:
            lifted = _rational(v, p)
        if lifted is None:
            return None
        columns[j].append((int(pivots[i]), lifted[0], lifted[1]))
    rows, cols, values = [], [], []
    for j, column in enumerate(columns):
        scale = lcm(*(b for _, _, b in column))
        ints = [(s, a * (scale // b)) for s, a, b in column]
        g = 0
        for _, x in ints:
            g = gcd(g, x)
        for s, x in ints:
            rows.append(s)
            cols.append(j)
            values.append(x // g)
    return _Kernel(np.array(rows, dtype=np.int64), np.array(cols, dtype=np.int64), np.array(values, dtype=object), n, len(free))


class Spans:
    """Exact proofs that one side's rows lie in the span of a chosen basis, carried
    across rounds: the last proven rows X and their basis S_j."""

    def __init__(self, exact: ExactSteps, side: str, n: int) -> None:
        self.side = side
        self.n = n
        self.rows = _Rows(exact, side, n)
        self.steps = exact.forward if side == "b" else exact.backward
        self._proven: tuple[frozenset[Encoded], tuple[Encoded, ...]] | None = None
        self._kernel: tuple[tuple[Encoded, ...], _Kernel] | None = None

    def _parent(self, label: Encoded) -> Encoded:
        return label[:-1] if self.side == "b" else label[1:]

    def certify(self, labels: list[Encoded], basis: list[Encoded], generators: Sequence[Encoded], echelon: BlockEchelonMod) -> bool:
        """Exact proof that every row of ``labels`` (``generators`` extended by every
        step, and possibly the generators themselves) lies in the row space of ``basis``,
        whose reduced echelon form modulo p is ``echelon`` (so independent over Q)."""
        present = frozenset(labels)
        known: frozenset[Encoded] = frozenset()
        known_basis: tuple[Encoded, ...] = ()
        if self._proven is not None and self._proven[0] <= present:
            known, known_basis = self._proven
        in_basis = set(basis)
        sources = set(generators)
        extended: dict[Encoded, None] = {}
        explicit: list[Encoded] = []
        for x in labels:
            if x in known or x in in_basis:
                continue
            if x and self._parent(x) in sources:
                extended[self._parent(x)] = None  # x is one of its extensions, all checked at once
            else:
                explicit.append(x)
        explicit += [x for x in known_basis if x not in in_basis]
        if extended or explicit:
            if len(basis) < self.n and not self._prove(basis, list(extended), explicit, echelon):
                return False
        self._proven = (present, tuple(basis))
        return True

    def _prove(self, basis: list[Encoded], generators: list[Encoded], explicit: list[Encoded], echelon: BlockEchelonMod) -> bool:
        """Every ``g T`` (g a generator, T a step) and every explicit row lies in the
        row space of the basis rows S.  By an exact kernel N of S when one is small
        (the lifted kernel modulo p); else, for a small basis (k <= (n - k) / 4), by
        exact coefficients: with J the pivot columns of S modulo p, A = S_J is
        nonsingular and every row v must equal ``v_J A^{-1} S``; else by flint's kernel."""
        kernel = self._kernel_of(basis, echelon, lifted_only=4 * len(basis) <= self.n - len(basis))
        if kernel is not None:
            return _vanishes(kernel, generators, explicit, self.rows, self.steps)
        if 4 * len(basis) > self.n - len(basis):
            return False
        n = self.n
        exact = ExactMatrix.vstack([self.rows.exact(x) for x in basis], n).rep
        parts = []
        if generators:
            images = ExactMatrix(ExactMatrix.vstack([self.rows.exact(g) for g in generators], n).rep * self.steps.beside).flat()
            parts.append(ExactMatrix.from_rows([images[i * n : (i + 1) * n] for i in range(len(images) // n)], ncols=n).rep)
        if explicit:
            parts.append(ExactMatrix.vstack([self.rows.exact(x) for x in explicit], n).rep)
        rows = parts[0] if len(parts) == 1 else ExactMatrix.vstack(parts, n).rep
        columns = list(echelon.pivots)
        adjugate, determinant = ExactMatrix(ExactMatrix(exact).submatrix(range(len(basis)), columns)).inv_den()
        coefficients = ExactMatrix(rows).submatrix(range(rows.nrows()), columns) * adjugate
        return coefficients * exact == rows * determinant

    def _kernel_of(self, basis: list[Encoded], echelon: BlockEchelonMod, *, lifted_only: bool = False) -> _Kernel | None:
        """An exact kernel N of the basis rows S, proven: ``S N = 0`` and rank N = n - |S|
        (None if no proof).  First the lift of the kernel modulo p, whose identity on
        the free columns proves its rank; else (unless ``lifted_only``) flint's
        fraction-free kernel, its columns made primitive."""
        key = tuple(basis)
        if self._kernel is not None and self._kernel[0] == key:
            return self._kernel[1]
        lifted = _lifted_kernel(echelon)
        if lifted is not None and lifted.nullity == self.n - len(basis) and _vanishes(lifted, [], basis, self.rows, self.steps):
            self._kernel = (key, lifted)
            return lifted
        if lifted_only:
            return None
        exact = ExactMatrix.vstack([self.rows.exact(x) for x in basis], self.n).rep
        matrix, nullity = ExactMatrix(exact).kernel(primitive=True)
        if nullity != self.n - len(basis) or not ExactMatrix(exact * matrix).is_zero() or ExactMatrix(matrix).rank(modulo=echelon.p) != nullity:
            return None
        kernel = _Kernel.of(matrix)
        self._kernel = (key, kernel)
        return kernel
