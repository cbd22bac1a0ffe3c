"""The paper's Analytical Discovery Learning (sec. 4.1, Algorithm 1), exactly as written.

Start from the one-step tests and the histories ε and one-step histories; keep
the linearly independent columns (core tests Q) and rows (core histories H)
of the system-dynamics matrix D = P(T | H); extend both by one step
(``Q ∪ aoQ``, ``H ∪ Hao``) and repeat while the rank of D grows.  The
stopping rule is the paper's, and it can stop early (DESIGN.md, gap 1): a
model whose states differ only after several steps keeps its rank for a
round while its true dimension is larger.  :mod:`psrverify.psr.closure` gives
the true dimension to compare with.

Only histories of nonzero probability are rows of D (P(t|h) is undefined
otherwise); a history is impossible iff its belief's support is empty, which
is decided exactly on supports.

How each round's rank is computed, and why it is exact (the technique of
complete discovery, incrementally across rounds).  D = B U^T, with B the rows
b0 M_h and U the rows u_t.

1. *Choice*, modulo a small prime p: the residues of every b_h and u_t are
   memoised across rounds (each new one is its parent times one step), bases
   of the row spans of B and U are chosen earliest first, and the core rows
   and columns are the earliest independent rows of ``B_basis U_basis^T`` and
   of its transpose (a row of D is independent of the rows before it only if
   its belief is, so greedy selection over the belief basis is greedy
   selection over all of D's rows; likewise for tests).  Across rounds, a row
   that modulo p was dependent on the rows before it in an earlier round, all
   of which come before it again, is dependent again and is not reduced: each
   round's histories are the previous ones reordered (the new core rows move
   forward) plus the extensions of the new core rows, so a round reduces
   little more than the previous basis and those extensions.  When one basis
   is all of the n states, the core rows (or columns) are all of the other
   basis, as the elimination would find.
2. *Certificate*, exactly: a round's histories are G ∪ G·(a, o) for the
   previous core histories G (G = {ε} in round 1).  That every row of B lies
   in the span of the chosen basis S (independent modulo p, hence over Q) is
   proven with an exact integer kernel N of S (``S N = 0`` and rank N =
   n - |S|) by ``v N = 0`` for every row v still to prove: the extensions
   ``g M_ao`` of a generator g are checked all at once as ``g M_ao N = 0``,
   never formed one history at a time.  Rows proven in an earlier round need
   no proof again: once the rows X of an earlier round are proven in the span
   of its basis S_j, and X is among this round's rows, it is enough that S_j
   and the rows outside X lie in the span of S — so a round proves the
   extensions of its new core rows only.  N is first the kernel modulo p read
   off S's echelon form (the identity on the free columns, which proves its
   rank), each entry lifted to the rational of smallest height and each column
   scaled to primitive integers; ``S N = 0`` then proves it exact.  On
   structured models its entries have a few bits.  When it does not lift, a
   small basis (|S| <= (n - |S|) / 4) is proven by exact coefficients instead
   (with J the pivot columns, every row v must equal ``v_J S_J^{-1} S``), a
   larger one with flint's fraction-free kernel, its columns made primitive.
   The products ``g M_ao N`` and ``v N`` are checked modulo pairwise coprime
   primes whose product exceeds a bound on their integer entries
   (``|g|_1 · max row |M|_1 · max |N|``), so a residue of 0 modulo all of them
   is 0 over Z (Chinese remainders: a proof, not a sample); when the bound
   needs too many primes, the exact integer products are formed instead.
   The same for U (round 1 has only the one-step tests M_ao 1).  The modular
   core choice gives a lower bound on rank D; upper bounds, cheapest first:
   n, the rank of the whole system-dynamics matrix when complete discovery has
   already certified it (D is a submatrix of it; ADL never runs it), the
   certified dim span B, the certified dim span U, and finally the exact rank
   of the small integer matrix ``B_basis U_basis^T``; the round is certified
   when they meet, and only the spans the met bound needs are proven.  Only
   the vectors of bases, cores and generators are ever computed exactly, each
   from its exact parent by a sparse product.
3. If a certificate fails (an unlucky prime), the round is repeated with
   another prime.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from fractions import Fraction
from math import gcd, lcm
from typing import NamedTuple
from weakref import WeakKeyDictionary

import numpy as np
from scipy import sparse

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    SMALL_PRIMES,
    BlockEchelonMod,
    ExactMatrix,
    IntegerMatrix,
    SparseInteger,
    float_rank,
    matmul_mod_p,
    primes_below,
    sparse_mod_p,
    sparse_residues,
)
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.closure import Discovery, ExactBasis, cached_basis

__all__ = ["ADLRound", "ADLResult", "adl", "adl_basis", "adl_float"]


@dataclass(frozen=True)
class ADLRound:
    """One round of Algorithm 1: the size of D and its rank."""

    histories: int
    tests: int
    rank: int


@dataclass(frozen=True)
class ADLResult:
    """What the paper's ADL found, round by round."""

    discovery: Discovery
    rounds: tuple[ADLRound, ...]


