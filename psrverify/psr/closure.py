"""Complete discovery: the exact linear dimension of a POMDP and its shortest core tests.

The reachable unnormalised beliefs ``b0 M_h`` span a subspace ``B`` closed under
``b -> b M_ao``; the outcome vectors ``u_t = M_t 1`` of non-empty tests span a
subspace ``U`` closed under ``u -> M_ao u``.  The system-dynamics matrix is
``D = B U`` restricted to these spans, so ``rank(D) = rank(B_basis · U_basis)``:
the true dimension of the linear PSR (DESIGN.md, gap 1: the paper's ADL can
stop short of it).

How it is computed, and why it is exact:

1. Both closures run breadth first (shortest histories/tests first) modulo a
   small prime (below 2**26, numpy int64 arithmetic) to *choose* bases
   quickly; only basis vectors are extended.
2. The chosen vectors are then recomputed exactly (:mod:`psrverify.linalg`) and the
   result is *certified* with exact integer arithmetic only:
   the basis rows have full rank (their rank modulo the small prime is full,
   and a nonzero minor mod p is nonzero over Z); an exact integer kernel ``N`` with
   ``B N = 0`` and ``rank N = |S| - dim B`` spans exactly the annihilator of
   ``B``; and ``B M_ao N = 0`` for every (a, o) proves ``B`` is closed.  The
   same for ``U`` with a left kernel.  Finally ``rank(D)``: D = B Uᵀ is formed
   modulo primes only, and its rank modulo p reaching ``min(dim B, dim U)``
   proves the rank (it can be no larger); only when it falls short is the exact
   integer product formed and ranked.  The chosen core submatrix is nonsingular
   (nonzero determinant modulo the 62-bit :data:`~psrverify.linalg.PRIME`).
   When both spans are all of Q^n, B and U are square and proven nonsingular, so
   D is too and needs no product at all.

Everything is sparse where the model is: the step matrices are
:class:`~psrverify.linalg.SparseInteger` (exact) and ``scipy.sparse`` residues,
so no ``|S| x |S|`` matrix per (a, o) is ever formed; a round of candidates is
formed in chunks (:data:`_CANDIDATES`), by one product with every step stacked (a
sparse product when most candidates are zero), and only its distinct nonzero
candidates reach the echelon (:class:`~psrverify.linalg.SparseBlockEchelonMod`, which
chooses as a row-by-row elimination does); it stops when the span is full.  On the
870-state Tag problem: 1.5 s, 10x faster than with every candidate reduced densely
(``benchmarks/bench_discovery.py --previous tag``).
3. If any certificate fails (an unlucky prime), the search is repeated with
   another prime; a model whose denominators the prime divides is reduced with
   another prime too.

A float64 variant (:func:`discover_float`) runs the same search with a stated
tolerance; it proves nothing and is there to be compared.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np
from scipy import sparse

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    PRIME,
    SMALL_PRIMES,
    ExactMatrix,
    IntegerMatrix,
    RationalMatrix,
    SparseBlockEchelonMod,
    SparseInteger,
    float_rank,
    pivots_mod_p,
    product_mod_p,
    sparse_residues,
)
from psrverify.pomdp import POMDP, Encoded

__all__ = [
    "Discovery",
    "ExactBasis",
    "discover",
    "discover_float",
    "exact_basis",
    "cached_basis",
    "clear_cache",
    "DEFAULT_FLOAT_TOLERANCE",
]

#: Relative residual below which the float search calls a vector dependent.
DEFAULT_FLOAT_TOLERANCE = 1e-10


@dataclass(frozen=True)
class Discovery:
    """What a discovery found.

    Attributes:
        rank: dimension of the linear PSR (rank of the system-dynamics matrix).
        core_tests: shortest tests whose predictions form the PSR state.
        core_histories: histories h with P(Q|H) invertible.
        belief_dimension: dimension of the span of reachable beliefs (None when
            the method does not compute it, as the paper's ADL).
        test_dimension: dimension of the span of test outcome vectors (or None).
        belief_histories: histories whose beliefs form the chosen basis of that span.
        test_basis: tests whose outcome vectors form the chosen basis of theirs.
        rounds: breadth-first rounds until both spans closed.
        method: ``"exact"`` (certified) or ``"float"``.
        tolerance: the float method's relative tolerance, else None.
    """

    rank: int
    core_tests: tuple[Encoded, ...]
    core_histories: tuple[Encoded, ...]
    belief_dimension: int | None
    test_dimension: int | None
    belief_histories: tuple[Encoded, ...]
    test_basis: tuple[Encoded, ...]
    rounds: int
    method: str
    tolerance: float | None = None

    @property
    def longest_core_test(self) -> int:
        return max((len(t) for t in self.core_tests), default=0)


@dataclass(frozen=True, eq=False)
class ExactBasis:
    """The exact vectors behind a certified :class:`Discovery`, for building the PSR,
    as integer rows (no rational is formed until one is needed).

    ``belief_rows[i]`` is the unnormalised belief after ``core_histories[i]``
    scaled by some positive rational; ``outcome_rows[j] / outcome_denominators[j]``
    is exactly ``u`` of ``core_tests[j]``.
    """

    discovery: Discovery
    belief_rows: IntegerMatrix
    outcome_rows: IntegerMatrix
    outcome_denominators: tuple[int, ...]
    #: Every certified belief basis vector (rows as ``belief_rows``, in the order of
    #: ``discovery.belief_histories``; row 0 is the scaled start belief): its row space
    #: contains every reachable belief and is certified closed under every step.
    belief_basis: IntegerMatrix | None = None

    @property
    def core_beliefs(self) -> RationalMatrix:
        """The core beliefs as rows (scaled as ``belief_rows``)."""
        return ExactMatrix(self.belief_rows).to_rational()

    @property
    def core_outcomes(self) -> RationalMatrix:
        """The core tests' outcome vectors u_q, exactly, as the columns of an n x r matrix."""
        rows = self.outcome_rows.transpose()
        dens = self.outcome_denominators
        return ExactMatrix(rows).divided_columns(dens)


def _denominators(model: POMDP) -> set[int]:
    """Every denominator of the model's step matrices and start belief."""
    # A step's least common denominator has the prime factors of all its entries' denominators.
    dens = {x.denominator for x in model.start}
    dens.update(model.integer_step_entries(a, o)[1] for a, o in model.pairs)
    return dens


@dataclass
class _Closure:
    labels: list[Encoded]
    parents: list[tuple[int, int] | None]  # (parent basis index, ao index) or None for a seed
    rounds: int


def _closure_mod_p(
    seeds: Sequence[tuple[Encoded, np.ndarray]],
    steps: Sequence[sparse.csr_matrix],
    pairs: Sequence[tuple[int, int]],
    n: int,
    p: int,
    *,
    prepend: bool,
) -> _Closure:
    """Breadth-first closure of row vectors under ``v -> v steps[i]`` modulo p.

    Candidates of a round are ordered by (frontier position, ao); the earliest
    ones independent of the basis (and of each other) join it, and only they
    are extended in the next round.  A round is formed and absorbed in chunks of
    about :data:`_CANDIDATES` rows, in order (greedy earliest-first picks the same
    rows chunk by chunk as all at once), and stops once the span is full.

    Only the *distinct nonzero* candidates of a chunk reach the echelon
    (:func:`_distinct_nonzero`): a zero row, or a nonzero multiple of an earlier row
    of the chunk, lies in the span of the basis and the rows before it, so greedy
    earliest-first never picks it, and leaving it out changes no other row's span.
    On Tag 94% of the candidates are zero (the observation is impossible).
    """
    closure = _Closure(labels=[], parents=[], rounds=0)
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
                if not frontier:
                    closure.labels.append(seeds[j][0])
                    closure.parents.append(None)
                else:
                    # candidate j is frontier[j // width] extended by pairs[j % width]
                    parent, i = frontier[j // width], j % width
                    label = closure.labels[parent]
                    closure.labels.append(((pairs[i],) + label) if prepend else (label + (pairs[i],)))
                    closure.parents.append((parent, i))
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


def _exact_vectors(
    closure: _Closure,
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


def _sparse_row(row: IntegerMatrix) -> dict[int, int]:
    """The nonzeros of a 1 x n integer row, ``{column: value}``."""
    return {j: int(x) for j, x in enumerate(ExactMatrix(row).flat()) if x}


def _certify_closed(basis: IntegerMatrix, steps_int: Sequence[SparseInteger], p: int = PRIME) -> bool:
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


#: Certified discoveries by model, dropped with the model (models are compared by identity).
_CACHE: WeakKeyDictionary[POMDP, ExactBasis] = WeakKeyDictionary()


def clear_cache() -> None:
    """Forget every cached discovery (benchmarks time discovery from scratch)."""
    _CACHE.clear()


def _discover_exact(model: POMDP) -> ExactBasis:
    found = _CACHE.get(model)
    if found is None:
        found = _CACHE[model] = _search_exact(model)
    return found


def _search_exact(model: POMDP) -> ExactBasis:
    pairs = model.pairs
    n = model.n_states
    # Sparse throughout: no |S| x |S| matrix is formed, exact or modular.
    split = [model.integer_step_entries(a, o) for a, o in pairs]
    steps_int = [SparseInteger(n, n, entries) for entries, _ in split]
    steps_int_t = [m.transpose() for m in steps_int]
    step_dens = [den for _, den in split]
    start_int, _ = ExactMatrix.from_fractions([model.start]).numer_denom()
    one_step = [m.row_sums() for m in steps_int]  # d_ao u of each one-step test, as a row
    denominators = _denominators(model)
    for p in SMALL_PRIMES:
        if any(d % p == 0 for d in denominators):
            continue  # this prime cannot invert the model's numbers
        residues = [_step_residues(m, d, p) for m, d in zip(steps_int, step_dens)]
        beliefs = _closure_mod_p(
            [((), sparse_residues(1, n, [(0, s, v) for s, v in enumerate(model.start) if v], p)[0])],
            residues, pairs, n, p, prepend=False,
        )
        ones_p = np.ones(n, dtype=np.int64)
        tests = _closure_mod_p(
            [((pair,), r @ ones_p % p) for pair, r in zip(pairs, residues)],
            [r.T.tocsr() for r in residues],
            pairs, n, p, prepend=True,
        )
        seed_of = dict(zip(pairs, range(len(pairs))))
        belief_rows, _ = _exact_vectors(beliefs, [_sparse_row(start_int)], steps_int, step_dens)  # scaled beliefs: enough
        test_seed_index = [seed_of[label[0]] for label, parent in zip(tests.labels, tests.parents) if parent is None]
        test_rows, test_dens = _exact_vectors(
            tests, [_sparse_row(one_step[i]) for i in test_seed_index], steps_int_t, step_dens
        )
        # The seeds' own denominators: a one-step test's row is d_ao u, the start's is d b0.
        seed_dens = iter(step_dens[i] for i in test_seed_index)
        test_dens = _with_seed_denominators(tests, test_dens, seed_dens)
        b_int = ExactMatrix.from_sparse_rows(belief_rows, n).rep
        u_int = ExactMatrix.from_sparse_rows(test_rows, n).rep  # tests as rows
        if not (_certify_closed(b_int, steps_int) and _certify_closed(u_int, steps_int_t)):
            continue
        found = _dynamics_rank(b_int, u_int, p)
        if found is None:
            continue
        rank, hist_rows, test_cols = found
        discovery = Discovery(
            rank=rank,
            core_tests=tuple(tests.labels[j] for j in test_cols),
            core_histories=tuple(beliefs.labels[i] for i in hist_rows),
            belief_dimension=len(beliefs.labels),
            test_dimension=len(tests.labels),
            belief_histories=tuple(beliefs.labels),
            test_basis=tuple(tests.labels),
            rounds=max(beliefs.rounds, tests.rounds),
            method="exact",
        )
        return ExactBasis(
            discovery=discovery,
            belief_rows=ExactMatrix(b_int).submatrix(hist_rows),
            outcome_rows=ExactMatrix(u_int).submatrix(test_cols),
            outcome_denominators=tuple(test_dens[j] for j in test_cols),
            belief_basis=b_int,
        )
    raise DiscoveryError(f"could not certify the discovery of task {model.name!r} with any prime")


def _step_residues(step: SparseInteger, denominator: int, p: int) -> sparse.csr_matrix:
    """The residues of ``step / denominator`` modulo p, as a sparse int64 matrix."""
    inverse = pow(denominator, -1, p)
    r = step.residues(p)
    r.data = r.data * inverse % p
    return r


def _dynamics_rank(b_int: IntegerMatrix, u_int: IntegerMatrix, p: int) -> tuple[int, list[int], list[int]] | None:
    """``rank(D)`` of ``D = B Uᵀ`` (B, U of full row rank, proven), with the earliest core
    rows and columns modulo ``p``, certified; None if this prime's choice fails.

    D is formed modulo primes only: ``rank(D) <= min(|B|, |U|)``, and a rank modulo the
    62-bit :data:`PRIME` reaching that bound proves it (a nonzero minor mod p is nonzero).
    Only when it falls short is the exact integer product formed and ranked.

    When both bases span all of Q^n (Tag, RockSample, the maze) no product is needed:
    B and U are square and nonsingular (their full rank modulo PRIME is proven by
    :func:`_certify_closed`), so D is nonsingular and every row and column is a core one,
    the choice the greedy search makes too.
    """
    n = b_int.ncols()
    if b_int.nrows() == u_int.nrows() == n:
        return n, list(range(n)), list(range(n))
    return _dynamics_rank_mod_p(b_int, u_int, p)


def _dynamics_rank_mod_p(b_int: IntegerMatrix, u_int: IntegerMatrix, p: int) -> tuple[int, list[int], list[int]] | None:
    """:func:`_dynamics_rank` from D's residues: the choice by rref pivots modulo ``p``,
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


def _with_seed_denominators(closure: _Closure, dens: list[int], seed_dens: Iterator[int]) -> list[int]:
    """Multiply every vector's denominator by the denominator of the seed it grew from."""
    root: list[int] = []
    for index, parent in enumerate(closure.parents):
        root.append(next(seed_dens) if parent is None else root[parent[0]])
    return [d * r for d, r in zip(dens, root)]


def cached_basis(model: POMDP) -> ExactBasis | None:
    """The certified complete discovery of ``model`` if it has already run, else None."""
    return _CACHE.get(model)


def exact_basis(model: POMDP) -> ExactBasis:
    """Certified complete discovery with the exact core vectors (cached per model)."""
    return _discover_exact(model)


def discover(model: POMDP) -> Discovery:
    """Certified complete discovery: the exact rank of D and shortest core tests/histories."""
    return _discover_exact(model).discovery


def _float_closure(
    seeds: Iterable[tuple[Encoded, np.ndarray]],
    steps: Sequence[np.ndarray | sparse.spmatrix],
    pairs: Sequence[tuple[int, int]],
    tol: float,
    *,
    prepend: bool,
) -> tuple[list[Encoded], np.ndarray, int]:
    """Breadth-first float closure of ``seeds`` under ``steps`` (one per pair): the labels
    and vectors kept (independent to relative residual ``tol``) and the rounds run."""
    labels: list[Encoded] = []
    n = steps[0].shape[0]
    # ``v @ S`` for a scipy.sparse S is ``S.transpose() @ v`` (scipy's own __rmatmul__),
    # which builds the transpose on every call: built once here, the same kernel on the
    # same arrays gives the same floats, without that per-candidate cost.
    transposed = [s.transpose() if sparse.issparse(s) else None for s in steps]
    basis = _OrthonormalBasis(n, tol)
    vectors: list[np.ndarray] = []
    candidates = list(seeds)
    rounds = 0
    while candidates:
        rounds += 1
        frontier: list[int] = []
        for label, vector in candidates:
            if basis.extend(vector):
                vectors.append(vector)
                labels.append(label)
                frontier.append(len(vectors) - 1)
                if basis.size == n:
                    break
        if not frontier or basis.size == n:
            break
        candidates = []
        for index in frontier:
            for i, pair in enumerate(pairs):
                new_label = ((pair,) + labels[index]) if prepend else (labels[index] + (pair,))
                right = transposed[i]
                image = vectors[index] @ steps[i] if right is None else right @ vectors[index]
                candidates.append((new_label, np.asarray(image).ravel()))
    return labels, np.array(vectors), rounds


def discover_float(model: POMDP, *, tol: float = DEFAULT_FLOAT_TOLERANCE) -> Discovery:
    """The same breadth-first search in float64 (relative residual ``tol``); proves nothing.

    The rank reported is numpy's ``matrix_rank`` (default tolerance) of the
    float system-dynamics matrix of the two bases.
    """
    fm = model.to_float()
    pairs = model.pairs
    steps = [fm.step(a, o) for a, o in pairs]  # dense arrays, or scipy.sparse for a large model
    steps_t = [s.T for s in steps]
    ones = np.ones(model.n_states)
    b_labels, b_vectors, b_rounds = _float_closure([((), fm.start)], steps, pairs, tol, prepend=False)
    t_labels, t_vectors, t_rounds = _float_closure(
        [(((a, o),), s @ ones) for (a, o), s in zip(pairs, steps)], steps_t, pairs, tol, prepend=True
    )
    dynamics = b_vectors @ t_vectors.T
    rank = float_rank(dynamics)
    # Core tests/histories: greedy earliest independent columns/rows by pivoted residuals.
    cols = _greedy_independent(dynamics.T, tol)[:rank]
    rows = _greedy_independent(dynamics, tol)[:rank]
    return Discovery(
        rank=rank,
        core_tests=tuple(t_labels[j] for j in cols),
        core_histories=tuple(b_labels[i] for i in rows),
        belief_dimension=len(b_labels),
        test_dimension=len(t_labels),
        belief_histories=tuple(b_labels),
        test_basis=tuple(t_labels),
        rounds=max(b_rounds, t_rounds),
        method="float",
        tolerance=tol,
    )


def _greedy_independent(rows: np.ndarray, tol: float) -> list[int]:
    """Indices of the earliest rows that are independent of the rows before them."""
    basis = _OrthonormalBasis(rows.shape[1], tol)
    return [i for i, vector in enumerate(rows) if basis.extend(vector)]


def _norm(vector: np.ndarray) -> float:
    """``np.linalg.norm`` of a real float64 vector, bit for bit (it computes
    ``sqrt(x.dot(x))`` of ``x.ravel(order="K")``), without its dispatch: the float
    closures call it twice for every candidate."""
    x = vector.ravel(order="K")
    return math.sqrt(x.dot(x))


class _OrthonormalBasis:
    """Gram-Schmidt with re-orthogonalisation: a vector is new when its residual
    exceeds ``tol`` times its norm."""

    def __init__(self, n: int, tol: float) -> None:
        self._q = np.empty((n, n))
        self.size = 0
        self._tol = tol

    def extend(self, vector: np.ndarray) -> bool:
        norm = _norm(vector)
        if norm == 0.0 or self.size == self._q.shape[0]:
            return False
        q = self._q[: self.size]
        residual = vector - q.T @ (q @ vector)
        residual -= q.T @ (q @ residual)
        rnorm = _norm(residual)
        if rnorm <= self._tol * norm:
            return False
        self._q[self.size] = residual / rnorm
        self.size += 1
        return True
