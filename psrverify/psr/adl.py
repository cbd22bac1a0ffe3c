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
complete discovery).  D = B U^T, with B the rows b0 M_h and U the rows u_t.

1. *Choice*, modulo a small prime p: the residues of every b_h and u_t are
   memoised across rounds (each new one is its parent times one step), bases
   of the row spans of B and U are chosen earliest first, and the core rows
   and columns are the earliest independent rows of ``B_basis U_basis^T`` and
   of its transpose (a row of D is independent of the rows before it only if
   its belief is, so greedy selection over the belief basis is greedy
   selection over all of D's rows; likewise for tests).
2. *Certificate*, exactly: a round's histories are G ∪ G·(a, o) for the
   previous core histories G (G = {ε} in round 1), so an exact integer kernel
   N of the chosen belief basis annihilates every row of B iff ``G N = 0`` and
   ``G M_ao N = 0`` for every (a, o) — |G| x n products, not one per history
   (a basis smaller than its kernel is certified by exact coefficients instead).
   The same for U (round 1 has only the one-step tests M_ao 1).  The modular
   core choice gives a lower bound on rank D; upper bounds, cheapest first:
   n, the rank of the whole system-dynamics matrix when complete discovery has
   already certified it (D is a submatrix of it; ADL never runs it), the
   certified dim span B, the certified dim span U, and finally the
   exact rank of the small integer matrix ``B_basis U_basis^T``; the round is
   certified when they meet.  Only basis and core vectors are ever computed
   exactly, each from its exact parent.
3. If a certificate fails (an unlucky prime), the round is repeated with
   another prime.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import cached_property
from fractions import Fraction
from math import gcd, lcm
from weakref import WeakKeyDictionary

import numpy as np
from scipy import sparse

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    SMALL_PRIMES,
    EchelonMod,
    IntegerMatrix,
    clear_denominators,
    float_rank,
    fmpq_matrix,
    integer_inverse,
    integer_kernel,
    integer_matrix,
    is_zero,
    matmul_mod_p,
    mod_p,
    pivots_mod_p,
    sparse_mod_p,
    rank_mod_p,
    sparse_residues,
    submatrix,
    vstack_integer,
    zero_integer_matrix,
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
        product: Callable[[np.ndarray, np.ndarray], np.ndarray],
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
        return np.array([self._rows[x] for x in labels])

    def _fill(self, labels: list[Encoded]) -> None:
        parents = list(dict.fromkeys(self._split(x)[0] for x in labels))
        n = self._beside.shape[0]
        images = self._product(self.rows(parents), self._beside).reshape(len(parents), -1, n)
        where = {parent: i for i, parent in enumerate(parents)}
        for label in labels:
            parent, pair = self._split(label)
            self._rows[label] = images[where[parent], self._index[pair]]


class _ExactSteps:
    """The model's step matrices exactly, as integer matrices over their denominators."""

    def __init__(self, model: POMDP, entries: _Entries) -> None:
        n = model.n_states
        self.ints: dict[tuple[int, int], IntegerMatrix] = {}
        self.ints_t: dict[tuple[int, int], IntegerMatrix] = {}
        self.dens: dict[tuple[int, int], int] = {}
        self.denominators = {x.denominator for x in model.start}
        numerators: list[list[tuple[int, int, int]]] = []
        for pair, step in entries.items():
            den = lcm(*(v.denominator for _, _, v in step)) if step else 1
            self.denominators.update(v.denominator for _, _, v in step)
            ints = [(s, s2, v.numerator * (den // v.denominator)) for s, s2, v in step]
            numerators.append(ints)
            matrix, transposed = zero_integer_matrix(n, n), zero_integer_matrix(n, n)
            for s, s2, x in ints:
                matrix[s, s2] = x
                transposed[s2, s] = x
            self.ints[pair], self.ints_t[pair], self.dens[pair] = matrix, transposed, den
        self.numerators = numerators  # (s, s', numerator) per pair, over self.dens
        self.stacked = _StackedSteps(n, numerators)
        self.stacked_t = _StackedSteps(n, [[(s2, s, x) for s, s2, x in ints] for ints in numerators])
        start, _ = clear_denominators(fmpq_matrix([model.start]))
        self._beliefs: dict[Encoded, IntegerMatrix] = {(): start}
        self._outcomes: dict[Encoded, tuple[IntegerMatrix, int]] = {(): (integer_matrix([[1] * n]), 1)}

    def belief(self, history: Encoded) -> IntegerMatrix:
        """``b0 M_h`` scaled by a positive rational to a primitive integer row."""
        if history not in self._beliefs:
            row = self.belief(history[:-1]) * self.ints[history[-1]]
            self._beliefs[history] = _divided(row, _content(row.entries()))
        return self._beliefs[history]

    def outcome(self, test: Encoded) -> tuple[IntegerMatrix, int]:
        """``u_t`` exactly, as a row of integers and their common denominator (in lowest terms)."""
        if test not in self._outcomes:
            row, den = self.outcome(test[1:])
            row, den = row * self.ints_t[test[0]], den * self.dens[test[0]]
            g = gcd(_content(row.entries()), den)
            self._outcomes[test] = (_divided(row, g), den // g)
        return self._outcomes[test]


def _divided(row: IntegerMatrix, g: int) -> IntegerMatrix:
    """``row / g`` for a divisor ``g`` of every entry (unchanged when g is 0 or 1)."""
    if g <= 1:
        return row
    return integer_matrix([[int(x) // g for x in row.entries()]])


def _content(entries: list) -> int:
    g = 0
    for x in entries:
        g = gcd(g, int(x))
        if g == 1:
            break
    return g


class _ModularRound:
    """The residues modulo one small prime, memoised across rounds."""

    def __init__(self, model: POMDP, exact: _ExactSteps, p: int) -> None:
        n = model.n_states
        self.p = p
        pairs = model.pairs
        beside = np.zeros((n, len(pairs) * n), dtype=np.int64)
        for i, (pair, ints) in enumerate(zip(pairs, exact.numerators)):
            inverse = pow(exact.dens[pair], -1, p)  # one inverse per step matrix
            for s, s2, x in ints:
                beside[s, i * n + s2] = x % p * inverse % p
        beside_t = beside.reshape(n, len(pairs), n).transpose(2, 1, 0).reshape(n, -1)
        start = sparse_residues(1, n, [(0, s, v) for s, v in enumerate(model.start) if v], p)[0]

        def product(rows: np.ndarray, m: sparse.csr_matrix) -> np.ndarray:
            return sparse_mod_p(rows, m, p)

        beside, beside_t = sparse.csr_matrix(beside), sparse.csr_matrix(beside_t)

        self.beliefs = _Memo(start, beside, pairs, product, prepend=False)
        self.outcomes = _Memo(np.ones(n, dtype=np.int64), beside_t, pairs, product, prepend=True)


def _certify_span(
    basis: IntegerMatrix, generators: IntegerMatrix, steps: _StackedSteps, p: int, *, with_generators: bool
) -> bool:
    """Exact proof that every row of ``generators`` (if ``with_generators``) and of
    ``generators · M`` for every step M lies in the row space of ``basis`` (full row rank).

    A small basis (k <= (n - k) / 4) proves it by exact coefficients: with J the pivot
    columns of a nonsingular k x k minor A (nonsingular mod p, hence over Q), every
    row v must equal ``v_J A^{-1} basis``.  A large one by its exact kernel N: ``v N = 0``.
    """
    k, n = basis.nrows(), basis.ncols()
    if k == n:
        return True
    if 4 * k <= n - k:  # the k x k adjugate is cheap next to an n x (n - k) kernel
        rows = _images(generators, steps, with_generators=with_generators)
        columns = pivots_mod_p(mod_p(basis, p))
        if len(columns) != k:
            return False
        adjugate, determinant = integer_inverse(submatrix(basis, range(k), columns))
        coefficients = submatrix(rows, range(rows.nrows()), columns) * adjugate
        return coefficients * basis == rows * determinant
    kernel, nullity = integer_kernel(basis)
    if nullity != n - k or not is_zero(basis * kernel) or rank_mod_p(kernel) != nullity:
        return False
    if with_generators and not is_zero(generators * kernel):
        return False
    count = steps.count
    if nullity < generators.nrows():  # every M N first (one product), then G times them side by side
        images = (steps.above * kernel).entries()  # block i holds M_i N
        side_by_side = integer_matrix(
            [[x for i in range(count) for x in images[(i * n + s) * nullity : (i * n + s + 1) * nullity]] for s in range(n)],
            ncols=count * nullity,
        )
        return is_zero(generators * side_by_side)
    return is_zero(_images(generators, steps, with_generators=False) * kernel)


def _images(generators: IntegerMatrix, steps: _StackedSteps, *, with_generators: bool) -> IntegerMatrix:
    """The rows ``g M`` for every generator g and step M (and the generators themselves first)."""
    n = generators.ncols()
    rows = (generators * steps.beside).entries()  # row g, block i holds g M_i
    blocks = [rows[i * n : (i + 1) * n] for i in range(len(rows) // n)]
    if with_generators:
        blocks = generators.table() + blocks
    return integer_matrix(blocks, ncols=n)


class _StackedSteps:
    """Integer step matrices one above the other (|steps|·n x n) and side by side
    (n x |steps|·n), filled from their nonzero entries when first used."""

    def __init__(self, n: int, steps: Sequence[Sequence[tuple[int, int, int]]]) -> None:
        self.count = len(steps)
        self._n = n
        self._steps = steps

    @cached_property
    def above(self) -> IntegerMatrix:
        n = self._n
        out = zero_integer_matrix(self.count * n, n)
        for i, entries in enumerate(self._steps):
            for s, s2, x in entries:
                out[i * n + s, s2] = x
        return out

    @cached_property
    def beside(self) -> IntegerMatrix:
        n = self._n
        out = zero_integer_matrix(n, self.count * n)
        for i, entries in enumerate(self._steps):
            for s, s2, x in entries:
                out[s, i * n + s2] = x
        return out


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
        self._supports = _Memo(
            np.array([v != 0 for v in model.start]),
            sparse.csr_matrix(_support_beside(model, self.entries)),
            model.pairs,
            lambda rows, m: np.asarray((m.T @ rows.T.astype(np.int64)).T) > 0,
            prepend=False,
        )

    def possible(self, histories: Sequence[Encoded]) -> list[Encoded]:
        """The histories of nonzero probability (a nonempty belief support), in order."""
        if not histories:
            return []
        alive = np.flatnonzero(np.any(self._supports.rows(histories), axis=1))
        return [histories[int(i)] for i in alive]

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
        b_p = mod.beliefs.rows(histories)
        u_p = mod.outcomes.rows(tests)
        b_idx = EchelonMod(n, p).absorb(b_p)
        u_idx = EchelonMod(n, p).absorb(u_p)
        # A row of D is independent of the rows before it only if its belief is, so the
        # earliest independent rows of D are among the belief basis (chosen earliest first).
        b_rows, u_rows = b_p[b_idx], u_p[u_idx]
        core_rows = [b_idx[i] for i in EchelonMod(len(u_idx), p).absorb(matmul_mod_p(b_rows, u_rows.T.copy(), p))]
        core_cols = [u_idx[j] for j in EchelonMod(len(b_idx), p).absorb(matmul_mod_p(u_rows, b_rows.T.copy(), p))]
        rank = len(core_rows)  # a lower bound on the exact rank of D
        if len(core_cols) != rank:
            return None
        # Upper bounds, cheapest first: rank D <= n; <= the rank of the whole system-dynamics
        # matrix, when complete discovery has certified it (D is a submatrix of it);
        # <= dim span B = |B basis| once certified; <= dim span U likewise; else the
        # exact rank of B_basis U_basis^T.
        if rank == n or rank == self.true_rank:
            return rank, [histories[i] for i in core_rows], [tests[j] for j in core_cols]
        b_basis = vstack_integer([exact.belief(histories[i]) for i in b_idx], n)
        h_gen = vstack_integer([exact.belief(h) for h in (core_h or [()])], n)
        if not _certify_span(b_basis, h_gen, exact.stacked, p, with_generators=True):
            return None
        if rank < len(b_idx):
            u_basis = vstack_integer([exact.outcome(tests[j])[0] for j in u_idx], n)
            t_gen = vstack_integer([exact.outcome(t)[0] for t in (core_t or [()])], n)
            if not _certify_span(u_basis, t_gen, exact.stacked_t, p, with_generators=core_t is not None):
                return None
            if rank < len(u_idx) and (b_basis * u_basis.transpose()).rank() != rank:
                return None  # the prime lost a dimension of D
        return rank, [histories[i] for i in core_rows], [tests[j] for j in core_cols]


def _support_beside(model: POMDP, entries: _Entries) -> np.ndarray:
    """Where each step matrix is nonzero, side by side (n x |pairs|·n, 0/1)."""
    n = model.n_states
    pairs = model.pairs
    out = np.zeros((n, len(pairs) * n), dtype=np.int64)
    for i, step in enumerate(entries.values()):
        for s, s2, _ in step:
            out[s, i * n + s2] = 1
    return out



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
        belief_rows=vstack_integer([exact.belief(h) for h in found.core_histories], n),
        outcome_rows=vstack_integer([row for row, _ in outcomes], n),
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