#: The nonzero entries (s, s', P(s', o | s, a)) of every step matrix, by (a, o).
_Entries = dict[tuple[int, int], tuple[tuple[int, int, Fraction], ...]]
#: (rank, core histories, core tests) of one round.
_Round = tuple[int, list[Encoded], list[Encoded]]
#: rank_round(histories, tests, previous core histories, previous core tests); None = round 1.
_RankRound = Callable[[list[Encoded], list[Encoded], "list[Encoded] | None", "list[Encoded] | None"], _Round]


class _Memo:
    """Row vectors along histories (``b0 M_h``, appended steps) or tests (``u_t`` as
    a row, prepended steps), memoised across rounds.  New ones are computed a length
    at a time: all parents times all steps side by side, in one matrix product."""

    def __init__(
        self,
        root: np.ndarray,
        beside: sparse.csr_matrix,
        pairs: Sequence[tuple[int, int]],
        product: Callable[[np.ndarray, sparse.csr_matrix], np.ndarray],
        *,
        prepend: bool,
    ) -> None:
        self._rows: dict[Encoded, np.ndarray] = {(): root}
        self._beside = beside  # n x |pairs|·n: block i is the step of pairs[i]
        self._index = {pair: i for i, pair in enumerate(pairs)}
        self._product = product
        self._prepend = prepend

    def _split(self, label: Encoded) -> tuple[Encoded, tuple[int, int]]:
        return (label[1:], label[0]) if self._prepend else (label[:-1], label[-1])

    def rows(self, labels: Sequence[Encoded]) -> np.ndarray:
        missing = {x for x in labels if x not in self._rows}
        for length in sorted({len(x) for x in missing}):
            self._fill([x for x in missing if len(x) == length])
        n = self._beside.shape[0]
        return np.array([self._rows[x] for x in labels]).reshape(len(labels), n)

    def _fill(self, labels: list[Encoded]) -> None:
        parents = list(dict.fromkeys(self._split(x)[0] for x in labels))
        n = self._beside.shape[0]
        images = self._product(self.rows(parents), self._beside).reshape(len(parents), -1, n)
        where = {parent: i for i, parent in enumerate(parents)}
        for label in labels:
            parent, pair = self._split(label)
            self._rows[label] = images[where[parent], self._index[pair]]


