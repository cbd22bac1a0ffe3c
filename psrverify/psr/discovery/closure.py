"""Complete discovery: the exact linear dimension of a POMDP and its shortest core tests.

The reachable unnormalised beliefs ``b0 T_h`` span a subspace ``B`` closed under
``b -> b T_ao``; the outcome vectors ``u_t = T_t 1`` of non-empty tests span a
subspace ``U`` closed under ``u -> T_ao u``.  The system-dynamics matrix is
``D = B U`` restricted to these spans, so ``rank(D) = rank(B_basis · U_basis)``:
the true dimension of the linear PSR (DESIGN.md, gap 1: the paper's ADL can
stop short of it).

The search (:func:`_search_exact`), for one small prime after another: choose
both bases breadth first modulo the prime, recompute the chosen vectors exactly,
prove both spans closed and the rank of D exact; if any certificate fails (an
unlucky prime), or the prime divides one of the model's denominators, the next
prime.  How each step is done, and why it is exact:
:mod:`psrverify.psr.certify.closure`.

A float64 variant (:func:`discover_float`) runs the same search with a stated
tolerance; it proves nothing and is there to be compared.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np
from scipy import sparse

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    SMALL_PRIMES,
    ExactMatrix,
    IntegerMatrix,
    RationalMatrix,
    SparseInteger,
    float_rank,
    sparse_residues,
)
from psrverify.pomdp import POMDP, Encoded
from psrverify.psr.certify.closure import (
    Closure,
    certify_closed,
    closure_mod_p,
    dynamics_rank,
    exact_vectors,
    model_denominators,
    sparse_row,
    step_residues,
    with_seed_denominators,
)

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


class _IntegerSteps:
    """The model's steps ``T_ao = S_ao / s_ao`` as sparse integer numerators (and their
    transposes, for tests) with their denominators, the integer start belief and the
    one-step tests' rows: no |S| x |S| matrix is formed, exact or modular."""

    def __init__(self, model: POMDP) -> None:
        n = model.n_states
        split = [model.integer_step_entries(a, o) for a, o in model.pairs]
        self.forward = [SparseInteger(n, n, entries) for entries, _ in split]
        self.backward = [step.transpose() for step in self.forward]
        self.dens = [den for _, den in split]
        self.start, _ = ExactMatrix.from_fractions([model.start]).numer_denom()
        self.one_step = [step.row_sums() for step in self.forward]  # d_ao u of each one-step test, as a row


def _search_exact(model: POMDP) -> ExactBasis:
    """Complete discovery, certified: per prime, choose both bases modulo it, recompute
    them exactly, prove both spans closed and the rank of D (module docstring)."""
    steps = _IntegerSteps(model)
    denominators = model_denominators(model)
    for p in SMALL_PRIMES:
        if any(d % p == 0 for d in denominators):
            continue  # this prime cannot invert the model's numbers
        beliefs, tests = _choose_mod_p(model, steps, p)
        b_int, u_int, test_dens = _exact_bases(model, steps, beliefs, tests)
        if not (certify_closed(b_int, steps.forward) and certify_closed(u_int, steps.backward)):
            continue
        found = dynamics_rank(b_int, u_int, p)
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


def _choose_mod_p(model: POMDP, steps: _IntegerSteps, p: int) -> tuple[Closure, Closure]:
    """The belief and test bases, chosen breadth first modulo ``p``."""
    pairs, n = model.pairs, model.n_states
    residues = [step_residues(step, d, p) for step, d in zip(steps.forward, steps.dens)]
    beliefs = closure_mod_p(
        [((), sparse_residues(1, n, [(0, s, v) for s, v in enumerate(model.start) if v], p)[0])],
        residues, pairs, n, p, prepend=False,
    )
    ones_p = np.ones(n, dtype=np.int64)
    tests = closure_mod_p(
        [((pair,), r @ ones_p % p) for pair, r in zip(pairs, residues)],
        [r.T.tocsr() for r in residues],
        pairs, n, p, prepend=True,
    )
    return beliefs, tests


def _exact_bases(
    model: POMDP, steps: _IntegerSteps, beliefs: Closure, tests: Closure
) -> tuple[IntegerMatrix, IntegerMatrix, list[int]]:
    """The chosen bases exactly: scaled beliefs as rows (enough for their span), the
    outcome vectors' numerators as rows, and the outcome vectors' denominators."""
    n = model.n_states
    seed_of = dict(zip(model.pairs, range(len(model.pairs))))
    belief_rows, _ = exact_vectors(beliefs, [sparse_row(steps.start)], steps.forward, steps.dens)
    test_seed_index = [seed_of[label[0]] for label, parent in zip(tests.labels, tests.parents) if parent is None]
    test_rows, test_dens = exact_vectors(
        tests, [sparse_row(steps.one_step[i]) for i in test_seed_index], steps.backward, steps.dens
    )
    # The seeds' own denominators: a one-step test's row is d_ao u, the start's is d b0.
    seed_dens = iter(steps.dens[i] for i in test_seed_index)
    test_dens = with_seed_denominators(tests, test_dens, seed_dens)
    b_int = ExactMatrix.from_sparse_rows(belief_rows, n).rep
    u_int = ExactMatrix.from_sparse_rows(test_rows, n).rep  # tests as rows
    return b_int, u_int, test_dens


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
