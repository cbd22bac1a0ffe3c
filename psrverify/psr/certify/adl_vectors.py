"""The vectors of ADL's system-dynamics matrix D = B U^T, memoised across rounds: the
rows ``b0 T_h`` (beliefs) and ``u_t`` (outcome vectors, as rows) modulo a prime, their
supports, and exactly, each new one its parent times one step ``T_ao``."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from fractions import Fraction
from functools import cached_property
from math import gcd, lcm

import numpy as np
from scipy import sparse

from psrverify.linalg import (
    ExactMatrix,
    IntegerMatrix,
    SparseInteger,
)
from psrverify.pomdp import POMDP, Encoded

__all__ = ["Entries", "Memo", "Steps", "ExactSteps"]

#: The nonzero entries (s, s', P(s', o | s, a)) of every step matrix, by (a, o).
Entries = dict[tuple[int, int], tuple[tuple[int, int, Fraction], ...]]


class Memo:
    """Row vectors along histories (``b0 T_h``, appended steps) or tests (``u_t`` as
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


class Steps:
    """Integer step matrices (numerators over their denominators) of one direction, by
    their nonzero entries: rows times ``T_ao`` for beliefs, times ``T_ao^T`` for tests.
    Entry k is ``T_block[k][row[k], col[k]] = value[k]``."""

    def __init__(self, n: int, pairs: Sequence[tuple[int, int]], block: np.ndarray, row: np.ndarray, col: np.ndarray, value: np.ndarray) -> None:
        self.n = n
        self.count = len(pairs)
        self._pairs = {pair: i for i, pair in enumerate(pairs)}
        self._block, self._row, self._col, self._value = block, row, col, value
        self._offsets = np.searchsorted(block, np.arange(self.count + 1))  # entries sorted by block
        self._sparse: dict[tuple[int, int], SparseInteger] = {}
        self._residues: dict[int, sparse.csr_matrix] = {}
        #: The largest row sum of |T| over every step: bounds |(v T)_j| by |v|_1 times it.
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


class ExactSteps:
    """The model's step matrices exactly, as integer matrices over their denominators."""

    def __init__(self, model: POMDP, entries: Entries) -> None:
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
        self.forward = Steps(n, pairs, b, r, c, v)
        self.backward = Steps(n, pairs, b, c, r, v)
        start, _ = ExactMatrix.from_fractions([model.start]).numer_denom()
        self._beliefs: dict[Encoded, IntegerMatrix] = {(): start}
        self._outcomes: dict[Encoded, tuple[IntegerMatrix, int]] = {(): (ExactMatrix.from_rows([[1] * n]).rep, 1)}

    def belief(self, history: Encoded) -> IntegerMatrix:
        """``b0 T_h`` scaled by a positive rational to a primitive integer row."""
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
