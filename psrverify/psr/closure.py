"""Complete discovery: the exact linear dimension of a POMDP and its shortest core tests.

The reachable unnormalised beliefs ``b0 M_h`` span a subspace ``B`` closed under
``b -> b M_ao``; the outcome vectors ``u_t = M_t 1`` of non-empty tests span a
subspace ``U`` closed under ``u -> M_ao u``.  The system-dynamics matrix is
``D = B U`` restricted to these spans, so ``rank(D) = rank(B_basis · U_basis)``:
the true dimension of the linear PSR (DESIGN.md, gap 1: the paper's ADL can
stop short of it).

How it is computed, and why it is exact:

1. Both closures run breadth first (shortest histories/tests first) modulo a
   62-bit prime to *choose* bases quickly; only basis vectors are extended.
2. The chosen vectors are then recomputed exactly (python-flint) and the
   result is *certified* with exact integer arithmetic only:
   the basis rows have full rank (their rank modulo p is full, and a nonzero
   minor mod p is nonzero over Z); an exact integer kernel ``N`` with
   ``B N = 0`` and ``rank N = |S| - dim B`` spans exactly the annihilator of
   ``B``; and ``B M_ao N = 0`` for every (a, o) proves ``B`` is closed.  The
   same for ``U`` with a left kernel.  Finally ``rank(D)`` is the exact rank of
   the integer matrix ``B U``, and the chosen core submatrix is nonsingular
   (nonzero determinant modulo p).
3. If any certificate fails (an unlucky prime), the search is repeated with
   another prime; a model whose denominators the prime divides is reduced with
   another prime too.

A float64 variant (:func:`discover_float`) runs the same search with a stated
tolerance; it proves nothing and is there to be compared.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import flint
import numpy as np

from psrverify.errors import DiscoveryError
from psrverify.linalg import (
    PRIME,
    fmpq_matrix,
    float_rank,
    pivots_mod_p,
    stack_integer_rows,
)
from psrverify.pomdp import POMDP, Encoded

__all__ = ["Discovery", "ExactBasis", "discover", "discover_float", "exact_basis", "DEFAULT_FLOAT_TOLERANCE"]

#: Relative residual below which the float search calls a vector dependent.
DEFAULT_FLOAT_TOLERANCE = 1e-10

_PRIMES = (PRIME, (1 << 61) - 1, (1 << 62) - 87)


@dataclass(frozen=True)
class Discovery:
    """What a discovery found.

    Attributes:
        rank: dimension of the linear PSR (rank of the system-dynamics matrix).
        core_tests: shortest tests whose predictions form the PSR state.
        core_histories: histories h with P(Q|H) invertible.
        belief_dimension: dimension of the span of reachable beliefs.
        test_dimension: dimension of the span of test outcome vectors.
        belief_histories: histories whose beliefs form the chosen basis of that span.
        test_basis: tests whose outcome vectors form the chosen basis of theirs.
        rounds: breadth-first rounds until both spans closed.
        method: ``"exact"`` (certified) or ``"float"``.
        tolerance: the float method's relative tolerance, else None.
    """

    rank: int
    core_tests: tuple[Encoded, ...]
    core_histories: tuple[Encoded, ...]
    belief_dimension: int
    test_dimension: int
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
    """The exact vectors behind a certified :class:`Discovery`, for building the PSR.

    ``core_beliefs[i]`` is the unnormalised belief after ``core_histories[i]``
    (scaled by a positive rational); ``core_outcomes[j]`` is ``u`` of
    ``core_tests[j]`` (unscaled).
    """

    discovery: Discovery
    core_beliefs: flint.fmpq_mat
    core_outcomes: flint.fmpq_mat


def _ao_pairs(model: POMDP) -> list[tuple[int, int]]:
    return [(a, o) for a in range(model.n_actions) for o in range(model.n_observations)]


def _denominators_ok(model: POMDP, p: int) -> bool:
    return all(
        x.denominator % p for m in model.transition + model.observation for row in m for x in row
    ) and all(x.denominator % p for x in model.start) and all(
        x.denominator % p for _, row in model.observation_overrides for x in row
    )


@dataclass
class _Closure:
    labels: list[Encoded]
    parents: list[tuple[int, int] | None]  # (parent basis index, ao index) or None for a seed
    rows: list[list[int]]
    rounds: int


def _closure_mod_p(
    seeds: Sequence[tuple[Encoded, list[int], tuple[int, int] | None]],
    steps: Sequence[flint.nmod_mat],
    pairs: Sequence[tuple[int, int]],
    n: int,
    p: int,
    *,
    prepend: bool,
) -> _Closure:
    """Breadth-first closure of row vectors under ``v -> v steps[i]`` modulo p.

    Candidates of a round are ordered by (frontier position, ao), after the
    current basis; an rref of the transpose keeps the earliest independent ones.
    """
    closure = _Closure(labels=[], parents=[], rows=[], rounds=0)
    candidates = list(seeds)
    while candidates:
        closure.rounds += 1
        k = len(closure.rows)
        stacked = closure.rows + [row for _, row, _ in candidates]
        transposed = flint.nmod_mat(len(stacked), n, [x for row in stacked for x in row], p).transpose()
        new = [j - k for j in pivots_mod_p(transposed) if j >= k]
        frontier = []
        for j in new:
            label, row, parent = candidates[j]
            frontier.append(len(closure.rows))
            closure.labels.append(label)
            closure.parents.append(parent)
            closure.rows.append(row)
        if not frontier or len(closure.rows) == n:
            # A full-dimensional span is closed; an empty round means closed too.
            break
        block = flint.nmod_mat(len(frontier), n, [x for i in frontier for x in closure.rows[i]], p)
        products = [block * step for step in steps]
        entries = [prod.entries() for prod in products]
        candidates = []
        for f_pos, parent_index in enumerate(frontier):
            label = closure.labels[parent_index]
            for i, pair in enumerate(pairs):
                row = [int(x) for x in entries[i][f_pos * n : (f_pos + 1) * n]]
                new_label = ((pair,) + label) if prepend else (label + (pair,))
                candidates.append((new_label, row, (parent_index, i)))
    return closure


def _exact_vectors(
    closure: _Closure,
    seed_vectors: Sequence[flint.fmpq_mat],
    steps: Sequence[flint.fmpq_mat],
) -> list[flint.fmpq_mat]:
    """Recompute each basis vector exactly (1 x n) along the closure's parent links."""
    vectors: list[flint.fmpq_mat] = []
    seed_iter = iter(seed_vectors)
    for parent in closure.parents:
        if parent is None:
            vectors.append(next(seed_iter))
        else:
            index, i = parent
            vectors.append(vectors[index] * steps[i])
    return vectors


