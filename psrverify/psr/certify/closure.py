"""The modular choice and the exact certificates of complete discovery
(:mod:`psrverify.psr.discovery.closure`).

1. Both closures run breadth first (shortest histories/tests first) modulo a
   small prime (below 2**26, numpy int64 arithmetic) to *choose* bases
   quickly; only basis vectors are extended (:func:`closure_mod_p`).
2. The chosen vectors are then recomputed exactly (:func:`exact_vectors`) and the
   result is *certified* with exact integer arithmetic only
   (:func:`certify_closed`): the basis rows have full rank (their rank modulo the
   small prime is full, and a nonzero minor mod p is nonzero over Z); an exact
   integer kernel ``N`` with ``B N = 0`` and ``rank N = |S| - dim B`` spans exactly
   the annihilator of ``B``; and ``B T_ao N = 0`` for every (a, o) proves ``B`` is
   closed.  The same for ``U`` with a left kernel.  Finally ``rank(D)``
   (:func:`dynamics_rank`): D = B Uᵀ is formed modulo primes only, and its rank
   modulo p reaching ``min(dim B, dim U)`` proves the rank (it can be no larger);
   only when it falls short is the exact integer product formed and ranked.  The
   chosen core submatrix is nonsingular (nonzero determinant modulo the 62-bit
   :data:`~psrverify.linalg.PRIME`).  When both spans are all of Q^n, B and U are
   square and proven nonsingular, so D is too and needs no product at all.

Everything is sparse where the model is: the step matrices are
:class:`~psrverify.linalg.SparseInteger` (exact) and ``scipy.sparse`` residues,
so no ``|S| x |S|`` matrix per (a, o) is ever formed; a round of candidates is
formed in chunks (:data:`_CANDIDATES`), by one product with every step stacked (a
sparse product when most candidates are zero), and only its distinct nonzero
candidates reach the echelon (:class:`~psrverify.linalg.SparseBlockEchelonMod`, which
chooses as a row-by-row elimination does); it stops when the span is full.  On the
870-state Tag problem: 1.5 s, 10x faster than with every candidate reduced densely
(``benchmarks/bench_discovery.py --previous tag``).
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import sparse

from psrverify.linalg import (
    PRIME,
    ExactMatrix,
    IntegerMatrix,
    SparseBlockEchelonMod,
    SparseInteger,
    pivots_mod_p,
    product_mod_p,
)
from psrverify.pomdp import POMDP, Encoded

__all__ = [
    "Closure",
    "model_denominators",
    "closure_mod_p",
    "step_residues",
    "exact_vectors",
    "with_seed_denominators",
    "sparse_row",
    "certify_closed",
    "dynamics_rank",
]


def model_denominators(model: POMDP) -> set[int]:
    """Every denominator of the model's step matrices and start belief."""
    # A step's least common denominator has the prime factors of all its entries' denominators.
    dens = {x.denominator for x in model.start}
    dens.update(model.integer_step_entries(a, o)[1] for a, o in model.pairs)
    return dens