class _Steps:
    """Integer step matrices (numerators over their denominators) of one direction, by
    their nonzero entries: rows times ``M_ao`` for beliefs, times ``M_ao^T`` for tests.
    Entry k is ``M_block[k][row[k], col[k]] = value[k]``."""

    def __init__(self, n: int, pairs: Sequence[tuple[int, int]], block: np.ndarray, row: np.ndarray, col: np.ndarray, value: np.ndarray) -> None:
        self.n = n
        self.count = len(pairs)
        self._pairs = {pair: i for i, pair in enumerate(pairs)}
        self._block, self._row, self._col, self._value = block, row, col, value
        self._offsets = np.searchsorted(block, np.arange(self.count + 1))  # entries sorted by block
        self._sparse: dict[tuple[int, int], SparseInteger] = {}
        self._residues: dict[int, sparse.csr_matrix] = {}
        #: The largest row sum of |M| over every step: bounds |(v M)_j| by |v|_1 times it.
        self.row_bound = _largest_sum(block * n + row, value)

    def step(self, pair: tuple[int, int]) -> SparseInteger:
        """The step of ``pair`` exactly, for products with single rows."""
        if pair not in self._sparse:
            i = self._pairs[pair]
            lo, hi = self._offsets[i], self._offsets[i + 1]
            self._sparse[pair] = SparseInteger(
                self.n, self.n, list(zip(self._row[lo:hi].tolist(), self._col[lo:hi].tolist(), self._value[lo:hi].tolist()))
            )
        return self._sparse[pair]

    def residues_beside(self, q: int, scale: np.ndarray | None = None) -> sparse.csr_matrix:
        """Every step modulo ``q`` side by side (n x |steps|·n), as int64 sparse residues;
        block i multiplied by ``scale[i]`` when given (residues below q)."""
        if scale is None and q in self._residues:
            return self._residues[q]
        data = (self._value % q).astype(np.int64)
        if scale is not None:
            data = data * scale[self._block] % q
        out = sparse.csr_matrix((data, (self._row, self._block * self.n + self._col)), shape=(self.n, self.count * self.n))
        if scale is None:
            self._residues[q] = out
        return out

    def pattern(self) -> sparse.csr_matrix:
        """Where each step is nonzero, side by side (n x |steps|·n, 0/1)."""
        ones = np.ones(len(self._row), dtype=np.int64)
        return sparse.csr_matrix((ones, (self._row, self._block * self.n + self._col)), shape=(self.n, self.count * self.n))

    @cached_property
    def beside(self) -> IntegerMatrix:
        """Every step side by side, exactly (n x |steps|·n; the fallback products only)."""
        n = self.n
        cols = (self._block * n + self._col).tolist()
        return ExactMatrix.from_entries(n, self.count * n, zip(self._row.tolist(), cols, self._value.tolist())).rep


