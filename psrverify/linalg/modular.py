"""The modular-residue backend: residues modulo a prime, exact int64 products, and the
echelon bases that *choose* rows fast (every choice that matters is certified exactly
elsewhere: a matrix of full rank modulo p has full rank over Q, a nonzero minor mod p
is nonzero).

The small primes :data:`SMALL_PRIMES` are below 2**26, so numpy int64 products cannot
overflow (:class:`EchelonMod`, :func:`matmul_mod_p`); the 62-bit :data:`PRIME` only
certifies (a nonzero determinant modulo it proves a minor nonzero).
"""

from __future__ import annotations

from collections.abc import Sequence
from fractions import Fraction
from typing import TypeAlias

import flint
import numpy as np
from scipy import sparse

from psrverify.errors import LinalgError

__all__ = [
    "PRIME",
    "SMALL_PRIMES",
    "ModularMatrix",
    "primes_below",
    "mod_p_vector",
    "matmul_mod_p",
    "sparse_mod_p",
    "sparse_residues",
    "product_mod_p",
    "pivots_mod_p",
    "EchelonMod",
    "BlockEchelonMod",
    "SparseBlockEchelonMod",
]

#: A modulus for certificates (nonzero minors): the largest prime below 2**62.
PRIME = (1 << 62) - 57

#: Primes below 2**26 for :class:`EchelonMod`: int64 products of two residues stay
#: below 2**52, so sums of up to 2048 of them cannot overflow.
SMALL_PRIMES = (67108859, 67108837, 67108819)

#: flint's matrix of residues modulo a word-size prime.
ModularMatrix: TypeAlias = flint.nmod_mat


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
        raise LinalgError(f"fewer than {count} primes below {limit}")
    return out



def mod_p_vector(values: Sequence[Fraction], p: int = PRIME) -> list[int]:
    """Residues of Fractions modulo ``p`` (denominators must be prime to ``p``)."""
    return [(v.numerator % p) * pow(v.denominator, -1, p) % p for v in values]


def matmul_mod_p(a: np.ndarray, b: np.ndarray, p: int) -> np.ndarray:
    """``a @ b mod p`` for int64 residues below ``p`` < 2**26, exactly, through float64 BLAS.

    ``a`` is split into 13-bit halves, so every product is below 2**39 and every
    sum of up to 2**14 of them is an integer float64 holds exactly; longer inner
    dimensions are split into blocks.
    """
    if not 1 < p < 1 << 26:
        raise LinalgError(f"p must be a prime below 2**26, got {p}")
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
            raise LinalgError(f"p must be a prime below 2**26, got {p}")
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


def product_mod_p(a: flint.fmpz_mat, b_transposed: flint.fmpz_mat, p: int) -> ModularMatrix:
    """``a · bᵀ`` modulo ``p`` from the residues of both (never forming the exact product)."""
    return flint.nmod_mat(a, p) * flint.nmod_mat(b_transposed, p).transpose()



def pivots_mod_p(matrix: ModularMatrix) -> list[int]:
    """Indices of the earliest linearly independent *columns* modulo p (the rref pivots;
    for rows, pass the transpose), reading the reduced form entry by entry: at most
    ``rank + ncols`` entries, never all of them.

    >>> pivots_mod_p(flint.nmod_mat([[0, 2, 4, 1], [0, 1, 2, 3]], 7))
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