@dataclass
class Closure:
    """The basis a closure chose, in order: each vector's label and how it was made."""

    labels: list[Encoded]
    parents: list[tuple[int, int] | None]  # (parent basis index, ao index) or None for a seed
    rounds: int

    def add(
        self,
        j: int,
        frontier: list[int],
        seeds: Sequence[tuple[Encoded, np.ndarray]],
        pairs: Sequence[tuple[int, int]],
        *,
        prepend: bool,
    ) -> None:
        """Record candidate ``j`` of the round that extends ``frontier`` (the seeds when empty)."""
        if not frontier:
            self.labels.append(seeds[j][0])
            self.parents.append(None)
            return
        # candidate j is frontier[j // width] extended by pairs[j % width]
        width = len(pairs)
        parent, i = frontier[j // width], j % width
        label = self.labels[parent]
        self.labels.append(((pairs[i],) + label) if prepend else (label + (pairs[i],)))
        self.parents.append((parent, i))


def closure_mod_p(
    seeds: Sequence[tuple[Encoded, np.ndarray]],
    steps: Sequence[sparse.csr_matrix],
    pairs: Sequence[tuple[int, int]],
    n: int,
    p: int,
    *,
    prepend: bool,
) -> Closure:
    """Breadth-first closure of row vectors under ``v -> v steps[i]`` modulo p.

    Candidates of a round are ordered by (frontier position, ao); the earliest
    ones independent of the basis (and of each other) join it, and only they
    are extended in the next round.  A round is formed and absorbed in chunks of
    about :data:`_CANDIDATES` rows, in order (greedy earliest-first picks the same
    rows chunk by chunk as all at once), and stops once the span is full.  Only the
    *distinct nonzero* candidates of a chunk reach the echelon (:func:`_distinct_nonzero`).
    """
    closure = Closure(labels=[], parents=[], rounds=0)
    basis = SparseBlockEchelonMod(n, p)
    stacked = _stacked_steps(steps)
    seed_block = np.array([row for _, row in seeds], dtype=np.int64).reshape(len(seeds), n) % p
    frontier: list[int] = []  # basis indices extended in the current round; [] = the seeds
    frontier_rows = np.zeros((0, n), dtype=np.int64)
    width = len(pairs)
    per_chunk = max(1, _CANDIDATES // max(1, width))
    sparse_next = False
    while True:
        closure.rounds += 1
        chosen: list[int] = []
        chosen_rows: list[np.ndarray] = []
        if not frontier:
            chunks: Iterable[tuple[int, np.ndarray, np.ndarray]] = [
                (0, np.flatnonzero(seed_block.any(axis=1)), seed_block[seed_block.any(axis=1)])
            ]
        else:
            chunks = (
                (lo * width, *_candidates(frontier_rows[lo : lo + per_chunk], stacked, p, sparse_product=sparse_next))
                for lo in range(0, len(frontier), per_chunk)
            )
        for offset, index, block in chunks:
            if frontier:  # the density of this chunk chooses how the next is formed
                formed = min(per_chunk, len(frontier) - offset // width) * width * n
                sparse_next = bool(np.count_nonzero(block) < _SPARSE_CANDIDATES * formed)
            keep = _distinct_nonzero(block, p)
            if not keep.size:
                continue
            block, index = block[keep], index[keep]
            for local in basis.absorb(block):
                j = offset + int(index[local])
                chosen.append(len(closure.labels))
                chosen_rows.append(block[local])
                closure.add(j, frontier, seeds, pairs, prepend=prepend)
            if basis.size == n:
                break
        if not chosen or basis.size == n:
            break  # an empty round, or a full-dimensional span: closed
        frontier = chosen
        frontier_rows = np.array(chosen_rows, dtype=np.int64)
    return closure


#: Candidate rows formed and absorbed at once (bounds a round's memory on large models).
_CANDIDATES = 8192


def _stacked_steps(steps: Sequence[sparse.csr_matrix]) -> sparse.csr_matrix:
    """``[steps[0]ᵀ; steps[1]ᵀ; ...]``: every step's transpose stacked, as one CSR matrix,
    so a frontier is extended by all steps in one sparse product (:func:`_candidates`)."""
    if not steps:
        return sparse.csr_matrix((0, 0), dtype=np.int64)
    n = steps[0].shape[0]
    parts = [step.tocoo() for step in steps]
    rows = np.concatenate([k * n + part.col for k, part in enumerate(parts)]).astype(np.int64)
    cols = np.concatenate([part.row for part in parts]).astype(np.int64)
    values = np.concatenate([part.data for part in parts]).astype(np.int64)
    return sparse.csr_matrix((values, (rows, cols)), shape=(len(steps) * n, n))


def _candidates(
    rows: np.ndarray, stacked: sparse.csr_matrix, p: int, *, sparse_product: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero ``rows[i] · steps[k]`` modulo p, in (i, k) order: their indices
    ``i * len(steps) + k`` and the rows (``stacked`` is :func:`_stacked_steps` of the steps).

    The product is formed densely, or with ``sparse_product`` as a sparse product whose
    nonzeros alone are scattered into the rows: much faster when most candidates are
    zero (Tag: 94%), slower when few are.  Both give the same rows.
    """
    count, n = rows.shape
    width = stacked.shape[0] // n if n else 0
    # residues times sparse residue matrices: exact int64 sums of few products.
    if sparse_product:
        product = (stacked @ sparse.csc_matrix(rows.T)).tocoo()
        values = product.data % p
        live = values != 0
        step, column = np.divmod(product.row[live], n)  # row k n + c of the product
        index, slot = np.unique(product.col[live] * width + step, return_inverse=True)
        block = np.zeros((index.size, n), dtype=np.int64)
        block[slot, column] = values[live]
        return index, block
    dense = np.asarray(stacked @ rows.T)
    dense %= p
    cube = dense.reshape(width, n, count)  # cube[k, c, i] = (rows[i] · steps[k])[c]
    index = np.flatnonzero(cube.any(axis=1).T)  # i * width + k, ascending: (i, k) order
    return index, cube[index % width, :, index // width]


#: Below this fraction of nonzero candidate entries, :func:`_candidates` forms the next
#: chunk as a sparse product.
_SPARSE_CANDIDATES = 1 / 16


def _distinct_nonzero(block: np.ndarray, p: int) -> np.ndarray:
    """Indices, ascending, of the rows of ``block`` (residues mod p) that are nonzero and
    not a multiple of an earlier row: the only ones greedy earliest-first can pick.

    A zero row, or a nonzero multiple of an earlier row of the chunk, lies in the span
    of the basis and the rows before it, so greedy earliest-first never picks it, and
    leaving it out changes no other row's span.  On Tag 94% of the candidates are zero
    (the observation is impossible).

    Each row, scaled to leading entry 1, gets a fingerprint (a fixed weighted sum mod p):
    proportional rows share it, so a row with a fingerprint of its own is distinct, and
    only rows sharing one are compared entry by entry.
    """
    alive = np.flatnonzero(block.any(axis=1))
    if alive.size <= 1:
        return alive
    rows = block[alive]
    count, n = rows.shape
    inverse = _inverse_mod_p(rows[np.arange(count), (rows != 0).argmax(axis=1)], p)
    fingerprint = _weighted_sums(rows, p) * inverse % p
    order = np.argsort(fingerprint, kind="stable")
    same = fingerprint[order[1:]] == fingerprint[order[:-1]]
    if not same.any():
        return alive
    shared = np.zeros(count, dtype=bool)
    shared[order[1:][same]] = True
    shared[order[:-1][same]] = True
    suspects = np.flatnonzero(shared)  # ascending: the earliest of equal rows is kept
    normal = rows[suspects] * inverse[suspects, None] % p  # leading entry 1: equal iff proportional
    seen: set[bytes] = set()
    keep = np.ones(count, dtype=bool)
    for r, index in enumerate(suspects):
        key = normal[r].tobytes()
        if key in seen:
            keep[index] = False
        else:
            seen.add(key)
    return alive[keep]


def _weighted_sums(rows: np.ndarray, p: int) -> np.ndarray:
    """``rows · w mod p`` for fixed pseudo-random weights ``w`` below 2**20, exactly: int64
    sums of at most 2**16 products below 2**46 (longer rows are summed in pieces)."""
    n = rows.shape[1]
    weights: np.ndarray = np.random.default_rng(20261218).integers(1, 1 << 20, size=(n,), dtype=np.int64)
    out = np.zeros(rows.shape[0], dtype=np.int64)
    for lo in range(0, n, 1 << 16):
        out = (out + rows[:, lo : lo + (1 << 16)] @ weights[lo : lo + (1 << 16)]) % p
    return out


def _inverse_mod_p(values: np.ndarray, p: int) -> np.ndarray:
    """``values ** (p - 2) mod p`` elementwise: the inverses of nonzero residues modulo the
    prime ``p`` < 2**26 (int64 squares stay below 2**52)."""
    out = np.ones_like(values)
    power = values % p
    e = p - 2
    while e:
        if e & 1:
            out = out * power % p
        power = power * power % p
        e >>= 1
    return out


def exact_vectors(
    closure: Closure,
    seeds: Sequence[dict[int, int]],
    steps_int: Sequence[SparseInteger],
    denominators: Sequence[int],
) -> tuple[list[dict[int, int]], list[int]]:
    """Each basis vector exactly, along the closure's parent links, as a sparse integer
    row ``{state: value}`` and its denominator (vector = row / denominator): a product
    visits only the row's nonzeros and, for each, the step's nonzeros in its row."""
    rows: list[dict[int, int]] = []
    dens: list[int] = []
    seed_iter = iter(seeds)
    for parent in closure.parents:
        if parent is None:
            rows.append(next(seed_iter))
            dens.append(1)
            continue
        index, i = parent
        rows.append(steps_int[i].left_sparse(rows[index]))
        dens.append(dens[index] * denominators[i])
    return rows, dens


def sparse_row(row: IntegerMatrix) -> dict[int, int]:
    """The nonzeros of a 1 x n integer row, ``{column: value}``."""
    return {j: int(x) for j, x in enumerate(ExactMatrix(row).flat()) if x}


def certify_closed(basis: IntegerMatrix, steps_int: Sequence[SparseInteger], p: int = PRIME) -> bool:
    """Exact proof that the row space of ``basis`` (full row rank) is closed under every step."""
    k, n = basis.nrows(), basis.ncols()
    if ExactMatrix(basis).rank(modulo=p) != k:
        return False
    if k == n:
        return True
    kernel, nullity = ExactMatrix(basis).kernel()
    if nullity != n - k:
        return False
    if ExactMatrix(kernel).rank(modulo=p) != nullity or not ExactMatrix(basis * kernel).is_zero():
        return False
    return all(ExactMatrix(basis * step.times(kernel)).is_zero() for step in steps_int)


def step_residues(step: SparseInteger, denominator: int, p: int) -> sparse.csr_matrix:
    """The residues of ``step / denominator`` modulo p, as a sparse int64 matrix."""
    inverse = pow(denominator, -1, p)
    r = step.residues(p)
    r.data = r.data * inverse % p
    return r


def dynamics_rank(b_int: IntegerMatrix, u_int: IntegerMatrix, p: int) -> tuple[int, list[int], list[int]] | None:
    """``rank(D)`` of ``D = B Uᵀ`` (B, U of full row rank, proven), with the earliest core
    rows and columns modulo ``p``, certified; None if this prime's choice fails.

    D is formed modulo primes only: ``rank(D) <= min(|B|, |U|)``, and a rank modulo the
    62-bit :data:`PRIME` reaching that bound proves it (a nonzero minor mod p is nonzero).
    Only when it falls short is the exact integer product formed and ranked.

    When both bases span all of Q^n (Tag, RockSample, the maze) no product is needed:
    B and U are square and nonsingular (their full rank modulo PRIME is proven by
    :func:`certify_closed`), so D is nonsingular and every row and column is a core one,
    the choice the greedy search makes too.
    """
    n = b_int.ncols()
    if b_int.nrows() == u_int.nrows() == n:
        return n, list(range(n)), list(range(n))
    return _dynamics_rank_mod_p(b_int, u_int, p)


def _dynamics_rank_mod_p(b_int: IntegerMatrix, u_int: IntegerMatrix, p: int) -> tuple[int, list[int], list[int]] | None:
    """:func:`dynamics_rank` from D's residues: the choice by rref pivots modulo ``p``,
    the rank and the core minor certified modulo :data:`PRIME`."""
    d_p = product_mod_p(b_int, u_int, p)
    test_cols = pivots_mod_p(d_p)  # rref pivots: greedy earliest-first columns
    hist_rows = pivots_mod_p(d_p.transpose())
    bound = min(b_int.nrows(), u_int.nrows())
    if len(test_cols) == bound:
        rank = bound
    else:
        rank = (b_int * u_int.transpose()).rank()
    if len(test_cols) != rank or len(hist_rows) != rank:
        return None
    # The core minor D[hist_rows, test_cols] = B[hist_rows] U[test_cols]ᵀ, modulo PRIME.
    if rank and product_mod_p(ExactMatrix(b_int).submatrix(hist_rows), ExactMatrix(u_int).submatrix(test_cols), PRIME).rank() != rank:
        return None
    return rank, hist_rows, test_cols


def with_seed_denominators(closure: Closure, dens: list[int], seed_dens: Iterator[int]) -> list[int]:
    """Multiply every vector's denominator by the denominator of the seed it grew from."""
    root: list[int] = []
    for index, parent in enumerate(closure.parents):
        root.append(next(seed_dens) if parent is None else root[parent[0]])
    return [d * r for d, r in zip(dens, root)]