class _ExactSteps:
    """The model's step matrices exactly, as integer matrices over their denominators."""

    def __init__(self, model: POMDP, entries: _Entries) -> None:
        n = model.n_states
        pairs = list(entries)
        self.denominators = {x.denominator for x in model.start}
        dens: list[int] = []
        block: list[int] = []
        rows: list[int] = []
        cols: list[int] = []
        values: list[int] = []
        for i, step in enumerate(entries.values()):
            if not step:
                dens.append(1)
                continue
            ss, ss2, vs = zip(*step)
            step_dens = {v.denominator for v in vs}
            den = lcm(*step_dens)
            self.denominators |= step_dens
            dens.append(den)
            block.extend([i] * len(vs))
            rows.extend(ss)
            cols.extend(ss2)
            values.extend([v.numerator * (den // v.denominator) for v in vs])
        self.dens = dict(zip(pairs, dens))
        self.step_dens = dens  # by pair index
        b, r, c = (np.array(x, dtype=np.int64) for x in (block, rows, cols))
        v = np.array(values, dtype=object)
        self.forward = _Steps(n, pairs, b, r, c, v)
        self.backward = _Steps(n, pairs, b, c, r, v)
        start, _ = ExactMatrix.from_fractions([model.start]).numer_denom()
        self._beliefs: dict[Encoded, IntegerMatrix] = {(): start}
        self._outcomes: dict[Encoded, tuple[IntegerMatrix, int]] = {(): (ExactMatrix.from_rows([[1] * n]).rep, 1)}

    def belief(self, history: Encoded) -> IntegerMatrix:
        """``b0 M_h`` scaled by a positive rational to a primitive integer row."""
        if history not in self._beliefs:
            row = self.forward.step(history[-1]).left(self.belief(history[:-1]))
            self._beliefs[history] = _divided(row, _content(ExactMatrix(row).flat()))
        return self._beliefs[history]

    def outcome(self, test: Encoded) -> tuple[IntegerMatrix, int]:
        """``u_t`` exactly, as a row of integers and their common denominator (in lowest terms)."""
        if test not in self._outcomes:
            row, den = self.outcome(test[1:])
            row, den = self.backward.step(test[0]).left(row), den * self.dens[test[0]]
            g = gcd(_content(ExactMatrix(row).flat()), den)
            self._outcomes[test] = (_divided(row, g), den // g)
        return self._outcomes[test]


def _largest_sum(keys: np.ndarray, values: np.ndarray) -> int:
    """The largest sum of ``|values|`` over entries sharing a key (exact; 0 for none)."""
    if not len(values):
        return 0
    magnitudes = np.abs(values)
    if max(magnitudes) < 1 << 40:  # int64 sums of fewer than 2**22 of them are exact
        sums = np.zeros(int(keys.max()) + 1, dtype=np.int64)
        np.add.at(sums, keys, magnitudes.astype(np.int64))
        if len(values) < 1 << 22:
            return int(sums.max())
    totals: dict[int, int] = {}
    for k, x in zip(keys.tolist(), magnitudes.tolist()):
        totals[k] = totals.get(k, 0) + x
    return max(totals.values())


def _divided(row: IntegerMatrix, g: int) -> IntegerMatrix:
    """``row / g`` for a divisor ``g`` of every entry (unchanged when g is 0 or 1)."""
    if g <= 1:
        return row
    return ExactMatrix.from_rows([[int(x) // g for x in ExactMatrix(row).flat()]]).rep


def _content(entries: list) -> int:
    g = 0
    for x in entries:
        g = gcd(g, int(x))
        if g == 1:
            break
    return g


class _Choice:
    """Earliest-first bases modulo p of one side's rows, remembering the previous round.

    A row found dependent on the rows before it, all of which come before it again, is
    dependent again (the same residues) and is left out of the elimination.  When the
    previous rows all come first and every dependent one is such a row, the previous
    basis is chosen again whole (an independent set spanning them all) and only the
    rows after them are reduced, on the previous echelon form.
    """

    def __init__(self, memo: _Memo, n: int, p: int) -> None:
        self.memo = memo
        self.n = n
        self.p = p
        self._last: tuple[list[Encoded], set[Encoded], BlockEchelonMod] | None = None

    def _known(self, labels: list[Encoded], where: dict[Encoded, int]) -> tuple[set[int], bool]:
        """Positions of the previous round's rows that are dependent again, and whether
        every previous row is present and every dependent one among them."""
        assert self._last is not None
        old, chosen, _ = self._last
        positions = np.fromiter((where.get(x, -1) for x in old), dtype=np.int64, count=len(old))
        dependent = np.fromiter((x not in chosen for x in old), dtype=bool, count=len(old))
        gone = np.flatnonzero(positions < 0)
        present = len(old) if gone.size == 0 else int(gone[0])  # after a row gone, old dependencies prove nothing
        positions, dependent = positions[:present], dependent[:present]
        before = np.maximum.accumulate(np.concatenate([[-1], positions]))[:-1]  # latest new position of the rows before
        again = dependent & (positions > before)
        complete = gone.size == 0 and bool(np.all(again == dependent))
        return set(positions[again].tolist()), complete

    @property
    def echelon(self) -> BlockEchelonMod:
        """The reduced echelon form modulo p of the last basis chosen."""
        assert self._last is not None
        return self._last[2]

    def basis(self, labels: list[Encoded]) -> tuple[list[int], np.ndarray]:
        """Indices of the earliest rows independent of the rows before them, and their residues."""
        where = {x: i for i, x in enumerate(labels)}
        if self._last is not None:
            old, chosen_old, echelon = self._last
            known, complete = self._known(labels, where)
            if complete and all(where[x] < len(old) for x in old):
                # the previous basis again, then the new rows on its echelon form
                kept = sorted(where[x] for x in chosen_old)
                fresh = [] if echelon.size == self.n else echelon.absorb(self.memo.rows(labels[len(old) :]))
                chosen = kept + [len(old) + i for i in fresh]
                self._last = (labels, {labels[i] for i in chosen}, echelon)
                return chosen, self.memo.rows([labels[i] for i in chosen])
            candidates = [i for i in range(len(labels)) if i not in known]
        else:
            candidates = list(range(len(labels)))
        rows = self.memo.rows([labels[i] for i in candidates])
        echelon = BlockEchelonMod(self.n, self.p)
        local = echelon.absorb(rows)
        chosen = [candidates[i] for i in local]
        self._last = (labels, {labels[i] for i in chosen}, echelon)
        return chosen, rows[local]


class _ModularRound:
    """The residues modulo one small prime, memoised across rounds."""

    def __init__(self, model: POMDP, exact: _ExactSteps, p: int) -> None:
        n = model.n_states
        self.p = p
        pairs = model.pairs
        inverses = np.array([pow(d, -1, p) for d in exact.step_dens], dtype=np.int64)  # one per step matrix
        # block i of beside holds M_i, block i of beside_t holds M_i^T, over their denominators
        beside = exact.forward.residues_beside(p, inverses)
        beside_t = exact.backward.residues_beside(p, inverses)
        start = sparse_residues(1, n, [(0, s, v) for s, v in enumerate(model.start) if v], p)[0]

        def product(rows: np.ndarray, m: sparse.csr_matrix) -> np.ndarray:
            return sparse_mod_p(rows, m, p)

        self.beliefs = _Memo(start, beside, pairs, product, prepend=False)
        self.outcomes = _Memo(np.ones(n, dtype=np.int64), beside_t, pairs, product, prepend=True)
        self.histories = _Choice(self.beliefs, n, p)
        self.tests = _Choice(self.outcomes, n, p)


#: At most this many primes for a Chinese-remainder check; beyond it, exact products.
_MAX_CRT_PRIMES = 40
#: Residues of generator images ``g M_ao`` formed at once (int64 entries).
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

    def __init__(self, exact: _ExactSteps, side: str, n: int) -> None:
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


def _vanishes(kernel: _Kernel, generators: Sequence[Encoded], explicit: Sequence[Encoded], rows: _Rows, steps: _Steps) -> bool:
    """Exact proof that ``g M N = 0`` for every generator g and step M, and ``v N = 0``
    for every explicit row v (rows of ``rows``, ``N = kernel``).

    Every entry of those integer products is at most ``bound`` in absolute value
    (``|g|_1 · max row |M|_1 · max |N|``, resp. ``|v|_1 · max |N|``); they are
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
    kernel: IntegerMatrix, generators: Sequence[Encoded], explicit: Sequence[Encoded], rows: _Rows, steps: _Steps
) -> bool:
    """:func:`_vanishes` with exact integer products (entries too large for a few primes)."""
    n = rows.n
    if generators:
        images = ExactMatrix(ExactMatrix.vstack([rows.exact(g) for g in generators], n).rep * steps.beside).flat()  # row g, block i: g M_i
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
    to primitive integers.  A proposal only: :meth:`_Spans._kernel_of` proves it."""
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


class _Spans:
    """Exact proofs that one side's rows lie in the span of a chosen basis, carried
    across rounds: the last proven rows X and their basis S_j."""

    def __init__(self, exact: _ExactSteps, side: str, n: int) -> None:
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
        """Every ``g M`` (g a generator, M a step) and every explicit row lies in the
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


class _ExactADL:
    """Algorithm 1's rank rounds: modular choice, exact certificate, retried per prime."""

    def __init__(self, model: POMDP) -> None:
        self.model = model
        self.n = model.n_states
        self.entries: _Entries = {pair: model.step_entries(*pair) for pair in model.pairs}
        self.exact = _ExactSteps(model, self.entries)
        self.primes = [p for p in SMALL_PRIMES if all(d % p for d in self.exact.denominators)]
        complete = cached_basis(model)  # reused, never computed here
        self.true_rank = None if complete is None else complete.discovery.rank
        self._modular: dict[int, _ModularRound] = {}
        self._spans = {side: _Spans(self.exact, side, self.n) for side in ("b", "u")}
        self._alive: dict[Encoded, bool] = {}
        self._supports = _Memo(
            np.array([v != 0 for v in model.start]),
            self.exact.forward.pattern(),
            model.pairs,
            lambda rows, m: np.asarray((m.T @ rows.T.astype(np.int64)).T) > 0,
            prepend=False,
        )

    def possible(self, histories: Sequence[Encoded]) -> list[Encoded]:
        """The histories of nonzero probability (a nonempty belief support), in order."""
        alive = self._alive
        unseen = [h for h in histories if h not in alive]
        if unseen:
            alive.update(zip(unseen, np.any(self._supports.rows(unseen), axis=1).tolist()))
        return [h for h in histories if alive[h]]

    def rank_round(
        self,
        histories: list[Encoded],
        tests: list[Encoded],
        core_h: list[Encoded] | None,
        core_t: list[Encoded] | None,
    ) -> _Round:
        for p in self.primes:
            if p not in self._modular:
                self._modular[p] = _ModularRound(self.model, self.exact, p)
            found = self._round(self._modular[p], histories, tests, core_h, core_t)
            if found is not None:
                return found
        raise DiscoveryError(f"could not certify an ADL round of task {self.model.name!r} with any prime")

    def _round(
        self,
        mod: _ModularRound,
        histories: list[Encoded],
        tests: list[Encoded],
        core_h: list[Encoded] | None,
        core_t: list[Encoded] | None,
    ) -> _Round | None:
        n, p, exact = self.n, mod.p, self.exact
        b_idx, b_rows = mod.histories.basis(histories)
        u_idx, u_rows = mod.tests.basis(tests)
        # A row of D is independent of the rows before it only if its belief is, so the
        # earliest independent rows of D are among the belief basis (chosen earliest first).
        # A basis of all n states is invertible: then every row of the other one is core.
        core_rows, core_cols = list(b_idx), list(u_idx)
        if len(b_idx) < n or len(u_idx) < n:
            small = matmul_mod_p(b_rows, u_rows.T.copy(), p)
            if len(u_idx) < n:
                core_rows = [b_idx[i] for i in BlockEchelonMod(len(u_idx), p).absorb(small)]
            if len(b_idx) < n:
                core_cols = [u_idx[j] for j in BlockEchelonMod(len(b_idx), p).absorb(np.ascontiguousarray(small.T))]
        rank = len(core_rows)  # a lower bound on the exact rank of D
        if len(core_cols) != rank:
            return None
        found = rank, [histories[i] for i in core_rows], [tests[j] for j in core_cols]
        # Upper bounds, cheapest first: rank D <= n; <= the rank of the whole system-dynamics
        # matrix, when complete discovery has certified it (D is a submatrix of it);
        # <= dim span B = |B basis| once certified; <= dim span U likewise; else the
        # exact rank of B_basis U_basis^T.  Only the spans the bound needs are proven.
        if rank == n or rank == self.true_rank:
            return found
        b_basis, u_basis = [histories[i] for i in b_idx], [tests[j] for j in u_idx]
        if rank == len(b_idx):
            return found if self._spans["b"].certify(histories, b_basis, core_h or [()], mod.histories.echelon) else None
        if rank == len(u_idx):
            return found if self._spans["u"].certify(tests, u_basis, core_t or [()], mod.tests.echelon) else None
        if not (self._spans["b"].certify(histories, b_basis, core_h or [()], mod.histories.echelon) and self._spans["u"].certify(tests, u_basis, core_t or [()], mod.tests.echelon)):
            return None
        b_exact = ExactMatrix.vstack([exact.belief(h) for h in b_basis], n).rep
        u_exact = ExactMatrix.vstack([exact.outcome(t)[0] for t in u_basis], n).rep
        if (b_exact * u_exact.transpose()).rank() != rank:
            return None  # the prime lost a dimension of D
        return found


def _extend(
    core_h: Sequence[Encoded], core_t: Sequence[Encoded], pairs: Sequence[tuple[int, int]]
) -> tuple[list[Encoded], list[Encoded]]:
    histories = list(dict.fromkeys([*core_h, *(h + (pr,) for h in core_h for pr in pairs)]))
    tests = list(dict.fromkeys([*core_t, *((pr,) + t for t in core_t for pr in pairs)]))
    return histories, tests


def _run_adl(
    model: POMDP,
    rank_round: _RankRound,
    possible: Callable[[list[Encoded]], list[Encoded]],
    *,
    max_rounds: int | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> tuple[int, list[Encoded], list[Encoded], tuple[ADLRound, ...]]:
    """Algorithm 1's loop: extend the cores by one step while the rank of D grows;
    ``progress(rank, |S|)`` after each round (the rank of D is at most |S|)."""
    pairs = model.pairs
    histories = possible([(), *((pr,) for pr in pairs)])
    tests: list[Encoded] = [(pr,) for pr in pairs]
    rounds: list[ADLRound] = []
    rank, core_h, core_t = rank_round(histories, tests, None, None)
    rounds.append(ADLRound(len(histories), len(tests), rank))
    if progress is not None:
        progress(rank, model.n_states)
    limit = max_rounds if max_rounds is not None else model.n_states + 1
    while len(rounds) < limit:
        histories, tests = _extend(core_h, core_t, pairs)
        histories = possible(histories)
        new_rank, new_h, new_t = rank_round(histories, tests, core_h, core_t)
        rounds.append(ADLRound(len(histories), len(tests), new_rank))
        if progress is not None:
            progress(new_rank, model.n_states)
        if new_rank <= rank:  # the paper's stopping rule
            break
        rank, core_h, core_t = new_rank, new_h, new_t
    return rank, core_h, core_t, tuple(rounds)


def _result(
    rank: int,
    core_h: Sequence[Encoded],
    core_t: Sequence[Encoded],
    rounds: tuple[ADLRound, ...],
    *,
    method: str,
    tolerance: float | None = None,
) -> ADLResult:
    # ADL does not compute the spans' dimensions (None): only complete discovery does.
    discovery = Discovery(
        rank=rank,
        core_tests=tuple(core_t),
        core_histories=tuple(core_h),
        belief_dimension=None,
        test_dimension=None,
        belief_histories=tuple(core_h),
        test_basis=tuple(core_t),
        rounds=len(rounds),
        method=method,
        tolerance=tolerance,
    )
    return ADLResult(discovery=discovery, rounds=rounds)


#: ADL runs by model (with their exact vectors), dropped with the model.
_CACHE: WeakKeyDictionary[POMDP, tuple[ADLResult, _ExactSteps]] = WeakKeyDictionary()


def _adl_exact(model: POMDP, progress: Callable[[int, int], None] | None = None) -> tuple[ADLResult, _ExactSteps]:
    cached = _CACHE.get(model)
    if cached is None:
        run = _ExactADL(model)
        rank, core_h, core_t, rounds = _run_adl(model, run.rank_round, run.possible, progress=progress)
        cached = _CACHE[model] = (_result(rank, core_h, core_t, rounds, method="adl"), run.exact)
    return cached


def adl(model: POMDP, *, progress: Callable[[int, int], None] | None = None) -> ADLResult:
    """Run Algorithm 1 exactly; its ``discovery.rank`` may be below the true rank.
    ``progress(rank, |S|)`` is called after each round (cached runs report nothing)."""
    return _adl_exact(model, progress)[0]


def adl_basis(model: POMDP) -> ExactBasis:
    """The ADL result with the exact core vectors, for :func:`psrverify.psr.model.build_psr`."""
    result, exact = _adl_exact(model)
    n = model.n_states
    found = result.discovery
    outcomes = [exact.outcome(t) for t in found.core_tests]
    return ExactBasis(
        discovery=found,
        belief_rows=ExactMatrix.vstack([exact.belief(h) for h in found.core_histories], n).rep,
        outcome_rows=ExactMatrix.vstack([row for row, _ in outcomes], n).rep,
        outcome_denominators=tuple(den for _, den in outcomes),
    )


def adl_float(model: POMDP, *, tol: float | None = None) -> ADLResult:
    """Algorithm 1 in float64; ranks by SVD with ``tol`` (default: numpy's tolerance)."""
    fm = model.to_float()
    ones = np.ones(model.n_states)

    def belief(h: Encoded) -> np.ndarray:
        return fm.advance(fm.start, h)

    def outcome(t: Encoded) -> np.ndarray:
        vector = ones
        for a, o in reversed(t):
            vector = fm.step(a, o) @ vector
        return vector

    def possible(histories: list[Encoded]) -> list[Encoded]:
        return [h for h in histories if belief(h).sum() > 0.0]

    def rank_round(
        histories: list[Encoded], tests: list[Encoded], _core_h: list[Encoded] | None, _core_t: list[Encoded] | None
    ) -> _Round:
        b = np.array([belief(h) / belief(h).sum() for h in histories])
        u = np.array([outcome(t) for t in tests]).T
        d = b @ u
        r = float_rank(d, tol=tol)
        cols = _greedy(d.T, r)
        rows = _greedy(d, r)
        return r, [histories[i] for i in rows], [tests[j] for j in cols]

    rank, core_h, core_t, rounds = _run_adl(model, rank_round, possible)
    return _result(rank, core_h, core_t, rounds, method="adl-float", tolerance=tol)


def _greedy(rows: np.ndarray, count: int) -> list[int]:
    """Earliest rows that raise the numerical rank, up to ``count`` of them."""
    chosen: list[int] = []
    for i in range(rows.shape[0]):
        if len(chosen) == count:
            break
        if float_rank(rows[chosen + [i]]) > len(chosen):
            chosen.append(i)
    return chosen