def _certify_closed(basis: flint.fmpz_mat, steps_int: Sequence[flint.fmpz_mat], p: int) -> bool:
    """Exact proof that the row space of ``basis`` (full row rank) is closed under every step."""
    k, n = basis.nrows(), basis.ncols()
    if flint.nmod_mat(basis, p).rank() != k:
        return False
    if k == n:
        return True
    kernel, nullity = basis.nullspace()
    if nullity != n - k:
        return False
    kernel = flint.fmpz_mat([row[:nullity] for row in kernel.tolist()])
    if flint.nmod_mat(kernel, p).rank() != nullity or not (basis * kernel).is_zero():
        return False
    return all((basis * (step * kernel)).is_zero() for step in steps_int)


def _residues(matrix: flint.fmpq_mat, p: int) -> flint.nmod_mat:
    """The residues of a rational matrix modulo p (its common denominator inverted)."""
    numer, denom = matrix.numer_denom()
    return flint.nmod_mat(numer, p) * pow(int(denom), -1, p)


def _row_residues(matrix: flint.fmpq_mat, p: int) -> list[int]:
    return [int(x) for x in _residues(matrix, p).entries()]


@cache
def _discover_exact(model: POMDP) -> ExactBasis:
    pairs = _ao_pairs(model)
    n = model.n_states
    steps = [fmpq_matrix(model.step_matrices[a][o]) for a, o in pairs]
    steps_t = [m.transpose() for m in steps]
    steps_int = [m.numer_denom()[0] for m in steps]
    steps_int_t = [m.transpose() for m in steps_int]
    start = fmpq_matrix([model.start])
    ones = flint.fmpq_mat(n, 1, [1] * n)
    one_step = [(m * ones).transpose() for m in steps]  # u of each one-step test, as a row
    for p in _PRIMES:
        if not _denominators_ok(model, p):
            continue
        beliefs = _closure_mod_p(
            [((), _row_residues(start, p), None)],
            [_residues(m, p) for m in steps],
            pairs, n, p, prepend=False,
        )
        tests = _closure_mod_p(
            [((pair,), _row_residues(u, p), None) for pair, u in zip(pairs, one_step)],
            [_residues(m, p) for m in steps_t],
            pairs, n, p, prepend=True,
        )
        seed_of = dict(zip(pairs, one_step))
        belief_vectors = _exact_vectors(beliefs, [start], steps)
        test_vectors = _exact_vectors(
            tests,
            [seed_of[label[0]] for label, parent in zip(tests.labels, tests.parents) if parent is None],
            steps_t,
        )
        b_int = stack_integer_rows(belief_vectors, n)
        u_int = stack_integer_rows(test_vectors, n)  # tests as rows
        if not (_certify_closed(b_int, steps_int, p) and _certify_closed(u_int, steps_int_t, p)):
            continue
        dynamics = b_int * u_int.transpose()  # D on the two bases, up to row/column scaling
        rank = dynamics.rank()
        d_p = flint.nmod_mat(dynamics, p)
        test_cols = pivots_mod_p(d_p)
        hist_rows = pivots_mod_p(d_p.transpose())
        if len(test_cols) != rank or len(hist_rows) != rank:
            continue
        if rank:
            core = flint.nmod_mat(rank, rank, [d_p[i, j] for i in hist_rows for j in test_cols], p)
            if core.rank() != rank:
                continue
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
            core_beliefs=fmpq_rows([belief_vectors[i] for i in hist_rows], n),
            core_outcomes=fmpq_rows([test_vectors[j] for j in test_cols], n).transpose(),
        )
    raise DiscoveryError(f"could not certify the discovery of task {model.name!r} with any prime")


def fmpq_rows(vectors: Sequence[flint.fmpq_mat], n: int) -> flint.fmpq_mat:
    """Stack 1 x n ``fmpq_mat`` rows into one matrix."""
    if not vectors:
        return flint.fmpq_mat(0, n)
    return flint.fmpq_mat(len(vectors), n, [x for v in vectors for x in v.entries()])


def exact_basis(model: POMDP) -> ExactBasis:
    """Certified complete discovery with the exact core vectors (cached per model)."""
    return _discover_exact(model)


def discover(model: POMDP) -> Discovery:
    """Certified complete discovery: the exact rank of D and shortest core tests/histories."""
    return _discover_exact(model).discovery


def _float_closure(seeds, steps, pairs, tol, *, prepend):
    labels: list[Encoded] = []
    basis: list[np.ndarray] = []  # orthonormal
    vectors: list[np.ndarray] = []
    candidates = list(seeds)
    rounds = 0
    n = steps[0].shape[0]
    while candidates:
        rounds += 1
        frontier = []
        for label, vector in candidates:
            norm = np.linalg.norm(vector)
            if norm == 0.0:
                continue
            residual = vector.copy()
            for q in basis:  # modified Gram-Schmidt, twice for stability
                residual -= (q @ residual) * q
            for q in basis:
                residual -= (q @ residual) * q
            rnorm = np.linalg.norm(residual)
            if rnorm > tol * norm:
                basis.append(residual / rnorm)
                vectors.append(vector)
                labels.append(label)
                frontier.append(len(vectors) - 1)
                if len(basis) == n:
                    break
        if not frontier or len(basis) == n:
            break
        candidates = []
        for index in frontier:
            for i, pair in enumerate(pairs):
                new_label = ((pair,) + labels[index]) if prepend else (labels[index] + (pair,))
                candidates.append((new_label, vectors[index] @ steps[i]))
    return labels, np.array(vectors), rounds


def discover_float(model: POMDP, *, tol: float = DEFAULT_FLOAT_TOLERANCE) -> Discovery:
    """The same breadth-first search in float64 (relative residual ``tol``); proves nothing.

    The rank reported is numpy's ``matrix_rank`` (default tolerance) of the
    float system-dynamics matrix of the two bases.
    """
    fm = model.to_float
    pairs = _ao_pairs(model)
    steps = [fm.steps[a, o] for a, o in pairs]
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
    basis: list[np.ndarray] = []
    chosen = []
    for i, vector in enumerate(rows):
        norm = np.linalg.norm(vector)
        if norm == 0.0:
            continue
        residual = vector.copy()
        for _ in range(2):
            for q in basis:
                residual -= (q @ residual) * q
        rnorm = np.linalg.norm(residual)
        if rnorm > tol * norm:
            basis.append(residual / rnorm)
            chosen.append(i)
    return chosen
